# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The boundary PD law (3.3).

    tau = tau_d - EI w_s(0) (q(t, 0) - q_d(0)) - k1 e - k2 e_dot,   e = int w (q - q_d) ds

clipped to the actuator limit. The law is affine in the state, so it is built once as a
:class:`LinearFeedback`, which both the compiled stepper and the controller node evaluate.
Its settings, :class:`PDGains` and :class:`DesiredShape`, are defined with the parameter
schema in :mod:`hyperarm_sim.config.settings`.
"""

from typing import Any, Mapping

from hyperarm_control.law.output import OutputFunctional
from hyperarm_sim.config.settings import DesiredShape, PDGains
from hyperarm_sim.config.typed import parameter_names
from hyperarm_sim.physics.arm import ArmParams
from hyperarm_sim.physics.feedback import LinearFeedback
import numpy as np


class PDLaw:
    """(3.3) for one arm, grid, desired shape and gain set."""

    PARAMETERS = parameter_names(PDGains) + parameter_names(DesiredShape)
    """The schema parameters a law is built from (its gains and q_d): the law's one list."""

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
        """Build the law from schema values: those of :data:`PARAMETERS`."""
        return cls(arm, output, DesiredShape.from_values(values), PDGains.from_values(values))

    def error(self, q: np.ndarray) -> np.ndarray:
        """Return e = int w (q - q_d) ds (3.8), along the last axis."""
        return self.output(q) - self.y_desired

    def __call__(self, q: np.ndarray, v: np.ndarray) -> float:
        """Return the commanded tip moment, after the actuator limit."""
        return float(self.feedback(q, v))
