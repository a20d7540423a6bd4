# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Every hyperarm parameter: name, params-file section, type, default, limits and meaning.

The schema is generated: each parameter is a field of a config dataclass (:data:`SOURCES`,
declared with :func:`.typed.param`), which holds its default, doc and unit,
limits and rule. docs/PARAMETERS.md is generated from this schema by
:mod:`hyperarm_sim.config.params_doc`.

A preset is a ROS 2 params file: the arm constants sit in the ``/**:`` section that every
node reads, the simulator's and controller's own settings in ``/**/hyperarm_sim:`` and
``/**/hyperarm_controller:``, which match those nodes in any namespace (a plain
``hyperarm_sim:`` matches only ``/hyperarm_sim``, and is read too). Nested keys are ROS's
dotted parameter names (``arm.length``).
The CLI, the nodes and the bag analysis all read parameters through this one schema.
"""

from dataclasses import dataclass, replace
import math
from pathlib import Path
import sys
from typing import Any, Iterable, Mapping

from hyperarm_sim.config.loop_settings import LoopSettings
from hyperarm_sim.config.settings import (DesiredShape, GridSettings, NodeSettings, PDGains,
                                          SimSettings)
from hyperarm_sim.config.typed import checked, parameters, ParamSpec, unit_of
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import CONTROLLER_NODE, SIM_NODE
from hyperarm_sim.physics.arm import ArmParams, PlantOverrides
import yaml

SHARED = '/**'
DEFAULT_PRESET = 'gravity'
"""The preset of `make demo`, the launch file and the schema's defaults (params/gravity.yaml)."""

YAML_ERRORS = (yaml.YAMLError, ValueError, LookupError, AttributeError, TypeError,
               RecursionError)
"""What ``yaml.safe_load`` raises: its own errors, and those its constructors let through on
a malformed tagged scalar (``!!int x``, ``!!bool maybe``, ``!!timestamp x``, ``2001-13-45``)
or on nesting too deep for its composer."""


def node_section(key: str) -> str:
    """Name the node a section key addresses: 'hyperarm_sim' for '/**/hyperarm_sim'."""
    for prefix in ('/**/', '/'):
        if key.startswith(prefix) and key != SHARED:
            return key[len(prefix):]
    return key


def section_key(node: str) -> str:
    """Return the section key that addresses ``node`` in every namespace, as presets do."""
    return node if node == SHARED else f'/**/{node}'


@dataclass(frozen=True)
class Field:
    """One parameter: the params-file sections it lives in, its type, default and meaning."""

    sections: tuple[str, ...]
    name: str
    kind: type
    default: Any
    doc: str
    live: bool = False
    """Settable while the node runs (``ros2 param set``); otherwise read-only."""
    low: float | None = None
    high: float | None = None
    """Hard limits, inclusive, enforced by the parameter descriptor."""
    rule: str = ''
    """The rule its dataclass checks: '> 0', '>= 5', 'none, sine'; '' for none."""
    finite: bool = True
    """A float must be finite; when False, .inf is allowed too."""
    source: str = ''
    """The dataclass field(s) that define it: 'ArmParams.length'."""
    unset: bool = False
    """nan (or '' for a string) is allowed and means "not set"."""

    @property
    def section(self) -> str:
        """Home section of the parameter (the first listed)."""
        return self.sections[0]

    @property
    def unit(self) -> str:
        """Return the unit in the doc's first brackets ('N m^2'), or '' for none."""
        return unit_of(self.doc)


SOURCES: tuple[tuple[type, tuple[str, ...]], ...] = (
    (ArmParams, (SHARED,)),
    (GridSettings, (SHARED,)),
    (SimSettings, (SIM_NODE,)),
    (PlantOverrides, (SIM_NODE,)),
    (PDGains, (CONTROLLER_NODE,)),
    (DesiredShape, (CONTROLLER_NODE,)),
    (LoopSettings, (SIM_NODE,)),
    (NodeSettings, ()),
)
"""The config dataclasses whose fields are the parameters, with the params-file sections of
their fields (a field that names its own sections keeps them)."""


def _schema() -> tuple[Field, ...]:
    """Build one Field per parameter from the dataclasses of :data:`SOURCES`."""
    found: dict[str, Field] = {}
    for cls, sections in SOURCES:
        for p in parameters(cls):
            spec = p.spec
            field = Field(spec.sections or sections, p.name, p.kind, p.default, spec.doc,
                          spec.live, spec.low, spec.high, spec.rule, spec.finite,
                          f'{p.owner.__name__}.{p.attribute}', spec.unset)
            if not field.sections:
                raise TypeError(f'{field.source} names no params-file section')
            twin = found.get(p.name)
            if twin is None:
                found[p.name] = field
            elif replace(twin, source='') == replace(field, source=''):
                found[p.name] = replace(twin, source=f'{twin.source}, {field.source}')
            else:
                raise TypeError(f'{twin.source} and {field.source} declare {p.name} '
                                'differently: declare both with one function')
    return tuple(found.values())


SCHEMA: tuple[Field, ...] = _schema()
"""Every hyperarm parameter, generated from the config dataclasses."""
FIELDS: dict[str, Field] = {f.name: f for f in SCHEMA}
SPECS: dict[str, ParamSpec] = {p.name: p.spec for cls, _ in SOURCES for p in parameters(cls)}
"""The declaration of each parameter, with the rule :func:`coerce` checks."""


def coerce(name: str, value: Any) -> Any:
    """``value`` as the schema type of ``name``, or a ParameterError naming the rule."""
    field = FIELDS[name]
    if field.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(name, 'must be a number', value)
        try:
            number = float(value)
        except OverflowError:  # an int beyond the float range (YAML's ints have no bound)
            raise ParameterError(name, 'must be a finite number', value) from None
        if math.isnan(number) and field.unset:
            return math.nan  # the one nan object: dicts of values then compare equal
        if math.isnan(number) or (math.isinf(number) and field.finite):
            raise ParameterError(name, 'must be a finite number', value)
        value = number
    elif field.kind is int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(name, 'must be an integer', value)
    elif field.kind is bool:
        if not isinstance(value, bool):
            raise ParameterError(name, 'must be true or false', value)
    elif not isinstance(value, str):
        raise ParameterError(name, 'must be a string', value)
    # The rule its dataclass checks (> 0, >= 0, a choice) too: a live value that passed here
    # but broke it raised in the node's post-set callback, after the set had been accepted.
    return checked(name, field.kind, SPECS[name], value)


def shown(key: str) -> str:
    """Return a params-file key as a one-line message shows it: escaped if unprintable."""
    return key if key.isprintable() else key.encode('unicode_escape').decode('ascii')


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``NAME=VALUE`` from --set; VALUE is read as YAML (1e-3, .inf, true, words)."""
    name, sep, raw = text.partition('=')
    name = name.strip()
    if not sep or not name:
        raise ParameterError('--set', 'takes NAME=VALUE', text)
    if name not in FIELDS:
        raise ParameterError(shown(name), f'is not a parameter; known: {", ".join(FIELDS)}')
    raw = raw.strip()
    if not raw and FIELDS[name].kind is str:
        return name, coerce(name, '')  # YAML reads nothing as null; a string field means ''
    try:
        value = float(raw) if FIELDS[name].kind is float and raw.lower() not in (
            'true', 'false') else yaml.safe_load(raw)
    except YAML_ERRORS:
        value = raw
    return name, coerce(name, value)


def _flatten(tree: Mapping, where: str, prefix: str = '',
             seen: set[int] | None = None) -> Iterable[tuple[str, Any]]:
    """
    Yield (dotted name, value) of every leaf of ``tree``; ``where`` begins each error's name.

    A mapping met twice is refused: a YAML alias can make one nest itself (endless), or share
    one among many parents (exponentially many names), and a section never needs either.
    """
    seen = set() if seen is None else seen
    seen.add(id(tree))
    for key, value in tree.items():
        dotted = f'{prefix}{key}'
        if isinstance(value, Mapping):
            if id(value) in seen:
                raise ParameterError(f'{where}{shown(dotted)}', 'repeats a mapping already '
                                     'read in this section (a YAML alias): write it out')
            yield from _flatten(value, where, dotted + '.', seen)
        else:
            yield dotted, value


def read_params_file(path: Path) -> dict[str, Any]:
    """Dotted name -> value for every schema parameter in a ROS params file."""
    try:
        text = path.read_text()
    except OSError as err:
        raise ParameterError(str(path), f'cannot be read: {err.strerror}') from None
    except UnicodeDecodeError as err:
        raise ParameterError(str(path), f'is not UTF-8 text (byte {err.start})') from None
    try:
        document = yaml.safe_load(text)
    except YAML_ERRORS as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark else ''
        raise ParameterError(str(path), f'is not valid YAML{where}') from None
    if not isinstance(document, Mapping):
        raise ParameterError(str(path), 'must be a ROS params file (a mapping of node sections)')
    values: dict[str, Any] = {}
    seen: dict[str, set[str]] = {}
    for key, body in document.items():
        section = node_section(str(key))
        if section not in NODE_SECTIONS:
            continue  # other nodes' sections are theirs
        params = body.get('ros__parameters') if isinstance(body, Mapping) else None
        if not isinstance(params, Mapping):
            raise ParameterError(f'{path}: {section}', 'needs a ros__parameters mapping')
        for name, value in _flatten(params, f'{path}: {section}.'):
            if name not in FIELDS:
                raise ParameterError(f'{path}: {section}.{shown(name)}',
                                     'is not a hyperarm parameter')
            if section not in FIELDS[name].sections:
                raise ParameterError(f'{path}: {name}',
                                     f'belongs in the {FIELDS[name].section!r} section')
            value = coerce(name, value)
            if name in values and values[name] != value:
                raise ParameterError(f'{path}: {name}', 'differs between node sections')
            values[name] = value
            seen.setdefault(section, set()).add(name)
    for name in values:
        sections = FIELDS[name].sections
        missing = [sec for sec in sections if name not in seen.get(sec, ())]
        if len(sections) > 1 and missing:
            raise ParameterError(f'{path}: {name}', f'must be set in every section that '
                                 f'reads it: {", ".join(sections)} (missing in '
                                 f'{", ".join(missing)})')
    return values


NODE_SECTIONS = (SHARED, SIM_NODE, CONTROLLER_NODE)
"""The params-file sections hyperarm reads: every node's, then each node's own."""


def params_text(values: Mapping[str, Any]) -> str:
    """Write ``values`` as a ROS params file that :func:`read_params_file` reads back."""
    document: dict[str, Any] = {}
    for section in NODE_SECTIONS:
        tree: dict[str, Any] = {}
        for field in SCHEMA:
            if section in field.sections:
                *groups, leaf = field.name.split('.')
                node = tree
                for group in groups:
                    node = node.setdefault(group, {})
                node[leaf] = values[field.name]
        document[section_key(section)] = {'ros__parameters': tree}
    return yaml.safe_dump(document, sort_keys=False)


def preset_dirs() -> list[Path]:
    """Where preset names are looked up: the source tree, then the install's share/."""
    dirs = [Path(__file__).resolve().parents[2] / 'params',
            Path(sys.prefix) / 'share' / 'hyperarm' / 'params']
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory('hyperarm')) / 'params')
    except Exception:  # noqa: B902 - not in an ament environment, or hyperarm not in it
        pass
    return dirs


def resolve_preset(spec: str) -> Path:
    """Find a params file from its path, or from a preset name such as ``stable``."""
    path = Path(spec)
    if path.is_file():
        return path
    if path.suffix == '' and path.parent == Path('.'):  # a name; a folder of that name here
        for directory in preset_dirs():                # (a run's output, say) does not hide it
            candidate = directory / f'{spec}.yaml'
            if candidate.is_file():
                return candidate
    if path.exists():
        raise ParameterError(spec, 'is not a file')
    names = sorted({p.stem for d in preset_dirs() if d.is_dir() for p in d.glob('*.yaml')})
    raise ParameterError(spec, f'no such params file or preset (presets: {", ".join(names)})')


def arm_params(values: Mapping[str, Any]) -> ArmParams:
    """Build the arm constants from schema values: the ones the controller's law uses."""
    return ArmParams.from_values(values)


def plant_params(values: Mapping[str, Any]) -> ArmParams:
    """Build the simulated arm's constants: arm.* with the plant.* overrides that are set."""
    return PlantOverrides.from_values(values).apply(arm_params(values))


def defaults() -> dict[str, Any]:
    """Every parameter at its default, the one its dataclass field declares."""
    return {f.name: f.default for f in SCHEMA}
