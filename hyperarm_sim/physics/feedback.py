# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Affine state feedback for the tip moment, the form every tau in hyperarm takes.

Open loop (a constant moment) and the PD law (3.3) are both
tau = clip(offset + gain_q . q + gain_v . q_t, -limit, limit), so the stepper can evaluate the
law inside its compiled loop without knowing anything about control.
"""

from dataclasses import dataclass
import math

from hyperarm_sim.errors import ParameterError
import numba
import numpy as np

# Reassociation lets LLVM vectorise the sums; NaN and inf semantics stay (the guard needs them).
FASTMATH = {'reassoc', 'contract', 'arcp', 'nsz'}


@numba.njit(cache=True, fastmath=FASTMATH)
def feedback_moment(offset, gain_q, gain_v, limit, q, v):
    """
    Evaluate clip(offset + gain_q . q + gain_v . v, -limit, limit); NaN stays NaN.

    The stepper's compiled loop and every node call this one function, so a lockstep run
    over DDS computes the same moments, bit for bit, as an offline run.
    """
    tau = offset
    for i in range(q.shape[0]):
        tau += gain_q[i] * q[i] + gain_v[i] * v[i]
    if tau != tau:
        return tau
    return min(max(tau, -limit), limit)


@dataclass(frozen=True)
class LinearFeedback:
    """tau = clip(offset + gain_q . q + gain_v . q_t, -limit, limit) [N m]."""

    offset: float
    gain_q: np.ndarray
    gain_v: np.ndarray
    limit: float = math.inf

    def __post_init__(self) -> None:
        for name in ('gain_q', 'gain_v'):
            gain = np.ascontiguousarray(getattr(self, name), dtype=float)
            gain.flags.writeable = False
            object.__setattr__(self, name, gain)
        if self.gain_q.shape != self.gain_v.shape or self.gain_q.ndim != 1:
            raise ValueError('gain_q and gain_v must be 1-D arrays of one length')
        if not math.isfinite(self.offset):
            raise ParameterError('tau offset', 'must be finite', self.offset)
        if not self.limit > 0.0:
            raise ParameterError('tau_limit', 'must be > 0', self.limit)

    @classmethod
    def constant(cls, tau: float, nodes: int, limit: float = math.inf) -> 'LinearFeedback':
        """Open loop: hold the moment tau."""
        zeros = np.zeros(nodes)
        return cls(float(tau), zeros, zeros, limit)

    def unclipped(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Evaluate the law before the actuator limit; q and v may carry batch axes."""
        return self.offset + np.asarray(q) @ self.gain_q + np.asarray(v) @ self.gain_v

    def __call__(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return the moment the actuator applies, for one state or a batch (rows)."""
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        if q.ndim == 1:
            return feedback_moment(self.offset, self.gain_q, self.gain_v, self.limit,
                                   np.ascontiguousarray(q), np.ascontiguousarray(v))
        return np.clip(self.unclipped(q, v), -self.limit, self.limit)
