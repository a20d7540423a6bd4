# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
A run's settings beside the arm's constants: grid, time stepping, shapes, gains and nodes.

Frozen dataclasses whose fields are parameters (:mod:`hyperarm_sim.config.typed`), ROS-free. The
controller's gains and desired shape are defined here, on the simulator's side, because the
parameter schema that every node shares is generated from them; the law that uses them is
:mod:`hyperarm_control.law.pd_law`. The simulator loop's own settings are
:class:`hyperarm_sim.loop.sim_loop.LoopSettings`.
"""

from dataclasses import dataclass, field
from typing import Any, ClassVar

from hyperarm_sim.config.typed import param, Settings
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import CONTROLLER_NODE, SIM_NODE
from hyperarm_sim.physics.grid import Grid, MIN_NODES
from hyperarm_sim.physics.stepper import ArmState
import numpy as np

SECTION4_TAU_D = -3.8
"""tau_d of the paper's Section 4 [N m]: the default feed-forward, and the moment the
simulator holds by default while commands are stale."""


class CosineShape:
    """
    q(s) = A cos(k s) with A = ``amplitude`` [rad], k = ``wavenumber`` [1/m].

    The shapes of Section 4, the desired and the initial one. q'(0) = 0, as (2.3) requires.
    The one place A cos(k s) is written.
    """

    amplitude: float
    wavenumber: float

    def sample(self, grid: Grid) -> np.ndarray:
        """Return q at the nodes of ``grid``."""
        return self.amplitude * np.cos(self.wavenumber * grid.s)

    @property
    def lam(self) -> float:
        """Return lambda = k^2 of q'' = -lambda q [1/m^2]."""
        return self.wavenumber ** 2

    def tip_moment(self, bending_stiffness: float, length: float) -> float:
        """Return EI q'(l): the tip moment (2.3) that the shape's own slope demands [N m]."""
        return float(-bending_stiffness * self.amplitude * self.wavenumber
                     * np.sin(self.wavenumber * length))


@dataclass(frozen=True)
class InitialShape(CosineShape, Settings):
    """q(0, s) = A cos(k s); the run starts at rest, q_t(0, s) = 0."""

    PREFIX: ClassVar[str] = 'initial.'

    amplitude: float = param(0.0, 'amplitude A of the initial shape q(0, s) = A cos(k s) [rad]')
    wavenumber: float = param(0.0, 'wavenumber k of the initial shape q(0, s) = A cos(k s) '
                              '[1/m]')


@dataclass(frozen=True)
class DesiredShape(CosineShape, Settings):
    """The desired shape q_d(s) = A cos(k s) of Section 4."""

    PREFIX: ClassVar[str] = 'desired.'

    amplitude: float = param(1.8, 'amplitude A of the desired shape q_d(s) = A cos(k s) [rad]',
                             live=True, low=-1.0e3, high=1.0e3)
    wavenumber: float = param(1.5, 'wavenumber k of the desired shape q_d(s) = A cos(k s) '
                              '[1/m]', live=True, low=-1.0e3, high=1.0e3)


@dataclass(frozen=True)
class GridSettings(Settings):
    """The semi-discretisation's grid; its length is the arm's."""

    PREFIX: ClassVar[str] = 'grid.'

    nodes: int = param(101, 'grid nodes, both ends included', at_least=MIN_NODES)

    def grid(self, length: float) -> Grid:
        """Return the grid on [0, ``length``]."""
        return Grid(length, self.nodes)


@dataclass(frozen=True)
class SimSettings(Settings):
    """Time stepping and initial state of a run."""

    dt: float = param(1.0e-3, 'physics step [s], below the CFL limit', above=0.0)
    control_period: float = param(1.0e-3, 'state publish and control period [s], a whole '
                                  'multiple of dt', above=0.0)
    initial: InitialShape = field(default_factory=InitialShape)

    def __post_init__(self) -> None:
        super().__post_init__()
        ratio = self.control_period / self.dt
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ParameterError('control_period', f'must be a whole multiple of dt = {self.dt}',
                                 self.control_period)

    @property
    def steps_per_tick(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period / self.dt)

    def initial_state(self, grid: Grid) -> ArmState:
        """Build q(0, s) = A cos(k s), q_t(0, s) = 0."""
        return ArmState(self.initial.sample(grid), np.zeros(grid.nodes))


DEFAULT_TAU_LIMIT = 18.85
"""EI kappa_max of the default (Section 4) arm: EI = 1.5 N m^2, kappa_max = 4 pi rad/m [N m]."""


def tau_limit_param() -> Any:
    """Declare ``tau_limit``, which the controller's gains and the simulator's loop share."""
    return param(DEFAULT_TAU_LIMIT, 'actuator limit |tau| [N m], finite: the controller '
                 'saturates its command at it, the simulator clips the moment it applies; the '
                 'presets set EI kappa_max, the moment that bends the tip to the largest '
                 'curvature kappa_max', sections=(CONTROLLER_NODE, SIM_NODE), above=0.0)


@dataclass(frozen=True)
class PDGains(Settings):
    """Controller settings of (3.3)."""

    k1: float = param(18.0, 'proportional gain k1 of (3.3), on e [N m/(rad m)]', live=True,
                      low=0.0, high=1.0e6)
    k2: float = param(2.0, 'derivative gain k2 of (3.3), on e_dot [N m s/(rad m)]', live=True,
                      low=0.0, high=1.0e6)
    tau_d: float = param(SECTION4_TAU_D, 'feed-forward tip moment tau^d [N m]', live=True,
                         low=-1.0e6, high=1.0e6)
    tau_limit: float = tau_limit_param()


@dataclass(frozen=True)
class NodeSettings(Settings):
    """What the nodes publish beside the control loop, and the controller's gain gate."""

    backbone_period: float = param(0.05, 'period of the /hyperarm/backbone marker, in '
                                   'simulated time [s]', low=1e-3, high=60.0,
                                   sections=(SIM_NODE,))
    diagnostics_period: float = param(1.0, 'period of /diagnostics [s]', low=1e-2, high=60.0,
                                      sections=(SIM_NODE, CONTROLLER_NODE))
    tracking_every: int = param(10, 'publish /hyperarm/tracking for every n-th state (1: all; '
                                '10: 100 Hz at 1 kHz)', sections=(CONTROLLER_NODE,), at_least=1)
    enforce_gain_conditions: bool = param(True, 'reject live gain changes that break the gain '
                                          'conditions', live=True, sections=(CONTROLLER_NODE,))
