# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Stability of the PD loop, three ways, side by side.

1. Theorem 1 and Remark 2 as the paper states them, (3.4)-(3.7) and (3.22)-(3.23), with the
   free constants alpha, beta, gamma found by search, and the negative-definiteness of
   (3.17) that the proof needs.
2. The exact conditions of the output-error dynamics. Summation by parts on the grid
   (hyperarm_control.law.output) makes them exact for the simulated arm:
       I_rho e'' + (b + k2) e' + (k1 - c + lambda EI) e = r - Delta h*,
   with r the projection of q_d's equilibrium residual.
3. The full closed loop: the spectrum of the linearised, discretised closed-loop system at
   its equilibrium. Only this one speaks for the shape q; 1 and 2 speak for e alone.
"""

from dataclasses import asdict, dataclass
import math

from hyperarm_control.law.pd_law import PDLaw
from hyperarm_sim.physics.model import ArmModel
import numpy as np
from scipy import optimize

UNSTABLE_TOL = 1e-9
"""Eigenvalues with real part above this count as unstable [1/s]."""


@dataclass(frozen=True)
class Condition:
    """One inequality: ``holds`` iff ``margin`` > 0."""

    name: str
    equation: str
    margin: float

    @property
    def holds(self) -> bool:
        """Whether margin > 0."""
        return bool(self.margin > 0.0)

    def to_dict(self) -> dict:
        """JSON form."""
        return {'name': self.name, 'equation': self.equation, 'holds': self.holds,
                'margin': self.margin}


def k1_margin(model: ArmModel, law: PDLaw, lam: float, eta: float | None = None) -> float:
    """
    Return k1 - (c - lam EI) - eta, the margin of each condition on k1 [N m/(rad m)].

    ``lam`` is the paper's lambda in (3.4), the grid's lambda_h in the exact error dynamics
    and 0 in Remark 2's (3.22); ``eta`` is the model's gravity bound unless given.
    """
    eta = model.gravity.eta if eta is None else eta
    return law.gains.k1 - model.arm.net_elastic(lam) - eta


def k2_margin(model: ArmModel, law: PDLaw, ratio: float) -> float:
    """Return k2 - ((gamma/beta) I_rho - b), the margin of (3.5) at ``ratio`` = gamma/beta."""
    return law.gains.k2 - (ratio * model.arm.inertia_density - model.arm.damping)


def gain_signs(law: PDLaw) -> list[Condition]:
    """List k1 > 0 and k2 > 0, with which every set of gain conditions begins."""
    return [Condition('k1_positive', 'k1 > 0', law.gains.k1),
            Condition('k2_positive', 'k2 > 0', law.gains.k2)]


def theorem1_k1(model: ArmModel, law: PDLaw) -> Condition:
    """Return Theorem 1's (3.4), with the paper's lambda."""
    return Condition('theorem1_k1', '(3.4) k1 > (c - lambda EI) + eta',
                     k1_margin(model, law, law.output.lam_continuous))


@dataclass(frozen=True)
class LyapunovWeights:
    """alpha, beta, gamma of (3.13)."""

    alpha: float
    beta: float
    gamma: float


def proof_coefficients(model: ArmModel, law: PDLaw, alpha, beta, gamma) -> tuple:
    """
    Return X, P, Q of (3.17) as printed: dV/dt < X |e'||e| - P e'^2 - Q e^2.

    X carries lambda b where (3.7) has gamma b; the printed form is kept. Arrays broadcast.
    """
    arm, k1, k2 = model.arm, law.gains.k1, law.gains.k2
    lam = law.output.lam_continuous
    inertia, b, eta = arm.inertia_density, arm.damping, model.gravity.eta
    cross = alpha + arm.net_elastic(lam) - lam * b - beta * k1 - gamma * k2 + beta * eta
    p = beta * b - gamma * inertia + beta * k2
    q = gamma * k1_margin(model, law, lam)
    return cross, p, q


def _paper_margins(model: ArmModel, law: PDLaw, alpha, beta, gamma) -> dict:
    """
    (margin, scale) of (3.5)-(3.7) and (3.17); arrays broadcast over candidate weights.

    ``scale`` is the sum of the magnitudes of the inequality's terms, so margin / scale is a
    dimensionless relative margin in [-1, 1] that the weight search can compare.
    """
    arm, k1, k2 = model.arm, law.gains.k1, law.gains.k2
    lam = law.output.lam_continuous  # the paper's lambda
    c_hat = arm.net_elastic(lam)
    inertia, b, eta = arm.inertia_density, arm.damping, model.gravity.eta
    ratio = gamma / beta
    margins = {
        '3.5': (k2_margin(model, law, ratio), abs(k2) + ratio * inertia + abs(b)),
        '3.6a': (alpha - gamma * inertia / 4.0, alpha + gamma * inertia / 4.0),
        '3.6b': (beta - gamma, beta + gamma),
        '3.7': (alpha + c_hat - gamma * b - beta * k1 - gamma * k2 + beta * eta,
                alpha + abs(c_hat) + gamma * abs(b) + beta * abs(k1) + gamma * abs(k2)
                + beta * eta),
    }
    # (3.17) is negative definite on |e|, |e'| >= 0 iff P > 0, Q > 0 and max(X, 0)^2 < 4 P Q.
    cross, p, q = proof_coefficients(model, law, alpha, beta, gamma)
    definite = np.where((p > 0) & (q > 0), 4.0 * p * q - np.maximum(cross, 0.0) ** 2,
                        np.minimum(p, q))
    margins['3.17'] = (definite, np.where((p > 0) & (q > 0), 4.0 * p * q + cross**2,
                                          np.abs(p) + np.abs(q)))
    return margins


def _search_weights(model: ArmModel, law: PDLaw, keys: tuple[str, ...]) -> LyapunovWeights:
    """
    alpha, beta, gamma > 0 that maximise the smallest relative margin of ``keys``.

    (3.7) has a term free of the weights, so their scale matters: search a log grid over
    six decades each, then refine with Nelder-Mead in log space.
    """
    def worst(log_alpha, log_beta, log_gamma):
        margins = _paper_margins(model, law, np.exp(log_alpha), np.exp(log_beta),
                                 np.exp(log_gamma))
        rel = [margins[k][0] / np.maximum(margins[k][1], 1e-300) for k in keys]
        return np.min(rel, axis=0)

    axis = np.linspace(math.log(1e-3), math.log(1e3), 41)
    grid = np.meshgrid(axis, axis, axis, indexing='ij')
    scores = worst(*grid)
    best = np.unravel_index(np.argmax(scores), scores.shape)
    start = np.array([g[best] for g in grid])
    refined = optimize.minimize(lambda x: -float(worst(*x)), start, method='Nelder-Mead',
                                bounds=[(axis[0], axis[-1])] * 3,
                                options={'xatol': 1e-9, 'fatol': 1e-12, 'maxiter': 4000})
    x = refined.x if -refined.fun >= scores[best] else start
    alpha, beta, gamma = np.exp(x)
    return LyapunovWeights(float(alpha), float(beta), float(gamma))


def paper_conditions(model: ArmModel, law: PDLaw) -> tuple[list[Condition], LyapunovWeights]:
    """Theorem 1 (3.4)-(3.7) and Remark 2 as printed, at the best alpha, beta, gamma."""
    arm, k2 = model.arm, law.gains.k2
    stated = ('3.5', '3.6a', '3.6b', '3.7')
    # The proof also needs (3.17) negative definite, which (3.7) works against. Prefer
    # weights that satisfy both; if none exist, report the best for (3.5)-(3.7) alone.
    weights = _search_weights(model, law, stated + ('3.17',))
    found = _paper_margins(model, law, weights.alpha, weights.beta, weights.gamma)
    proof_margin = float(min(found[k][0] / found[k][1] for k in stated + ('3.17',)))
    if proof_margin <= 0.0:
        weights = _search_weights(model, law, stated)
        found = _paper_margins(model, law, weights.alpha, weights.beta, weights.gamma)
        proof_margin = float(found['3.17'][0] / found['3.17'][1])
    m = {k: float(v[0]) for k, v in found.items()}
    ratio = weights.gamma / weights.beta
    conditions = gain_signs(law) + [
        theorem1_k1(model, law),
        Condition('theorem1_k2', '(3.5) k2 > (gamma/beta) I_rho - b', float(m['3.5'])),
        Condition('theorem1_alpha', '(3.6) alpha > gamma I_rho / 4', float(m['3.6a'])),
        Condition('theorem1_beta', '(3.6) beta > gamma', float(m['3.6b'])),
        Condition('theorem1_cross',
                  '(3.7) alpha + (c - lambda EI) - gamma b - beta k1 - gamma k2 + beta eta > 0',
                  float(m['3.7'])),
        Condition('theorem1_proof',
                  '(3.17) negative definite with (3.5)-(3.7) for some alpha, beta, gamma'
                  ' (relative margin)',
                  proof_margin),
        Condition('remark2_k1', '(3.22) k1 > c + eta', k1_margin(model, law, 0.0)),
        Condition('remark2_k2', '(3.23) k2 > (gamma/beta) I_rho',
                  k2 - ratio * arm.inertia_density),
    ]
    return conditions, weights


@dataclass(frozen=True)
class ErrorDynamics:
    """I_rho s^2 + (b + k2) s + (k1 - c + lambda_h EI - eta) = 0, the worst case of (3.16)."""

    damping: float
    stiffness: float
    roots: tuple[complex, complex]

    @property
    def rate(self) -> float:
        """Decay rate of e, -max Re(root) [1/s]; negative means e grows."""
        return float(-max(r.real for r in self.roots))

    @property
    def stable(self) -> bool:
        """Both coefficients positive (Routh-Hurwitz for a quadratic)."""
        return self.damping > 0.0 and self.stiffness > 0.0

    def conditions(self) -> list[Condition]:
        """List the two exact conditions."""
        return [
            Condition('error_damping', 'b + k2 > 0', self.damping),
            Condition('error_stiffness', 'k1 - c + lambda_h EI - eta > 0', self.stiffness),
        ]


def error_dynamics(model: ArmModel, law: PDLaw) -> ErrorDynamics:
    """Return the exact second-order dynamics of e; gravity enters as its bound eta."""
    arm = model.arm
    damping = arm.damping + law.gains.k2
    stiffness = k1_margin(model, law, law.output.lam)
    roots = np.roots([arm.inertia_density, damping, stiffness]).astype(complex)
    pair = (complex(roots[0]), complex(roots[-1]))
    return ErrorDynamics(float(damping), float(stiffness), pair)


@dataclass(frozen=True)
class EquilibriumCheck:
    """Is q_d an equilibrium of the arm under tau_d, and what e does the loop settle to."""

    interior_l2: float
    """||EI q_d'' + c q_d - h(q_d)|| over (0, l) [N m/m]; 0 for an equilibrium."""
    tip_moment: float
    """tau_d - EI q_d'(l) [N m]; 0 when q_d meets (2.3) under tau_d."""
    output_projection: float
    """r, the residual seen by e: int w (I_rho q_tt at q_d under tau_d) ds [N m]."""
    predicted_final_e: float
    """Steady e of the exact error dynamics with h = 0: r / (k1 - c + lambda_h EI)."""
    closed_loop_final_e: float
    """e at the closed loop's actual equilibrium (gravity included); nan if none."""

    def to_dict(self) -> dict:
        """JSON form."""
        return asdict(self)


def desired_equilibrium(model: ArmModel, law: PDLaw) -> EquilibriumCheck:
    """Residual of q_d under tau_d, and the steady output error it predicts."""
    arm, grid, q_d = model.arm, model.grid, law.q_desired
    shape = law.desired
    # EI q_d'' + c q_d = (c - k^2 EI) q_d, for q_d'' = -k^2 q_d
    interior = (arm.net_elastic(shape.lam) * q_d - model.gravity.load(q_d))[1:-1]
    interior_l2 = float(np.sqrt(np.sum(grid.weights[1:-1] * interior**2)))
    tip = law.gains.tau_d - shape.tip_moment(arm.bending_stiffness, arm.length)
    acc = model.acceleration(q_d, np.zeros_like(q_d), law.gains.tau_d)
    projection = float(arm.inertia_density * law.output(acc))
    stiffness = k1_margin(model, law, law.output.lam, eta=0.0)
    predicted = projection / stiffness if stiffness != 0.0 else math.copysign(math.inf,
                                                                              projection)
    try:
        closed = float(law.error(model.equilibrium(law.feedback, q_d)))
    except (RuntimeError, np.linalg.LinAlgError):
        closed = math.nan
    return EquilibriumCheck(interior_l2, float(tip), projection, float(predicted), closed)


@dataclass(frozen=True)
class Spectrum:
    """Eigenvalues of the linearised, discretised closed loop at its equilibrium."""

    eigenvalues: np.ndarray
    equilibrium: np.ndarray
    """The shape q* the loop rests at [rad]."""
    equilibrium_tau: float

    @property
    def abscissa(self) -> float:
        """Largest real part of an eigenvalue [1/s]; exponentially stable iff < 0."""
        return float(np.max(self.eigenvalues.real))

    @property
    def unstable_modes(self) -> int:
        """Eigenvalues with Re > UNSTABLE_TOL (a conjugate pair counts as two)."""
        return int(np.sum(self.eigenvalues.real > UNSTABLE_TOL))


def rest_point(model: ArmModel, law: PDLaw) -> np.ndarray | None:
    """Return q*, where ``model`` rests under ``law`` (without its limit); None if none."""
    try:
        return model.equilibrium(law.feedback, law.q_desired)
    except (RuntimeError, np.linalg.LinAlgError):
        return None


def linearisation_point(model: ArmModel, law: PDLaw) -> np.ndarray:
    """Return q*, or q_d, the loop's target, where there is no rest point: every spectrum's."""
    q_star = rest_point(model, law)
    return law.q_desired if q_star is None else q_star


def closed_loop_spectrum(model: ArmModel, law: PDLaw) -> Spectrum:
    """Linearise the closed loop at its equilibrium and take all its eigenvalues."""
    q_star = linearisation_point(model, law)
    eigenvalues = np.linalg.eigvals(model.closed_loop_matrix(law.feedback, q_star))
    tau_star = float(law.feedback.unclipped(q_star, np.zeros_like(q_star)))
    return Spectrum(eigenvalues, q_star, tau_star)


@dataclass(frozen=True)
class Certificate:
    """All three views of stability for one parameter set."""

    spectrum: Spectrum
    error: ErrorDynamics
    conditions: list[Condition]
    weights: LyapunovWeights
    equilibrium: EquilibriumCheck

    @property
    def stable(self) -> bool:
        """Whether the full closed loop (not just e) is exponentially stable."""
        return self.spectrum.unstable_modes == 0 and self.spectrum.abscissa < 0.0

    def to_dict(self) -> dict:
        """JSON form, keys as the CLI documents them."""
        return {
            'stable': self.stable,
            'spectral_abscissa': self.spectrum.abscissa,
            'unstable_modes': self.spectrum.unstable_modes,
            'equilibrium_tau': self.spectrum.equilibrium_tau,
            'error_dynamics': {'rate': self.error.rate, 'stable': self.error.stable,
                               'damping': self.error.damping,
                               'stiffness': self.error.stiffness},
            'conditions': [c.to_dict() for c in self.conditions],
            'lyapunov_weights': asdict(self.weights),
            'desired_equilibrium_residual': self.equilibrium.to_dict(),
        }


def certify(model: ArmModel, law: PDLaw) -> Certificate:
    """Every stability check for ``law`` on ``model``."""
    error = error_dynamics(model, law)
    conditions, weights = paper_conditions(model, law)
    return Certificate(closed_loop_spectrum(model, law), error,
                       conditions + error.conditions(), weights,
                       desired_equilibrium(model, law))


def live_gain_conditions(model: ArmModel, law: PDLaw) -> list[Condition]:
    """
    List the conditions a live gain change must meet: cheap, closed-form, from the arm.

    Theorem 1's (3.4), and (3.5) at its weakest (gamma / beta -> 0 is allowed by (3.6)),
    plus the exact conditions of the error dynamics. Each costs microseconds, so the
    parameter callback can check them without stalling the control loop.
    """
    return gain_signs(law) + [
        theorem1_k1(model, law),
        Condition('theorem1_k2', '(3.5) k2 > -b (gamma/beta -> 0)',
                  k2_margin(model, law, 0.0)),
    ] + error_dynamics(model, law).conditions()
