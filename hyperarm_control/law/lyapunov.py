# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The Lyapunov function (3.13) along a run."""

from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.stability import LyapunovWeights
from hyperarm_sim.physics.model import ArmModel
import numpy as np


def error_acceleration(model: ArmModel, law: PDLaw, q: np.ndarray, v: np.ndarray,
                       tau: np.ndarray) -> np.ndarray:
    """Return e'' = int w q_tt ds, exactly, for states q, v (rows) under moments tau."""
    q, v = np.atleast_2d(q), np.atleast_2d(v)
    acc = np.array([model.acceleration(qi, vi, ti) for qi, vi, ti in
                    zip(q, v, np.broadcast_to(tau, q.shape[:1]))])
    return law.output(acc)


def lyapunov(weights: LyapunovWeights, inertia_density: float, e: np.ndarray,
             e_dot: np.ndarray, e_ddot: np.ndarray) -> np.ndarray:
    """V = 1/2 (alpha e^2 + beta I_rho e'^2 + gamma I_rho e e''), (3.13)."""
    return 0.5 * (weights.alpha * e**2 + weights.beta * inertia_density * e_dot**2
                  + weights.gamma * inertia_density * e * e_ddot)
