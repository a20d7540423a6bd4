# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Every hyperarm parameter: name, params-file section, type, default, limits and meaning.

A preset is a ROS 2 params file: the arm constants sit in the ``/**:`` section that every
node reads, the simulator's and controller's own settings in ``/**/hyperarm_sim:`` and
``/**/hyperarm_controller:``, which match those nodes in any namespace (a plain
``hyperarm_sim:`` matches only ``/hyperarm_sim``, and is read too). Nested keys are ROS's
dotted parameter names (``arm.length``).
The CLI, the nodes and the bag analysis all read parameters through this one schema.
"""

from dataclasses import dataclass
import math
from pathlib import Path
import sys
from typing import Any, Iterable, Mapping

from hyperarm_sim.errors import ParameterError, require_finite, require_positive
from hyperarm_sim.interface import CONTROLLER_NODE, SIM_NODE
from hyperarm_sim.physics.arm import ArmParams
from hyperarm_sim.physics.grid import Grid
from hyperarm_sim.physics.stepper import ArmState
import numpy as np
import yaml

SHARED = '/**'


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

    @property
    def section(self) -> str:
        """Home section of the parameter (the first listed)."""
        return self.sections[0]


SCHEMA: tuple[Field, ...] = (
    Field((SHARED,), 'arm.length', float, 1.0, 'arm length l [m]'),
    Field((SHARED,), 'arm.inertia_density', float, 1.0,
          'rotational inertia density I_rho [kg m]'),
    Field((SHARED,), 'arm.bending_stiffness', float, 1.5, 'bending stiffness EI [N m^2]'),
    Field((SHARED,), 'arm.damping', float, 0.5, 'equivalent damping b [N m s/rad per m]'),
    Field((SHARED,), 'arm.elastic', float, 15.0, 'elastic coefficient c [N m/rad per m]'),
    Field((SHARED,), 'arm.rho_g', float, 0.0, 'gravity load density rho g [N/m]; eta = rho_g l'),
    Field((SHARED,), 'arm.gravity_model', str, 'none', "gravity model h(q): 'none' or 'sine'"),
    Field((SHARED,), 'grid.nodes', int, 101, 'grid nodes, both ends included'),
    Field((SIM_NODE,), 'dt', float, 1.0e-3, 'physics step [s], below the CFL limit'),
    Field((SIM_NODE,), 'control_period', float, 1.0e-3,
          'state publish and control period [s], a whole multiple of dt'),
    Field((SIM_NODE,), 'initial.amplitude', float, 0.0,
          'q(0, s) = amplitude cos(wavenumber s) [rad]'),
    Field((SIM_NODE,), 'initial.wavenumber', float, 0.0, 'of the initial shape [1/m]'),
    Field((SIM_NODE,), 'lockstep', bool, False,
          'advance one control period per answered state, and own /clock'),
    Field((SIM_NODE,), 'command_timeout', float, 0.1,
          'a command older than this [s] is stale: hold safe_moment instead', True, 1e-3, 60.0),
    Field((SIM_NODE,), 'safe_moment', float, -3.8,
          'tip moment held while commands are stale [N m]; presets set it to tau_d', True),
    Field((SIM_NODE,), 'stop_after', float, 0.0,
          'stop stepping at this simulated time [s]; 0 runs forever', True, 0.0, 1e9),
    Field((SIM_NODE,), 'wait_for_subscribers', int, 0,
          'hold the initial state, unpublished, until /hyperarm/state has this many '
          'subscribers (the controller, a recorder); lockstep waits for at least one'),
    Field((SIM_NODE,), 'wait_for_all_readers', bool, False,
          'hold the initial state, unpublished, until every topic the simulator publishes '
          'has a reader (a recorder), so that a bag begins with the first state'),
    Field((SIM_NODE,), 'start_on_answer', bool, False,
          'free run: once the subscribers are there, offer the initial state every 10 ms '
          'until a command answers it, and start the clock only then'),
    Field((SIM_NODE,), 'backbone_period', float, 0.05,
          'period of the /hyperarm/backbone marker, in simulated time [s]', False, 1e-3, 60.0),
    Field((SIM_NODE, CONTROLLER_NODE), 'diagnostics_period', float, 1.0,
          'period of /diagnostics [s]', False, 1e-2, 60.0),
    Field((CONTROLLER_NODE,), 'k1', float, 18.0, 'proportional gain k1 of (3.3)', True,
          0.0, 1.0e6),
    Field((CONTROLLER_NODE,), 'k2', float, 2.0, 'derivative gain k2 of (3.3)', True,
          0.0, 1.0e6),
    Field((CONTROLLER_NODE,), 'tau_d', float, -3.8, 'feed-forward tip moment tau^d [N m]',
          True, -1.0e6, 1.0e6),
    Field((CONTROLLER_NODE,), 'desired.amplitude', float, 1.8,
          'q_d(s) = amplitude cos(wavenumber s) [rad]', True, -1.0e3, 1.0e3),
    Field((CONTROLLER_NODE,), 'desired.wavenumber', float, 1.5, 'of the desired shape [1/m]',
          True, -1.0e3, 1.0e3),
    Field((CONTROLLER_NODE, SIM_NODE), 'tau_limit', float, math.inf,
          'actuator limit |tau| [N m]; the controller clips its command, the simulator the '
          'moment it applies'),
    Field((CONTROLLER_NODE,), 'tracking_every', int, 10,
          'publish /hyperarm/tracking for every n-th state (1: all; 10: 100 Hz at 1 kHz)'),
    Field((CONTROLLER_NODE,), 'enforce_gain_conditions', bool, True,
          'reject live gain changes that break the gain conditions', True),
)
FIELDS: dict[str, Field] = {f.name: f for f in SCHEMA}


def coerce(name: str, value: Any) -> Any:
    """``value`` as the schema type of ``name``, or a ParameterError naming the rule."""
    field = FIELDS[name]
    if field.kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(name, 'must be a number', value)
        number = float(value)
        if math.isnan(number) or (math.isinf(number) and name != 'tau_limit'):
            raise ParameterError(name, 'must be a finite number', value)
        return number
    if field.kind is int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(name, 'must be an integer', value)
        return value
    if field.kind is bool:
        if not isinstance(value, bool):
            raise ParameterError(name, 'must be true or false', value)
        return value
    if not isinstance(value, str):
        raise ParameterError(name, 'must be a string', value)
    return value


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``NAME=VALUE`` from --set; VALUE is read as YAML (1e-3, .inf, true, words)."""
    name, sep, raw = text.partition('=')
    name = name.strip()
    if not sep or not name:
        raise ParameterError('--set', 'takes NAME=VALUE', text)
    if name not in FIELDS:
        raise ParameterError(name, f'is not a parameter; known: {", ".join(FIELDS)}')
    raw = raw.strip()
    try:
        value = float(raw) if FIELDS[name].kind is float and raw.lower() not in (
            'true', 'false') else yaml.safe_load(raw)
    except (ValueError, yaml.YAMLError):
        value = raw
    return name, coerce(name, value)


def _flatten(tree: Mapping, prefix: str = '') -> Iterable[tuple[str, Any]]:
    for key, value in tree.items():
        dotted = f'{prefix}{key}'
        if isinstance(value, Mapping):
            yield from _flatten(value, dotted + '.')
        else:
            yield dotted, value


def read_params_file(path: Path) -> dict[str, Any]:
    """Dotted name -> value for every schema parameter in a ROS params file."""
    try:
        document = yaml.safe_load(path.read_text())
    except OSError as err:
        raise ParameterError(str(path), f'cannot be read: {err.strerror}') from None
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark else ''
        raise ParameterError(str(path), f'is not valid YAML{where}') from None
    if not isinstance(document, Mapping):
        raise ParameterError(str(path), 'must be a ROS params file (a mapping of node sections)')
    values: dict[str, Any] = {}
    seen: dict[str, set[str]] = {}
    for key, body in document.items():
        section = node_section(str(key))
        if section not in (SHARED, SIM_NODE, CONTROLLER_NODE):
            continue  # other nodes' sections are theirs
        params = body.get('ros__parameters') if isinstance(body, Mapping) else None
        if not isinstance(params, Mapping):
            raise ParameterError(f'{path}: {section}', 'needs a ros__parameters mapping')
        for name, value in _flatten(params):
            if name not in FIELDS:
                raise ParameterError(f'{path}: {section}.{name}', 'is not a hyperarm parameter')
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


def preset_dirs() -> list[Path]:
    """Where preset names are looked up: the source tree, then the install's share/."""
    dirs = [Path(__file__).resolve().parents[1] / 'params',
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
    if path.exists():
        raise ParameterError(spec, 'is not a file')
    if path.suffix == '' and path.parent == Path('.'):
        for directory in preset_dirs():
            candidate = directory / f'{spec}.yaml'
            if candidate.is_file():
                return candidate
    names = sorted({p.stem for d in preset_dirs() if d.is_dir() for p in d.glob('*.yaml')})
    raise ParameterError(spec, f'no such params file or preset (presets: {", ".join(names)})')


def arm_params(values: Mapping[str, Any]) -> ArmParams:
    """Build the arm constants from schema values."""
    return ArmParams(values['arm.length'], values['arm.inertia_density'],
                     values['arm.bending_stiffness'], values['arm.damping'],
                     values['arm.elastic'], values['arm.rho_g'], values['arm.gravity_model'])


def defaults() -> dict[str, Any]:
    """Every parameter at its schema default."""
    return {f.name: f.default for f in SCHEMA}


@dataclass(frozen=True)
class SimSettings:
    """Time stepping and initial state of a run."""

    dt: float
    control_period: float
    initial_amplitude: float = 0.0
    initial_wavenumber: float = 0.0

    def __post_init__(self) -> None:
        require_positive('dt', self.dt)
        require_positive('control_period', self.control_period)
        require_finite('initial.amplitude', self.initial_amplitude)
        require_finite('initial.wavenumber', self.initial_wavenumber)
        ratio = self.control_period / self.dt
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ParameterError('control_period', f'must be a whole multiple of dt = {self.dt}',
                                 self.control_period)

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> 'SimSettings':
        """Build from schema values."""
        return cls(values['dt'], values['control_period'], values['initial.amplitude'],
                   values['initial.wavenumber'])

    @property
    def steps_per_tick(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period / self.dt)

    def initial_state(self, grid: Grid) -> ArmState:
        """Build q(0, s) = A cos(k s), q_t(0, s) = 0."""
        q0 = self.initial_amplitude * np.cos(self.initial_wavenumber * grid.s)
        return ArmState(q0, np.zeros(grid.nodes))
