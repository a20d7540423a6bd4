# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The closed-loop spectrum as the gains k1, k2 vary: fast, and exact to a certified bound.

:func:`hyperarm_control.law.stability.closed_loop_spectrum` is the reference: it takes all 2n
eigenvalues of the linearised loop A at its equilibrium q* with ``np.linalg.eigvals``. This
module gets the same eigenvalues from the loop's structure (docs/GAIN_MAP.md has the proofs).

The law (3.3) feeds back tau = g0 . q - (k1 + k2 d/dt) kappa . q + const, with kappa the output
kernel and g0 = -EI_law w_s(0)_h e_0 the gain-free base term, and the moment enters one node:
q_tt = S(q*) q - beta q_t + B tau, with S the plant's stiffness at q*, beta = b / I_rho. So A
is a rank-one update of the plant, and with S = V diag(lambda) V^-1 (S is self-adjoint in
the trapezoid inner product W, so V is W-orthonormal and the eigendecomposition perfectly
conditioned) the matrix determinant lemma gives

    det(sI - A) = prod_i (M(s) - lambda_i) * f(s),   M(s) = s^2 + beta s,
    f(s) = 1 - sum_i (c_i - (k1 + k2 s) a_i) / (M(s) - lambda_i),

with a_i = (V^T kappa)_i (V^T W B)_i and c_i = (V^T g0)_i (V^T W B)_i: one eigendecomposition
of S per q*, then every gain pair is a scalar secular equation. Two ways to solve it:

- ``split``: when kappa is a left eigenvector of K~ = S + B g0^T (no gravity, or a uniform
  gravity slope, and the law's EI equal to the plant's), summation by parts splits the
  spectrum exactly into the two e-poles s^2 + (beta + k2 kappa.B) s + (k1 kappa.B - lambda_e)
  = 0 and the gain-free zero dynamics, s^2 + beta s = mu for the n - 1 eigenvalues mu of K~
  on ker kappa^T, computed once.
- ``secular``: otherwise (gravity on, or a plant that is not the law's), the 2n roots of
  det(sI - A) by Ehrlich-Aberth iteration on the secular form, O(n^2) per gain pair,
  warm-started from a neighbouring pair. Each answer is certified: every root z_k has a
  Newton correction N_k = p(z_k) / p'(z_k), the disk |s - z_k| <= 2n |N_k| holds at least one
  eigenvalue, and when the 2n disks are pairwise disjoint each holds exactly one, so the
  abscissa is bracketed to within the largest radius. The sum of the roots must also equal
  trace(A). A pair that fails any check is solved by ``eigvals`` (``full``) and counted.
"""

from dataclasses import dataclass, replace
import math
import sys
from typing import Sequence

from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.stability import linearisation_point
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.feedback import FASTMATH, LinearFeedback
from hyperarm_sim.physics.model import ArmModel
import numba
import numpy as np
from scipy import linalg
from tqdm import tqdm

SPLIT = 'split'
SECULAR = 'secular'
FULL = 'full'
METHODS = ('auto', SPLIT, SECULAR, FULL)
"""
``method`` values. ``auto`` is the fastest exact path: for one gain pair the certified
secular solve (the split's one-off (n-1) x (n-1) eigensolve costs more than a secular solve);
for a grid the split where its hypothesis holds (then each pair is one quadratic), else
secular."""

FREEZE_REL = 1e-14
"""A root stops moving once its Newton correction is below this times |s| (about 45 eps)..."""
STALL_ABS = 1e-12
"""... or, below this times the loop's frequency scale, once the correction stops halving:
round-off, for a root near s = 0 that no relative test can pass."""
MAX_SWEEPS = 60
"""Aberth sweeps over the unconverged roots before a gain pair goes to the fallback."""
BOUND_TOL = 1e-9
"""A secular answer is accepted when the abscissa is bracketed to 1e-9 max(1, |abscissa|)."""
TRACE_TOL = 1e-10
"""... and the roots sum to trace(A) within 1e-10 sum |z_k|."""
SPLIT_TOL = 64.0
"""kappa^T K~ = lambda_e kappa^T must hold to this many units of roundoff, entry by entry."""


@numba.njit(cache=True, fastmath=FASTMATH, error_model='numpy')
def _newton_correction(s, big, small, gain_coupling, base_coupling, k1, k2):
    """
    Return p(s) / p'(s) for p(s) = det(sI - A) in secular form; 0 at an exact root.

    p = prod_i (M - lambda_i) f, so p'/p = sum_i M' / (M - lambda_i) + f' / f. M(s) - lambda_i
    is taken as (s - big_i)(s - small_i), the factored open-loop pair, so that a root next to
    an open-loop pole keeps its digits. Written in real arithmetic: one real division per
    mode instead of numba's scaled complex one.
    """
    sr, si = s.real, s.imag
    gain_r, gain_i = k1 + k2 * sr, k2 * si
    poles_r = poles_i = 0.0  # sum M' / (M - lambda_i)
    f_r, f_i = 1.0, 0.0
    fp_r = fp_i = 0.0
    for i in range(big.shape[0]):
        ur, ui = sr - big[i].real, si - big[i].imag
        vr, vi = sr - small[i].real, si - small[i].imag
        pr, pi = ur * vr - ui * vi, ur * vi + ui * vr
        inv = 1.0 / (pr * pr + pi * pi)
        rr, ri = pr * inv, -pi * inv  # 1 / (M - lambda_i)
        wr, wi = ur + vr, ui + vi  # M'
        tr, ti = wr * rr - wi * ri, wr * ri + wi * rr
        poles_r += tr
        poles_i += ti
        a, c = gain_coupling[i], base_coupling[i]
        nr, ni = c - gain_r * a, -gain_i * a  # numerator c_i - (k1 + k2 s) a_i
        f_r -= nr * rr - ni * ri
        f_i -= nr * ri + ni * rr
        xr, xi = k2 * a + nr * tr - ni * ti, nr * ti + ni * tr
        fp_r += xr * rr - xi * ri
        fp_i += xr * ri + xi * rr
    f = complex(f_r, f_i)
    if f == 0.0:
        return 0j
    log_slope = complex(poles_r, poles_i) + complex(fp_r, fp_i) / f
    if log_slope == 0.0:  # p' = 0 at s (overflowing gains): no step; the pair falls back
        return complex(math.inf, 0.0)
    return 1.0 / log_slope


@numba.njit(cache=True, fastmath=FASTMATH, error_model='numpy')
def _repulsion(z, k):
    """Return sum over j != k of 1 / (z_k - z_j), Aberth's correction term."""
    sr, si = z[k].real, z[k].imag
    total_r = total_i = 0.0
    for j in range(z.shape[0]):
        if j != k:
            dr, di = sr - z[j].real, si - z[j].imag
            inv = 1.0 / (dr * dr + di * di)
            total_r += dr * inv
            total_i -= di * inv
    return complex(total_r, total_i)


@numba.njit(cache=True, error_model='numpy')
def _aberth(z, big, small, gain_coupling, base_coupling, k1, k2, stall_abs, radius):
    """
    Refine the 2n roots ``z`` in place (Gauss-Seidel Ehrlich-Aberth); fill ``radius``.

    A root freezes where its Newton correction N is tiny, and radius = 2n |N| there: the
    Newton disk that holds an eigenvalue. Return the sweeps taken, -1 if a correction was
    not finite, or 0 if some root had not frozen after MAX_SWEEPS sweeps.
    """
    m = z.shape[0]
    frozen = np.zeros(m, dtype=np.bool_)
    last = np.full(m, np.inf)
    left = m
    for sweep in range(MAX_SWEEPS):
        for k in range(m):
            if frozen[k]:
                continue
            s = z[k]
            step = _newton_correction(s, big, small, gain_coupling, base_coupling, k1, k2)
            size = abs(step)
            if not size < math.inf:
                return -1
            if size <= FREEZE_REL * abs(s) or (size <= stall_abs and size > 0.5 * last[k]):
                frozen[k] = True
                radius[k] = m * size
                left -= 1
                continue
            last[k] = size
            z[k] = s - step / (1.0 - step * _repulsion(z, k))
        if left == 0:
            return sweep + 1
    return 0


@numba.njit(cache=True, error_model='numpy')
def _disks_disjoint(z, radius):
    """Whether the closed disks |s - z_k| <= radius_k are pairwise disjoint."""
    order = np.argsort(z.real)
    widest = np.max(radius)
    m = z.shape[0]
    for a in range(m):
        k = order[a]
        for b in range(a + 1, m):
            j = order[b]
            if z[j].real - z[k].real > radius[k] + widest:
                break  # sorted by real part: no later disk can reach this one
            if abs(z[k] - z[j]) <= radius[k] + radius[j]:
                return False
    return True


@numba.njit(cache=True, error_model='numpy')
def _certified_roots(z, big, small, gain_coupling, base_coupling, k1, k2, stall_abs, trace):
    """
    Solve for the 2n roots in place from the start ``z``; return the abscissa bound.

    nan unless every check passes: all roots frozen, the Newton disks pairwise disjoint
    (then each holds exactly one eigenvalue), sum z = trace(A), and the abscissa bracketed
    to BOUND_TOL.
    """
    radius = np.full(z.shape[0], np.inf)
    if _aberth(z, big, small, gain_coupling, base_coupling, k1, k2, stall_abs, radius) <= 0:
        return math.nan
    if not _disks_disjoint(z, radius):
        return math.nan
    if abs(np.sum(z) - trace) > TRACE_TOL * np.sum(np.abs(z)):
        return math.nan
    top = np.max(z.real)
    bound = max(np.max(z.real + radius) - top, top - np.max(z.real - radius))
    if not bound <= BOUND_TOL * max(1.0, abs(top)):
        return math.nan
    return bound


def quadratic_roots(linear: np.ndarray, constant: np.ndarray) -> np.ndarray:
    """
    Return the roots of s^2 + linear s + constant, stacked on a new last axis of length 2.

    Cancellation-free: the larger root from the quadratic formula, the smaller from the
    product of the roots (Vieta). Complex coefficients are allowed.
    """
    half = -0.5 * np.asarray(linear, dtype=complex)
    constant = np.asarray(constant, dtype=complex)
    disc = np.sqrt(half * half - constant)
    big = np.where(np.abs(half + disc) >= np.abs(half - disc), half + disc, half - disc)
    with np.errstate(divide='ignore', invalid='ignore'):
        small = np.where(big != 0.0, constant / big, 0.0)
    return np.stack([big, small], axis=-1)


@dataclass(frozen=True)
class PDStructure:
    """The gain-free parts of a PD law: its output kernel and its base term."""

    kernel: np.ndarray
    """kappa, with y = kappa . q; the gains feed back -(k1 + k2 d/dt) kappa . q."""
    base_gain: np.ndarray
    """g0 = -EI_law w_s(0)_h e_0, the gain-free part of the law's gain on q."""

    @classmethod
    def of(cls, law: PDLaw) -> 'PDStructure':
        """Take the structure from ``law``'s feedback (exact: kappa_0 = w(0) = 0)."""
        kernel = np.asarray(law.output.kernel, dtype=float)
        base = law.feedback.gain_q + law.gains.k1 * kernel
        if not np.allclose(law.feedback.gain_v, -law.gains.k2 * kernel, rtol=1e-15,
                           atol=0.0):
            raise ValueError('law is not of the PD form (3.3)')
        return cls(kernel, base)

    def feedback(self, k1: float, k2: float) -> LinearFeedback:
        """Return the law's linear part at gains k1, k2 (the offset does not enter A)."""
        return LinearFeedback(0.0, self.base_gain - k1 * self.kernel, -k2 * self.kernel)


def law_for(law: PDLaw, k1: float, k2: float) -> PDLaw:
    """Return ``law`` with the gains k1, k2 and every other setting kept."""
    return PDLaw(law.arm, law.output, law.desired, replace(law.gains, k1=float(k1),
                                                           k2=float(k2)))


def _check_sizes(model: ArmModel, law: PDLaw) -> None:
    if law.output.grid.nodes != model.nodes:
        raise ParameterError('grid.nodes', f'the law has {law.output.grid.nodes} nodes and '
                             f'the plant model {model.nodes}; they must be equal')


def stiffness_depends_on_q(model: ArmModel) -> bool:
    """Whether the linearisation point matters: a gravity load that is not identically 0."""
    return model.gravity.name != 'none' and bool(np.any(model.gravity.profile != 0.0))


def equilibrium(model: ArmModel, law: PDLaw) -> np.ndarray:
    """Return q*, the rest shape that closed_loop_spectrum linearises at (q_d if none)."""
    return linearisation_point(model, law)


@dataclass(frozen=True)
class ModalLoop:
    """The plant at q* and the law's gain-free terms, in the plant's W-orthonormal modes."""

    model: ArmModel
    structure: PDStructure
    equilibrium: np.ndarray
    """The q* the loop is linearised at [rad]."""
    stiffness_eigenvalues: np.ndarray
    """lambda_i of S(q*) [1/s^2]."""
    pole_big: np.ndarray
    """The larger open-loop root of s^2 + beta s = lambda_i, mode by mode [1/s]."""
    pole_small: np.ndarray
    """The other root [1/s]."""
    gain_coupling: np.ndarray
    """a_i = (V^T kappa)_i (V^T W B)_i."""
    base_coupling: np.ndarray
    """c_i = (V^T g0)_i (V^T W B)_i."""
    kernel_input: float
    """kappa . B, so that trace(A) = -n beta - k2 kappa . B."""
    scale: float
    """The loop's frequency scale, max |open-loop pole| [1/s]."""

    @classmethod
    def build(cls, model: ArmModel, structure: PDStructure, q_star: np.ndarray) -> 'ModalLoop':
        """Decompose S(q*) (one symmetric tridiagonal eigensolve), project the law on it."""
        weights = model.grid.weights
        root_w = np.sqrt(weights)
        # S = (EI L + diag(c - h'(q*))) / I_rho is tridiagonal and W L is symmetric, so
        # W^1/2 S W^-1/2 is symmetric tridiagonal: its eigenvectors are orthonormal.
        symmetric = root_w[:, None] * model.stiffness(q_star) / root_w[None, :]
        off = 0.5 * (np.diag(symmetric, 1) + np.diag(symmetric, -1))
        # 'stev': the implicit QL driver makes no threaded BLAS calls, which stall a loaded
        # machine (stemr took 60-200 ms per call here under load, stev 1-4 ms).
        lam, vectors = linalg.eigh_tridiagonal(np.diag(symmetric).copy(), off,
                                               lapack_driver='stev')
        modes = vectors / root_w[:, None]  # V^T W V = I
        tendon = model.tendon_input()
        modal_input = modes.T @ (weights * tendon)
        poles = quadratic_roots(np.full(lam.size, model.damping_rate), -lam)
        return cls(model, structure, np.asarray(q_star, dtype=float), lam,
                   np.ascontiguousarray(poles[:, 0]), np.ascontiguousarray(poles[:, 1]),
                   (modes.T @ structure.kernel) * modal_input,
                   (modes.T @ structure.base_gain) * modal_input,
                   float(structure.kernel @ tendon), float(np.max(np.abs(poles))))

    def trace(self, k2: float) -> float:
        """Return the trace of A(k1, k2), -n beta - k2 kappa . B."""
        return -self.model.nodes * self.model.damping_rate - k2 * self.kernel_input

    def decoupled_roots(self, k1: float, k2: float) -> np.ndarray:
        """Return each mode's closed-loop pair as if it alone were fed back: a cold start."""
        a, c = self.gain_coupling, self.base_coupling
        return quadratic_roots(self.model.damping_rate + k2 * a, k1 * a - c
                               - self.stiffness_eigenvalues).ravel()

    def full_eigenvalues(self, k1: float, k2: float) -> np.ndarray:
        """Return eigvals of model.closed_loop_matrix at q*: the reference, the fallback."""
        a = self.model.closed_loop_matrix(self.structure.feedback(k1, k2), self.equilibrium)
        return np.linalg.eigvals(a)

    def roots(self, k1: float, k2: float, start: np.ndarray | None = None
              ) -> tuple[np.ndarray, float]:
        """
        Return the 2n eigenvalues of A(k1, k2) and their certified abscissa bound.

        ``start`` (2n values, e.g. a neighbouring gain pair's eigenvalues) warm-starts the
        iteration. The bound is nan when the certificate fails; the caller falls back.
        """
        z = np.array(self.decoupled_roots(k1, k2) if start is None else start, dtype=complex)
        bound = _certified_roots(z, self.pole_big, self.pole_small, self.gain_coupling,
                                 self.base_coupling, float(k1), float(k2),
                                 STALL_ABS * self.scale, self.trace(k2))
        return z, float(bound)


@dataclass(frozen=True)
class SplitLoop:
    """The exact split of a loop whose output kernel is a left eigenvector of K~."""

    zero_poles: np.ndarray
    """The 2(n - 1) gain-free eigenvalues of the zero dynamics [1/s]."""
    e_stiffness: float
    """lambda_e, with kappa^T K~ = lambda_e kappa^T [1/s^2]."""
    damping_rate: float
    kernel_input: float
    """kappa . B (1 / I_rho for the PD law on its own arm)."""

    @classmethod
    def of(cls, loop: ModalLoop) -> 'SplitLoop | None':
        """Split ``loop`` if kappa^T K~ = lambda_e kappa^T holds to roundoff, else None."""
        model, kernel = loop.model, loop.structure.kernel
        k_tilde = model.stiffness(loop.equilibrium) + np.outer(model.tendon_input(),
                                                               loop.structure.base_gain)
        left = kernel @ k_tilde
        e_stiffness = float(left @ kernel / (kernel @ kernel))
        roundoff = np.abs(kernel) @ np.abs(k_tilde) + abs(e_stiffness) * np.abs(kernel)
        if np.any(np.abs(left - e_stiffness * kernel) > SPLIT_TOL * np.finfo(float).eps
                  * roundoff):
            return None
        # K~ leaves ker kappa^T invariant; Q^T K~ Q is its restriction in an orthonormal basis
        basis = linalg.null_space(kernel[None, :])
        zero_dynamics = np.linalg.eigvals(basis.T @ k_tilde @ basis)
        poles = quadratic_roots(np.full(zero_dynamics.size, model.damping_rate),
                                -zero_dynamics).ravel()
        return cls(poles, e_stiffness, model.damping_rate, loop.kernel_input)

    def e_poles(self, k1: np.ndarray, k2: np.ndarray) -> np.ndarray:
        """Return the two e-poles at each gain pair, on a new last axis."""
        k1, k2 = np.asarray(k1, dtype=float), np.asarray(k2, dtype=float)
        return quadratic_roots(self.damping_rate + k2 * self.kernel_input,
                               k1 * self.kernel_input - self.e_stiffness)

    def eigenvalues(self, k1: float, k2: float) -> np.ndarray:
        """Return all 2n eigenvalues at one gain pair."""
        return np.concatenate([self.e_poles(k1, k2), self.zero_poles])

    def abscissa(self, k1: np.ndarray, k2: np.ndarray) -> np.ndarray:
        """Return the spectral abscissa at each gain pair (broadcast)."""
        e_top = np.max(self.e_poles(k1, k2).real, axis=-1)
        return np.maximum(e_top, float(np.max(self.zero_poles.real)))


@dataclass(frozen=True)
class LoopSpectrum:
    """The eigenvalues of the linearised closed loop, and how they were found."""

    eigenvalues: np.ndarray
    method: str
    """split, secular (certified), or full (np.linalg.eigvals)."""
    error_bound: float
    """Certified bound on the abscissa's error [1/s]; 0 for split, nan for full."""

    @property
    def abscissa(self) -> float:
        """Largest real part of an eigenvalue [1/s]; exponentially stable iff < 0."""
        return float(np.max(self.eigenvalues.real))


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ParameterError('method', f'must be one of {", ".join(METHODS)}', method)


def loop_spectrum(model: ArmModel, law: PDLaw, method: str = 'auto') -> LoopSpectrum:
    """
    Return the closed-loop eigenvalues of ``law`` on the plant ``model``, fast.

    The same eigenvalues as ``closed_loop_spectrum(model, law).eigenvalues`` (the same q*,
    the actuator limit ignored), from the certified secular solve (``auto``, ``secular``),
    falling back to eigvals if its certificate fails; ``split`` raises ParameterError where
    the split does not hold; ``full`` is eigvals. ``model`` may be another
    plant than the law's own arm (EI off by 10 %, another rho g, ...); it must have as many
    nodes as the law's grid.
    """
    _check_method(method)
    _check_sizes(model, law)
    q_star = equilibrium(model, law) if stiffness_depends_on_q(model) else law.q_desired
    loop = ModalLoop.build(model, PDStructure.of(law), q_star)
    k1, k2 = law.gains.k1, law.gains.k2
    if method == FULL:
        return LoopSpectrum(loop.full_eigenvalues(k1, k2), FULL, math.nan)
    if method == SPLIT:
        split = SplitLoop.of(loop)
        if split is None:
            raise ParameterError('method', 'split needs kappa to be a left eigenvector of the '
                                 'gain-free loop (no gravity, the law on its own arm)', method)
        return LoopSpectrum(split.eigenvalues(k1, k2), SPLIT, 0.0)
    roots, bound = loop.roots(k1, k2)
    if math.isnan(bound):
        return LoopSpectrum(loop.full_eigenvalues(k1, k2), FULL, math.nan)
    return LoopSpectrum(roots, SECULAR, bound)


def closed_loop_abscissa(model: ArmModel, law: PDLaw) -> float:
    """
    Return ``closed_loop_spectrum(model, law).abscissa``, fast [1/s].

    Drop-in for the reference: the same linearisation (q* from ``model.equilibrium`` with
    the law's feedback and q_d as guess; q_d when there is none), the same eigenvalues to
    within 1e-9 max(1, |abscissa|). ``model`` is the plant and may differ from the arm the
    law was built for. About 2 ms at 101 nodes (3 ms with gravity, its equilibrium
    included), against 17-18 ms for the reference (bench/bench_sweep.py, docs/GAIN_MAP.md).
    """
    return loop_spectrum(model, law).abscissa


@dataclass(frozen=True)
class AbscissaGrid:
    """The spectral abscissa over a (k1, k2) grid, k1-major."""

    k1: np.ndarray
    k2: np.ndarray
    abscissa: np.ndarray
    """abscissa[i, j] at k1[i], k2[j] [1/s]."""
    method: str
    """split, secular or full: the method of the grid; secular grids may hold fallbacks."""
    fallbacks: int
    """Gain pairs of a secular grid whose certificate failed, solved by eigvals instead."""
    error_bound: float
    """Largest certified abscissa error over the grid [1/s] (nan if eigvals solved it all)."""
    equilibrium_max_abs_q: np.ndarray | None
    """max |q*| of the rest shape linearised at, per k1 [rad]; None when the linearisation
    does not depend on q* (no gravity). A jump flags the equilibrium solve changing branch."""

    def to_dict(self) -> dict:
        """JSON form."""
        rest = None if self.equilibrium_max_abs_q is None else \
            self.equilibrium_max_abs_q.tolist()
        return {'k1': self.k1.tolist(), 'k2': self.k2.tolist(),
                'spectral_abscissa': self.abscissa.tolist(), 'method': self.method,
                'fallbacks': self.fallbacks, 'error_bound': finite_or_none(self.error_bound),
                'equilibrium_max_abs_q': rest}


def finite_or_none(value: float) -> float | None:
    """Return ``value`` as a float for JSON, or None when it is not finite."""
    return float(value) if math.isfinite(value) else None


def _axis(name: str, values: Sequence[float]) -> np.ndarray:
    axis = np.asarray(values, dtype=float)
    if axis.ndim != 1 or axis.size < 1 or not np.all(np.isfinite(axis)):
        raise ParameterError(name, 'must be a non-empty 1-D list of finite numbers', values)
    return axis


def abscissa_grid(model: ArmModel, law: PDLaw, k1s: Sequence[float], k2s: Sequence[float],
                  method: str = 'auto', progress: bool | None = None) -> AbscissaGrid:
    """
    Return the spectral abscissa at every (k1, k2) of a grid, k1-major.

    ``abscissa[i, j] == closed_loop_abscissa(model, law_for(law, k1s[i], k2s[j]))`` to
    within 1e-9 max(1, |abscissa|): ``law`` gives every gain-free setting (its arm, grid,
    q_d, tau_d), the grid the gains. q* depends on k1 only (k2 multiplies q_t = 0 at rest),
    so a gravity plant costs one equilibrium and one symmetric eigensolve per k1; each
    secular solve starts from the previous gain pair's roots (the grid is walked as a
    snake). ``progress`` None shows a bar on a terminal.
    """
    _check_method(method)
    _check_sizes(model, law)
    k1s, k2s = _axis('k1', k1s), _axis('k2', k2s)
    structure = PDStructure.of(law)
    moving = stiffness_depends_on_q(model)
    result = np.empty((k1s.size, k2s.size))
    show = sys.stderr.isatty() if progress is None else progress
    bar = tqdm(total=result.size, unit='gain', unit_scale=True, desc='sweep', leave=False,
               disable=not show)
    fallbacks, bound, used = 0, 0.0, set()
    loop = split = None
    previous = None
    rest = np.full(k1s.size, math.nan) if moving else None
    for i, k1 in enumerate(k1s):
        if loop is None or moving:
            q_star = equilibrium(model, law_for(law, k1, k2s[0])) if moving else law.q_desired
            if moving:
                rest[i] = np.max(np.abs(q_star))
            loop = ModalLoop.build(model, structure, q_star)
            split = SplitLoop.of(loop) if method in ('auto', SPLIT) else None
            if method == SPLIT and split is None:
                raise ParameterError('method', 'split needs kappa to be a left eigenvector of '
                                     'the gain-free loop (no gravity, the law on its own arm)',
                                     method)
        if split is not None:
            result[i] = split.abscissa(k1, k2s)
            used.add(SPLIT)
            bar.update(k2s.size)
            continue
        order = range(k2s.size) if i % 2 == 0 else range(k2s.size - 1, -1, -1)
        for j in order:
            k2 = k2s[j]
            if method == FULL:
                eigenvalues, point_bound = loop.full_eigenvalues(k1, k2), math.nan
            else:
                eigenvalues, point_bound = loop.roots(k1, k2, previous)
                if math.isnan(point_bound):
                    fallbacks += 1
                    eigenvalues = loop.full_eigenvalues(k1, k2)
                else:
                    bound = max(bound, point_bound)
            used.add(FULL if method == FULL else SECULAR)
            result[i, j] = np.max(eigenvalues.real)
            previous = eigenvalues
            bar.update(1)
    bar.close()
    label = FULL if used == {FULL} else SECULAR if SECULAR in used else SPLIT
    if label == FULL:
        bound = math.nan
    return AbscissaGrid(k1s, k2s, result, label, fallbacks, bound, rest)
