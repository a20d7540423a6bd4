# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The Lyapunov argument of Theorem 1 and Remark 1, checked at the searched weights.

The certificate finds alpha, beta, gamma that satisfy (3.5)-(3.7) and make (3.17) negative
definite as printed. This module asks what the proof then claims: that V of (3.13) is
positive definite and decreases along the error dynamics (3.18), at the rate of Remark 1,
(3.19)-(3.21). Along the exact error dynamics without gravity,
    I_rho e'' = -(b + k2) e' - (k1 - c + lambda_h EI) e,
V and dV/dt are quadratic forms in (e, e'), so both claims are eigenvalue questions.
"""

from dataclasses import dataclass

from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.stability import (error_dynamics, LyapunovWeights,
                                            proof_coefficients)
from hyperarm_sim.physics.model import ArmModel
import numpy as np


@dataclass(frozen=True)
class ExponentialBound:
    """Remark 1: V(t) <= V(0) exp(-2 m* / M* t), (3.19)-(3.21)."""

    m_star: float
    """The largest m* with dV/dt < -m* (e^2 + e'^2) from (3.17); <= 0: no bound."""
    big_m_star: float
    """M* = max(alpha, beta I_rho) of (3.19)."""

    @property
    def rate(self) -> float:
        """Return 2 m* / M*, the decay rate of V that Remark 1 guarantees [1/s]."""
        return 2.0 * self.m_star / self.big_m_star

    def to_dict(self) -> dict:
        """JSON form."""
        return {'m_star': self.m_star, 'M_star': self.big_m_star, 'guaranteed_rate': self.rate}


def exponential_bound(model: ArmModel, law: PDLaw, weights: LyapunovWeights
                      ) -> ExponentialBound:
    """
    Return Remark 1's bound at ``weights``.

    m* is the smallest eigenvalue of [[Q, -X+/2], [-X+/2, P]], X+ = max(X, 0): the
    quadratic form of (3.17) on |e|, |e'| >= 0 is at most -m* (e^2 + e'^2), and no larger
    m* does that.
    """
    cross, p, q = proof_coefficients(model, law, weights.alpha, weights.beta, weights.gamma)
    half = 0.5 * max(float(cross), 0.0)
    m_star = float(np.linalg.eigvalsh(np.array([[q, -half], [-half, p]], dtype=float))[0])
    return ExponentialBound(m_star, max(weights.alpha,
                                        weights.beta * model.arm.inertia_density))


@dataclass(frozen=True)
class LyapunovCheck:
    """V of (3.13) and dV/dt along the exact error dynamics, as 2 x 2 forms in (e, e')."""

    v_form: np.ndarray
    v_dot_form: np.ndarray

    @property
    def v_min_eigenvalue(self) -> float:
        """Return the smallest eigenvalue of V's form; > 0 iff V is positive definite."""
        return float(np.linalg.eigvalsh(self.v_form)[0])

    @property
    def v_dot_max_eigenvalue(self) -> float:
        """Return the largest eigenvalue of dV/dt's form; < 0 iff (3.18) holds everywhere."""
        return float(np.linalg.eigvalsh(self.v_dot_form)[-1])

    def to_dict(self) -> dict:
        """JSON form."""
        return {'v_positive_definite': self.v_min_eigenvalue > 0.0,
                'v_dot_negative_definite': self.v_dot_max_eigenvalue < 0.0,
                'v_min_eigenvalue': self.v_min_eigenvalue,
                'v_dot_max_eigenvalue': self.v_dot_max_eigenvalue}


def lyapunov_check(model: ArmModel, law: PDLaw, weights: LyapunovWeights) -> LyapunovCheck:
    """
    Return V and dV/dt as quadratic forms in x = (e, e') along the exact error dynamics.

    x' = A x with A = [[0, 1], [-K/I_rho, -D/I_rho]], so e'' = A[1] . x, and
    V = x^T S x with S from (3.13); dV/dt = x^T (S A + A^T S) x, exactly.
    """
    error = error_dynamics(model, law)
    inertia = model.arm.inertia_density
    a = np.array([[0.0, 1.0], [-error.stiffness / inertia, -error.damping / inertia]])
    e, e_dot, e_ddot = np.array([1.0, 0.0]), np.array([0.0, 1.0]), a[1]
    mixed = 0.5 * (np.outer(e, e_ddot) + np.outer(e_ddot, e))
    s = 0.5 * (weights.alpha * np.outer(e, e) + weights.beta * inertia * np.outer(e_dot, e_dot)
               + weights.gamma * inertia * mixed)
    return LyapunovCheck(s, s @ a + a.T @ s)


def proof_report(model: ArmModel, law: PDLaw, weights: LyapunovWeights) -> dict:
    """Return the checks of Theorem 1's proof and Remark 1 at ``weights``, as JSON."""
    return {'remark1': exponential_bound(model, law, weights).to_dict(),
            'lyapunov_check': lyapunov_check(model, law, weights).to_dict()}
