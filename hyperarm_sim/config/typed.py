# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Typed configuration: a parameter is a field of a frozen dataclass, declared with :func:`param`.

The field holds the parameter's default; its metadata (:class:`ParamSpec`) holds the doc with
the unit in brackets, whether ``ros2 param set`` may change it, the descriptor's hard limits,
the params-file sections when they are not its class's, and the rule that the class checks
when it is built. :mod:`hyperarm_sim.config.params` generates the ROS parameter schema from these
fields, and :mod:`hyperarm_sim.config.params_doc` generates docs/PARAMETERS.md, so each of those
facts is written once, here in the dataclass.

The parameter's dotted name is its class's ``PREFIX`` and the field name: ``arm.length``. A
field whose type is a config dataclass itself nests that class's parameters
(``SimSettings.initial`` holds ``initial.amplitude``).
"""

from dataclasses import dataclass, Field, field, fields, is_dataclass
from functools import cache
import math
import numbers
import re
from typing import Any, ClassVar, get_type_hints, Iterator, Mapping

from hyperarm_sim.errors import ParameterError, require_finite

PARAM = 'hyperarm.param'
"""The key of a parameter field's :class:`ParamSpec` in its metadata."""

_UNIT = re.compile(r'\[([^\]]+)\]')


def unit_of(doc: str) -> str:
    """Return the unit a parameter's doc states in its first brackets, or '' for none."""
    found = _UNIT.search(doc)
    return found.group(1) if found else ''


@dataclass(frozen=True)
class ParamSpec:
    """What a parameter field declares beside its default and type."""

    doc: str
    """Meaning, with the unit in brackets: 'bending stiffness EI [N m^2]'."""
    live: bool = False
    """Settable while the node runs (``ros2 param set``); otherwise read-only."""
    low: float | None = None
    high: float | None = None
    """Hard limits, inclusive, that the parameter descriptor enforces."""
    sections: tuple[str, ...] = ()
    """Params-file sections, when not those of the field's class (see config.params)."""
    above: float | None = None
    """The value must be greater than this."""
    at_least: float | None = None
    """The value must be at least this."""
    finite: bool = True
    """A float must be finite; when False, +inf is allowed too (``.inf`` means no limit)."""
    choices: tuple[str, ...] = ()
    """The allowed values of a string."""
    unset: bool = False
    """nan (a float) or '' (a string) is allowed too, and means "not set": the value is taken
    from elsewhere, as the field's doc says."""

    @property
    def rule(self) -> str:
        """Return the rule checked when the class is built, as the docs state it ('' if none)."""
        if self.choices:
            return ', '.join(repr(c) if not c else c for c in self.choices)
        if self.above is not None:
            rule = f'> {self.above:g}' + ('' if self.finite else ' or .inf')
        elif self.at_least is not None:
            rule = f'>= {self.at_least:g}' + ('' if self.finite else ' or .inf')
        else:
            rule = 'finite'
        return rule + ' or nan (unset)' if self.unset else ('' if rule == 'finite' else rule)


def param(default: Any, doc: str, *, live: bool = False, low: float | None = None,
          high: float | None = None, sections: tuple[str, ...] = (),
          above: float | None = None, at_least: float | None = None, finite: bool = True,
          choices: tuple[str, ...] = (), unset: bool = False) -> Any:
    """Declare a parameter field: its default, and its :class:`ParamSpec` as metadata."""
    spec = ParamSpec(doc, live, low, high, tuple(sections), above, at_least, finite,
                     tuple(choices), unset)
    return field(default=default, metadata={PARAM: spec})


@dataclass(frozen=True)
class Parameter:
    """One parameter field of a config dataclass, with its dotted name and type."""

    name: str
    kind: type
    default: Any
    spec: ParamSpec
    owner: type
    """The dataclass that declares the field."""
    attribute: str
    """The field's name in ``owner``."""


def spec_of(item: Field) -> ParamSpec | None:
    """Return the :class:`ParamSpec` of a dataclass field, or None if it is no parameter."""
    return item.metadata.get(PARAM)


@cache
def _hints(cls: type) -> dict[str, Any]:
    return get_type_hints(cls)


def _nested(kind: Any) -> bool:
    return isinstance(kind, type) and is_dataclass(kind) and hasattr(kind, 'PREFIX')


def parameters(cls: type) -> Iterator[Parameter]:
    """Yield every parameter of the config dataclass ``cls``, nested ones in place."""
    hints = _hints(cls)
    for item in fields(cls):
        spec, kind = spec_of(item), hints[item.name]
        if spec is not None:
            yield Parameter(cls.PREFIX + item.name, kind, item.default, spec, cls, item.name)
        elif _nested(kind):
            yield from parameters(kind)


def parameter_names(cls: type) -> tuple[str, ...]:
    """Return the dotted names of the parameters of ``cls``, in field order."""
    return tuple(p.name for p in parameters(cls))


def from_values(cls: type, values: Mapping[str, Any], **others: Any) -> Any:
    """
    Build ``cls`` from schema values (dotted name -> value); ``others`` sets the other fields.

    Nested config dataclasses are built from the same values.
    """
    hints = _hints(cls)
    kwargs = dict(others)
    for item in fields(cls):
        if spec_of(item) is not None:
            kwargs[item.name] = values[cls.PREFIX + item.name]
        elif _nested(hints[item.name]) and item.name not in kwargs:
            kwargs[item.name] = from_values(hints[item.name], values)
    return cls(**kwargs)


def checked(name: str, kind: type, spec: ParamSpec, value: Any) -> Any:
    """Return ``value`` as ``kind`` if it meets ``spec``'s rule, else raise ParameterError."""
    if kind is float and spec.unset and isinstance(value, float) and math.isnan(value):
        return math.nan  # the one nan object: dicts of values then compare equal
    if kind is float and not spec.finite:
        number = math.nan if isinstance(value, bool) or not isinstance(
            value, numbers.Real) else float(value)
        if spec.at_least is not None:
            if not number >= spec.at_least:
                raise ParameterError(name, f'must be >= {spec.at_least:g} (.inf for none)',
                                     value)
        elif not number > (spec.above if spec.above is not None else -math.inf):
            raise ParameterError(name, f'must be > {spec.above or 0.0:g} (.inf for none)', value)
        return number
    if kind is float:
        number = require_finite(name, value)
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ParameterError(name, 'must be an integer', value)
        number = int(value)
    elif kind is bool:
        if not isinstance(value, bool):
            raise ParameterError(name, 'must be true or false', value)
        return value
    else:
        if not isinstance(value, str):
            raise ParameterError(name, 'must be a string', value)
        if spec.choices and value not in spec.choices:
            raise ParameterError(name, f'must be one of {spec.rule}', value)
        return value
    if spec.above is not None and not number > spec.above:
        raise ParameterError(name, f'must be > {spec.above:g}', value)
    if spec.at_least is not None and not number >= spec.at_least:
        raise ParameterError(name, f'must be >= {spec.at_least:g}', value)
    return number


class Settings:
    """
    Base of the config dataclasses: built from schema values, checked field by field.

    A subclass is a frozen dataclass with a ``PREFIX``; its ``__post_init__`` (if it has one)
    calls ``super().__post_init__()`` and then checks what couples several fields.
    """

    PREFIX: ClassVar[str] = ''
    """Dotted prefix of the class's parameter names: 'arm.' for 'arm.length'."""

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> Any:
        """Build from schema values (:mod:`hyperarm_sim.config.params`)."""
        return from_values(cls, values)

    def __post_init__(self) -> None:
        """Check each parameter field against its rule, and store it as its type."""
        hints = _hints(type(self))
        for item in fields(self):
            spec = spec_of(item)
            if spec is not None:
                value = checked(self.PREFIX + item.name, hints[item.name], spec,
                                getattr(self, item.name))
                object.__setattr__(self, item.name, value)
