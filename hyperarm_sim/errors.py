# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The one exception type that bad parameters raise, and the checks that raise it."""

import math


class ComputationError(RuntimeError):
    """A numerical self-check failed (a count against roots, a sampling that did not settle)."""


class ParameterError(ValueError):
    """A parameter breaks a rule; the message names the parameter and the rule."""

    def __init__(self, name: str, rule: str, value: object = None) -> None:
        got = '' if value is None else f' (got {_shown(value)})'
        super().__init__(f'{name}: {rule}{got}')
        self.name = name
        self.rule = rule
        self.value = value


def _shown(value: object) -> str:
    """Show a value as the user wrote it: an array as a list, not as array('q', [...])."""
    if hasattr(value, 'tolist') and not isinstance(value, (str, bytes)):
        value = value.tolist()
    return repr(value)


def require_finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise if it is not a finite real number."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, 'must be a real number', value) from None
    if isinstance(value, bool) or not math.isfinite(number):
        raise ParameterError(name, 'must be a finite real number', value)
    return number


def require_positive(name: str, value: float) -> float:
    """Return ``value`` as float, or raise if it is not finite and > 0."""
    number = require_finite(name, value)
    if number <= 0.0:
        raise ParameterError(name, 'must be > 0', value)
    return number
