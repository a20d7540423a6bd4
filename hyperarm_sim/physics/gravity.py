# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Gravity models h(q) of (2.1), each satisfying the bound (2.4) ||h(q)|| <= eta ||q||.

A model is a per-node profile and a compiled form f: h_i = profile_i f(q_i). The stepper
evaluates the load inside its compiled loop. A new model registers a builder in
``GRAVITY_MODELS``; a new functional form f adds one branch to ``gravity_load`` and
``gravity_slope`` (numba cannot cache kernels that take functions as arguments, and an
uncached kernel costs seconds of compilation in every process).

The stepper evaluates the sine load as ``FAST_SINE``: the same h with the vectorised sine of
:mod:`hyperarm_sim.physics.fast_sine`, within its ERROR_ULP ulp of the true sine. Everything
else (``GravityModel.load``, the Jacobians, the equilibria) uses libm's ``SINE``.
"""

from dataclasses import dataclass
import math
from typing import Callable

from hyperarm_sim.physics.fast_sine import scaled_sine
import numba
import numpy as np

NONE = 0
SINE = 1
FAST_SINE = 2
"""SINE with the vectorised sine: the form the stepper steps."""


@numba.njit(cache=True)
def gravity_load(kind, q, profile, out):
    """h_i into ``out``; ``kind`` selects the functional form (a compiled branch)."""
    if kind == FAST_SINE:
        scaled_sine(q, profile, out)
        return
    for i in range(q.shape[0]):
        if kind == SINE:
            out[i] = profile[i] * math.sin(q[i])
        else:
            out[i] = 0.0


@numba.njit(cache=True)
def gravity_slope(kind, q, profile, out):
    """dh_i/dq_i into ``out``."""
    for i in range(q.shape[0]):
        if kind == SINE or kind == FAST_SINE:
            out[i] = profile[i] * math.cos(q[i])
        else:
            out[i] = 0.0


@dataclass(frozen=True)
class GravityModel:
    """A gravity load evaluated node by node: h_i = profile_i * f_kind(q_i)."""

    name: str
    eta: float
    """The bound of (2.4): ||h(q)|| <= eta ||q||."""
    profile: np.ndarray
    kind: int
    """Which compiled form f of :func:`gravity_load` applies."""

    def load(self, q: np.ndarray) -> np.ndarray:
        """Return h(q) at every node."""
        q = np.ascontiguousarray(q, dtype=float)
        out = np.empty_like(q)
        gravity_load(self.kind, q, self.profile, out)
        return out

    def slope(self, q: np.ndarray) -> np.ndarray:
        """Return dh/dq at every node (h acts node by node: a diagonal Jacobian)."""
        q = np.ascontiguousarray(q, dtype=float)
        out = np.empty_like(q)
        gravity_slope(self.kind, q, self.profile, out)
        return out


def no_gravity(rho_g: float, length: float, s: np.ndarray) -> GravityModel:
    """Build h = 0: a horizontal arm, or the paper's Section 4, which gives no rho g."""
    return GravityModel('none', 0.0, np.zeros(s.size), NONE)


def sine_gravity(rho_g: float, length: float, s: np.ndarray) -> GravityModel:
    """Build h = rho_g (l - s) sin q: the weight beyond s, slope measured from vertical."""
    return GravityModel('sine', rho_g * length, rho_g * (length - s), SINE)


def stepping_kind(kind: int) -> int:
    """Return the form of ``kind`` that the stepper evaluates: FAST_SINE for SINE."""
    return FAST_SINE if kind == SINE else kind


GravityBuilder = Callable[[float, float, np.ndarray], GravityModel]
"""Builds a model from rho g [N/m], the arm length l [m] and the grid's arc lengths s [m]."""

GRAVITY_MODELS: dict[str, GravityBuilder] = {
    'none': no_gravity,
    'sine': sine_gravity,
}
