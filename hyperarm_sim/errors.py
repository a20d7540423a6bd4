# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The one exception type that bad parameters raise."""


class ParameterError(ValueError):
    """A parameter breaks a rule; the message names the parameter and the rule."""

    def __init__(self, name: str, rule: str, value: object = None) -> None:
        got = '' if value is None else f' (got {value!r})'
        super().__init__(f'{name}: {rule}{got}')
        self.name = name
        self.rule = rule
        self.value = value
