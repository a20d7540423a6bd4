# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""What the simulator reports besides q and q_t: bending moment and the backbone curve."""

from hyperarm_sim.physics.model import ArmModel
import numpy as np


def bending_moment(model: ArmModel, q: np.ndarray, tau: float) -> np.ndarray:
    """
    Return EI q_s at every node, with the boundary values (2.3) imposes [N m].

    Centred differences inside; q_s(0) = 0 and EI q_s(l) = tau at the ends, which is what the
    ghost nodes carry. Curvature is this divided by EI.
    """
    q = np.asarray(q, dtype=float)
    slope = np.empty_like(q)
    slope[1:-1] = (q[2:] - q[:-2]) / (2.0 * model.grid.spacing)
    slope[0] = 0.0
    slope[-1] = tau / model.arm.bending_stiffness
    return model.arm.bending_stiffness * slope


def backbone(model: ArmModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the backbone curve r(s) = (x, z) of slope q measured from the vertical [m].

    The base is at the origin and q = 0 hangs straight down (-z), the rest shape that the
    sine gravity model restores.
    """
    s = model.grid.s
    return _cumulative_trapezoid(np.sin(q), s), -_cumulative_trapezoid(np.cos(q), s)


def _cumulative_trapezoid(y: np.ndarray, s: np.ndarray) -> np.ndarray:
    """
    Return the trapezoid integral of y from s[0] to each s, 0 at s[0].

    scipy.integrate.cumulative_trapezoid(y, s, initial=0) to rounding, without importing
    scipy.integrate, and scipy.special with it, at every simulator's start.
    """
    out = np.zeros_like(y)
    np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(s), out=out[1:])
    return out
