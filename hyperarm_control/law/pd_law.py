# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The boundary PD law (3.3).

    tau = tau_d - EI w_s(0) (q(t, 0) - q_d(0)) - k1 e - k2 e_dot,   e = int w (q - q_d) ds

clipped to the actuator limit. The law is affine in the state, so it is built once as a
:class:`LinearFeedback`, which both the compiled stepper and the controller node evaluate.
"""

from dataclasses import dataclass
import math
from typing import Any, Mapping

from hyperarm_control.law.desired import DesiredShape
from hyperarm_control.law.output import OutputFunctional
from hyperarm_sim.errors import ParameterError, require_finite
from hyperarm_sim.physics.arm import ArmParams
from hyperarm_sim.physics.feedback import LinearFeedback
import numpy as np


@dataclass(frozen=True)
class PDGains:
    """Controller settings of (3.3)."""

    k1: float = 18.0
    """Proportional gain on e [N m / (rad m)]."""
    k2: float = 2.0
    """Derivative gain on e_dot [N m s / (rad m)]."""
    tau_d: float = -3.8
    """Feed-forward tip moment tau^d [N m]."""
    tau_limit: float = math.inf
    """Actuator limit |tau| <= tau_limit [N m]."""

    def __post_init__(self) -> None:
        for name in ('k1', 'k2', 'tau_d'):
            object.__setattr__(self, name, require_finite(name, getattr(self, name)))
        limit = float(self.tau_limit) if isinstance(self.tau_limit, (int, float)) \
            and not isinstance(self.tau_limit, bool) else self.tau_limit
        if not (isinstance(limit, float) and limit > 0.0):
            raise ParameterError('tau_limit', 'must be > 0 (.inf for none)', self.tau_limit)
        object.__setattr__(self, 'tau_limit', limit)


class PDLaw:
    """(3.3) for one arm, grid, desired shape and gain set."""

    def __init__(self, arm: ArmParams, output: OutputFunctional, desired: DesiredShape,
                 gains: PDGains) -> None:
        self.arm = arm
        self.output = output
        self.desired = desired
        self.gains = gains
        self.q_desired = desired.sample(output.grid)
        self.y_desired = float(output(self.q_desired))
        base = arm.bending_stiffness * output.base_slope
        gain_q = -gains.k1 * output.kernel
        gain_q[0] -= base
        offset = gains.tau_d + base * self.q_desired[0] + gains.k1 * self.y_desired
        self.feedback = LinearFeedback(offset, gain_q, -gains.k2 * output.kernel,
                                       gains.tau_limit)

    @classmethod
    def from_values(cls, arm: ArmParams, output: OutputFunctional,
                    values: Mapping[str, Any]) -> 'PDLaw':
        """Build the law from schema values (k1, k2, tau_d, tau_limit, desired.*)."""
        desired = DesiredShape(values['desired.amplitude'], values['desired.wavenumber'])
        gains = PDGains(values['k1'], values['k2'], values['tau_d'], values['tau_limit'])
        return cls(arm, output, desired, gains)

    def error(self, q: np.ndarray) -> np.ndarray:
        """Return e = int w (q - q_d) ds (3.8), along the last axis."""
        return self.output(q) - self.y_desired

    def __call__(self, q: np.ndarray, v: np.ndarray) -> float:
        """Return the commanded tip moment, after the actuator limit."""
        return float(self.feedback(q, v))
