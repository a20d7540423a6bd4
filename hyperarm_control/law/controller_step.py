# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The controller's work on one state, without ROS: check it, answer it, sample the tracking.

The node decodes a state, hands q, q_t and the stamp to :meth:`ControllerStep.on_state` and
publishes what comes back: a :class:`Command` (with the tracking vector on every n-th
state) or a :class:`Rejection` with its reason.
"""

from dataclasses import dataclass
import math

from hyperarm_control.law.lyapunov import lyapunov
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.stability import LyapunovWeights
from hyperarm_sim.interface import TRACKING_FIELDS
from hyperarm_sim.physics.model import ArmModel
import numpy as np


def gravity_ratio(model: ArmModel, q: np.ndarray) -> float:
    """Return ||h(q)|| / ||q|| for one state, 0 at q = 0: (2.4) asks it to stay <= eta."""
    grid = model.grid
    size = float(grid.norm(q))
    return float(grid.norm(model.gravity.load(q))) / size if size > 0.0 else 0.0


@dataclass(frozen=True)
class Command:
    """The answer to a state: the moment, and the tracking sample if this state has one."""

    tau: float
    """Commanded tip moment, after the controller's actuator limit [N m]."""
    tracking: np.ndarray | None
    """Values in the order of TRACKING_FIELDS, or None between samples."""


@dataclass(frozen=True)
class Rejection:
    """A state that gets no command, and why (one line)."""

    reason: str


class ControllerStep:
    """
    The PD law (3.3) applied state by state, with the books the node's diagnostics report.

    ``law`` and ``weights`` may be replaced between states (live gains, a new certificate).
    """

    def __init__(self, model: ArmModel, law: PDLaw, weights: LyapunovWeights,
                 tracking_every: int = 1) -> None:
        if isinstance(tracking_every, bool) or not isinstance(tracking_every, int):
            raise TypeError('tracking_every must be an integer')
        self.model = model
        self.law = law
        self.weights = weights
        self.tracking_every = max(1, tracking_every)
        self.states = 0
        self.rejected = 0
        self.commands = 0
        self.saturated = 0
        """Commands the actuator limit cut back."""
        self.last_q: np.ndarray | None = None
        """q of the last answered state (a copy)."""

    def reject(self, reason: str) -> Rejection:
        """Count a state the node could not even decode, and say why."""
        self.states += 1
        self.rejected += 1
        return Rejection(reason)

    def check(self, q: np.ndarray, v: np.ndarray) -> str | None:
        """Return why the state (q, q_t) cannot be answered, or None if it can."""
        nodes = self.model.nodes
        if q.shape != (nodes,) or v.shape != (nodes,):
            return (f'state with {q.size} positions and {v.size} velocities; the arm has '
                    f'{nodes} nodes')
        if not (np.isfinite(q).all() and np.isfinite(v).all()):
            return 'state with non-finite values'
        return None

    def on_state(self, q: np.ndarray, v: np.ndarray, stamp_ns: int) -> Command | Rejection:
        """
        Answer the state stamped ``stamp_ns``: states 0, n, 2n, ... carry a tracking sample.

        The command is within the actuator limit, or there is none: a law that overflows
        (finite values near the float range can) to +-inf saturates at the limit, one that
        gives NaN is refused with a reason, and a tracking sample that is not finite is left
        out.
        """
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        reason = self.check(q, v)
        if reason is not None:
            return self.reject(reason)
        law = self.law  # one law for the command and its tracking sample
        tau = law(q, v)  # compiled: an overflowing sum is inf (then clipped) or NaN, no error
        if not math.isfinite(tau):
            return self.reject('state the law cannot answer (its moment is not finite)')
        self.states += 1
        self.commands += 1
        if abs(tau) >= law.gains.tau_limit:
            self.saturated += 1
        self.last_q = q.copy()
        if (self.commands - 1) % self.tracking_every:
            return Command(tau, None)
        try:  # Python floats raise where numpy's give inf: e**2 of a huge finite e does
            with np.errstate(all='ignore'):
                sample = self.tracking(law, q, v, tau, stamp_ns)
        except ArithmeticError:
            sample = None
        return Command(tau, sample if sample is not None and np.isfinite(sample).all()
                       else None)

    def tracking(self, law: PDLaw, q: np.ndarray, v: np.ndarray, tau: float,
                 stamp_ns: int) -> np.ndarray:
        """Return y, y_d, e, e_dot, V (3.13), tau and t [s] (TRACKING_FIELDS) under ``law``."""
        model = self.model
        e = float(law.error(q))
        e_dot = float(law.output(v))
        e_ddot = float(law.output(model.acceleration(q, v, tau)))
        energy = float(lyapunov(self.weights, model.arm.inertia_density, e, e_dot, e_ddot))
        sample = {'y': e + law.y_desired, 'y_d': law.y_desired, 'e': e, 'e_dot': e_dot,
                  'V': energy, 'tau': tau, 't': stamp_ns * 1e-9}
        return np.array([sample[name] for name in TRACKING_FIELDS])

    def gravity_ratio(self) -> float:
        """Observed ||h(q)|| / ||q|| of the last answered state (0 before any)."""
        return 0.0 if self.last_q is None else gravity_ratio(self.model, self.last_q)
