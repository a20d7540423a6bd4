# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
How the simulator's loop runs: its parameters, apart from the loop that uses them.

Here rather than beside :class:`~hyperarm_sim.loop.sim_loop.SimLoop` so that reading the
parameter schema (the recorder, the CLI, the analysis) does not load the stepper's kernels.
"""

from dataclasses import dataclass
from typing import Any, Mapping

from hyperarm_sim.config.settings import SECTION4_TAU_D, tau_limit_param
from hyperarm_sim.config.typed import from_values, param, Settings
from hyperarm_sim.errors import ParameterError

NS_PER_S = 1_000_000_000

START_ON_FIRST_COMMAND, START_IMMEDIATELY = 'on_first_command', 'immediately'
START_MODES = (START_ON_FIRST_COMMAND, START_IMMEDIATELY)
STALE_HOLD, STALE_PAUSE = 'hold', 'pause'
STALE_MODES = (STALE_HOLD, STALE_PAUSE)


@dataclass(frozen=True)
class LoopSettings(Settings):
    """How the loop runs; the live ones change through the loop's setters."""

    period_ns: int
    """Control period [ns]: one tick of the stepper, one state in lockstep."""
    lockstep: bool = param(False, 'advance one control period per answered state, and own '
                           '/clock')
    tau_limit: float = tau_limit_param()
    """Applied to every moment, the safe one included."""
    safe_moment: float = param(SECTION4_TAU_D, 'tip moment held while commands are stale '
                               '[N m]; presets set it to tau_d', live=True)
    command_timeout: float = param(0.1, 'a command older than this [s] is stale: hold '
                                   'safe_moment instead; lockstep sends the state again',
                                   live=True, low=1e-3, high=60.0, above=0.0)
    stop_after: float = param(0.0, 'stop stepping at this simulated time [s]; 0 runs forever',
                              live=True, low=0.0, high=1e9, at_least=0.0)
    wait_for_subscribers: int = param(0, 'hold the initial state, unpublished, until '
                                      'the state topic has this many subscribers (the '
                                      'controller, a recorder); lockstep waits for at least one',
                                      at_least=0)
    wait_for_all_readers: bool = param(False, 'hold the initial state, unpublished, until '
                                       'every topic the simulator publishes has a reader (a '
                                       'recorder), so that a bag begins with the first state')
    start: str = param(START_ON_FIRST_COMMAND, 'free run: on_first_command offers the initial '
                       'state every control period, and advances simulated time only once a '
                       'command answers one; immediately steps from the first period under '
                       'safe_moment, controller or not', choices=START_MODES)
    stale_commands: str = param(STALE_HOLD, 'free run, while commands are stale: hold applies '
                                'safe_moment and keeps stepping, as the arm would; pause stops '
                                'simulated time until commands resume (for development, where a '
                                'controller is restarted)', live=True, choices=STALE_MODES)
    recovery_window: float = param(2.03, 'the longest open loop under safe_moment, from the '
                                   "closed loop's rest point, after which the law still brings "
                                   'the arm back [s] (`hyperarm certify`); the watchdog reports '
                                   'against it; 0: unknown. The default is the default '
                                   "preset's", at_least=0.0, finite=False)
    backbone_every: int = 1
    """Ticks between backbones."""

    def __post_init__(self) -> None:
        for name in ('period_ns', 'backbone_every'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ParameterError(name, 'must be an integer', value)
        if self.period_ns <= 0:
            raise ParameterError('control_period', 'must be > 0', self.period_ns * 1e-9)
        if self.backbone_every < 1:
            raise ParameterError('backbone_period', 'must be at least one control period',
                                 self.backbone_every)
        super().__post_init__()

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> 'LoopSettings':
        """Build from schema values (:mod:`hyperarm_sim.config.params`)."""
        period = values['control_period']
        return from_values(cls, values, period_ns=round(period * 1e9),
                           backbone_every=max(1, round(values['backbone_period'] / period)))

    @property
    def readers_needed(self) -> int:
        """State readers to wait for: lockstep needs one, or it would step for nobody."""
        return max(self.wait_for_subscribers, int(self.lockstep))

    @property
    def stop_ticks(self) -> int:
        """
        Return the control periods to run before stopping; 0 runs forever.

        Whole periods are counted because simulated time summed tick by tick drifts off the
        decimal stop time.
        """
        return round(self.stop_after * NS_PER_S / self.period_ns)

    @property
    def timeout_ns(self) -> int:
        """command_timeout [ns]."""
        return round(self.command_timeout * NS_PER_S)
