# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The sampled-data loop of the arm itself: the law (3.3) held over each control period, exactly.

A digital controller reads the arm at t_k = k T, computes (3.3) and holds the moment until
t_(k+1). The loop it closes is the one-period map x_(k+1) = Phi x_k of the PDE under a held
tip moment, linearised at the rest point. This module takes that map on a modal Galerkin
model of the PDE, where every mode's response to a held moment is exact (a matrix
exponential per mode), so the only approximation left is the number of modes, and refines it
until the dominant multiplier's abscissa log|mu| / T settles.

Why not the simulator's grid (hyperarm_control/law/sampled_data.py answers for that): the
modes that decide a 1 kHz loop on a fast arm lie just below the Nyquist frequency, where a
finite-difference grid and an explicit stepper shift their frequencies by a few percent, and
that shift, against the sampling, changes the verdict. The modes of the model here carry the
exact frequencies of the PDE.

The model. The open-loop operator, linearised at q*,

    I_rho q_tt = EI q_ss + (c - g(s)) q - b q_t,   q_s(0) = 0,   EI q_s(l) = tau,

with g = dh/dq at q* (interpolated from the grid the project linearises on), is projected on
the Neumann cosines psi_m = cos(m pi s / l), where the tip moment enters the weak form as the
point load tau psi_m(l). Without gravity the cosines are its exact modes. With gravity, the
first ``COUPLED_MODES`` cosines are coupled through the exact Galerkin matrix of g and
diagonalised (the operator is symmetric and b is uniform, so the modes stay decoupled); each
cosine above them keeps its own diagonal entry of g, whose coupling to the rest is a
perturbation of order rho_g / (EI (m pi / l)^2). The law is (3.3) as the paper writes it, on
the continuous arm: tau = tau_d - EI w_s(0) (q(t, 0) - q_d(0)) - k1 e - k2 e', with
w_s(0) = pi / 2l and e = int w (q - q_d) ds, with the law's (nominal) EI.

The map. With the per-mode exponentials E_n and held-input responses Gamma_n, the map is
Phi = blockdiag(E_n) + Gamma K^T, one rank-one update. Its multipliers are those of a dense
eigenvalue solve at ``DENSE_MODES``; at each finer level the leading ones are followed by
Newton's method on the exact secular equation 1 = K^T (z - E)^(-1) Gamma, which costs O(modes).

Convergence. The one-period response to a jump of the tip moment is a wave front with a
kink, whose modal series converges only algebraically, and the base term q(t, 0) of the law
reads that series at one point: the abscissa converges algebraically and unevenly, each
added mode aliasing to its own phase (on Remark 3's arm the change between levels falls from
0.2 to 0.5 1/s at 128 -> 256 modes to below 1e-3 1/s at 4096 -> 8192). So the levels double up
to ``MODE_LEVELS[-1]``, and the result is converged when the last two levels agree within
``ABS_TOLERANCE`` + ``REL_TOLERANCE`` |abscissa|. A verdict is given only when the result is
converged and farther from 0 than that tolerance; otherwise it is 'unconverged' or
'marginal', never stable or unstable.
"""

from dataclasses import dataclass, replace
import math
from typing import Callable, Sequence

from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.stability import linearisation_point
from hyperarm_sim.physics.arm import ArmParams
from hyperarm_sim.physics.model import ArmModel
import numpy as np
from scipy import fft, interpolate, linalg

MODE_LEVELS = (128, 256, 512, 1024, 2048, 4096, 8192)
"""Modes at each refinement level; each doubles the last."""

SEARCH_LEVELS = (128, 256, 512, 1024)
"""The levels of a gain search's objective; its result is checked on MODE_LEVELS."""

DENSE_MODES = 64
"""Modes of the dense eigenvalue solve that finds the leading multipliers to follow."""

CANDIDATES = 16
"""Leading multipliers (upper half-plane) followed to the finer levels."""

COUPLED_MODES = 256
"""Cosines coupled exactly through gravity's Galerkin matrix; those above keep its diagonal."""

ABS_TOLERANCE = 0.01
"""Absolute part of the convergence tolerance of the abscissa [1/s]."""

REL_TOLERANCE = 0.001
"""Relative part of the convergence tolerance of the abscissa."""

NEWTON_STEPS = 60
"""Most Newton steps per multiplier and level."""


@dataclass(frozen=True)
class ArmModes:
    """Open-loop modes of the linearised arm with a free tip, and what the law reads of them."""

    inertia: float
    """I_rho [kg m]."""
    damping: float
    """b [N m s/rad per m]; uniform, so every mode keeps it."""
    stiffness: np.ndarray
    """kappa_n, the modes' eigenvalues of EI d^2/ds^2 + c - g [N m/rad per m]."""
    tip: np.ndarray
    """phi_n(l): how the tip moment drives each (L2-normalised) mode."""
    base: np.ndarray
    """phi_n(0): the law's base term reads q(t, 0) = sum a_n phi_n(0)."""
    output: np.ndarray
    """int w phi_n ds: the law's output reads y = sum a_n int w phi_n."""

    @property
    def count(self) -> int:
        """Return the number of modes."""
        return int(self.stiffness.size)

    def open_loop_eigenvalues(self) -> np.ndarray:
        """Return both roots of I_rho s^2 + b s - kappa_n = 0 for every mode [1/s]."""
        disc = np.sqrt((self.damping**2 + 4.0 * self.inertia * self.stiffness).astype(complex))
        return np.concatenate([(-self.damping + disc), (-self.damping - disc)]) \
            / (2.0 * self.inertia)


def cosine_norms(count: int, length: float) -> np.ndarray:
    """Return a_m with a_m cos(m pi s / l) orthonormal in L2(0, l)."""
    norms = np.full(count, math.sqrt(2.0 / length))
    norms[0] = math.sqrt(1.0 / length)
    return norms


def output_moments(count: int, length: float) -> np.ndarray:
    """Return int_0^l sin(pi s / 2l) cos(m pi s / l) ds = 2l / (pi (1 - 4 m^2)), exactly."""
    m = np.arange(count, dtype=float)
    return 2.0 * length / (math.pi * (1.0 - 4.0 * m**2))


def cosine_moments(profile: Callable[[np.ndarray], np.ndarray], length: float,
                   count: int) -> np.ndarray:
    """
    Return int_0^l g(s) cos(j pi s / l) ds for j < ``count``, by the trapezoid rule (a DCT-I).

    The rule is spectrally accurate here except for its O(h^2) end correction, and the grid
    has at least 4 ``count`` intervals, so h^2 g' / 12 stays near round-off.
    """
    intervals = 1 << max(6, math.ceil(math.log2(4 * count)))
    s = np.linspace(0.0, length, intervals + 1)
    h = length / intervals
    return 0.5 * h * fft.dct(profile(s), type=1)[:count]


def arm_modes(arm: ArmParams, count: int,
              slope: Callable[[np.ndarray], np.ndarray] | None = None) -> ArmModes:
    """
    Return ``count`` modes of ``arm`` linearised with gravity slope g(s) = ``slope`` (or none).

    See the module docstring: exact cosines without gravity; with it, the first
    COUPLED_MODES coupled exactly, the rest with their own diagonal entry.
    """
    if count < 2:
        raise ValueError('count must be >= 2')
    length, ei = arm.length, arm.bending_stiffness
    m = np.arange(count, dtype=float)
    norms = cosine_norms(count, length)
    stiffness = arm.elastic - ei * (m * math.pi / length) ** 2
    tip = norms * np.where(m % 2 == 0, 1.0, -1.0)
    base = norms.copy()
    output = norms * output_moments(count, length)
    if slope is None:
        return ArmModes(arm.inertia_density, arm.damping, stiffness, tip, base, output)
    moments = cosine_moments(slope, length, 2 * count)
    # psi_m psi_n = a_m a_n (cos((m - n) x) + cos((m + n) x)) / 2
    diagonal = norms**2 * 0.5 * (moments[0] + moments[2 * np.arange(count)])
    stiffness = stiffness - diagonal
    coupled = min(count, COUPLED_MODES)
    i = np.arange(coupled)
    galerkin = np.outer(norms[:coupled], norms[:coupled]) * 0.5 * (
        moments[np.abs(i[:, None] - i[None, :])] + moments[i[:, None] + i[None, :]])
    block = np.diag(stiffness[:coupled] + diagonal[:coupled]) - galerkin
    values, vectors = linalg.eigh(block)
    stiffness = np.concatenate([values, stiffness[coupled:]])
    tip = np.concatenate([vectors.T @ tip[:coupled], tip[coupled:]])
    base = np.concatenate([vectors.T @ base[:coupled], base[coupled:]])
    output = np.concatenate([vectors.T @ output[:coupled], output[coupled:]])
    return ArmModes(arm.inertia_density, arm.damping, stiffness, tip, base, output)


@dataclass(frozen=True)
class ContinuousLaw:
    """(3.3) on the continuous arm, as the gains on a mode's amplitude and rate read it."""

    base_gain: float
    """EI w_s(0) with the law's EI and w_s(0) = pi / 2l [N m / rad]."""
    k1: float
    k2: float

    @classmethod
    def of(cls, law: PDLaw) -> 'ContinuousLaw':
        """Return ``law``'s gains on the continuous arm (the law's arm, nominal constants)."""
        arm = law.arm
        return cls(arm.bending_stiffness * math.pi / (2.0 * arm.length), law.gains.k1,
                   law.gains.k2)

    def rows(self, modes: ArmModes) -> tuple[np.ndarray, np.ndarray]:
        """Return d tau / d a_n and d tau / d a_n' for every mode."""
        return (-self.base_gain * modes.base - self.k1 * modes.output,
                -self.k2 * modes.output)


def continuous_matrix(modes: ArmModes, law: ContinuousLaw) -> np.ndarray:
    """Return the continuous closed loop's matrix in the modal state (a_0, a_0', a_1, ...)."""
    n = modes.count
    a = np.zeros((2 * n, 2 * n))
    idx = np.arange(n)
    a[2 * idx, 2 * idx + 1] = 1.0
    a[2 * idx + 1, 2 * idx] = modes.stiffness / modes.inertia
    a[2 * idx + 1, 2 * idx + 1] = -modes.damping / modes.inertia
    gain_q, gain_v = law.rows(modes)
    row = np.empty(2 * n)
    row[0::2], row[1::2] = gain_q, gain_v
    a[2 * idx + 1, :] += np.outer(modes.tip / modes.inertia, row)
    return a


@dataclass(frozen=True)
class OnePeriodMap:
    """Phi = blockdiag(E_n) + Gamma K^T, the exact one-period map of the modal loop."""

    blocks: np.ndarray
    """E_n = exp(A_n T), shape (modes, 2, 2)."""
    response: np.ndarray
    """Gamma_n: the state after one period under a held unit moment, from rest, (modes, 2)."""
    gains: np.ndarray
    """K_n: the law's moment per unit of each mode's amplitude and rate, (modes, 2)."""
    period: float

    def matrix(self) -> np.ndarray:
        """Build the map densely, for a moderate number of modes."""
        n = self.blocks.shape[0]
        phi = linalg.block_diag(*self.blocks) if n <= 64 else _block_diagonal(self.blocks)
        return phi + np.outer(self.response.reshape(-1), self.gains.reshape(-1))

    def secular(self, z: complex) -> tuple[complex, complex]:
        """Return f(z) = 1 - K^T (z - E)^(-1) Gamma and f'(z); f = 0 at every multiplier."""
        e, g, k = self.blocks, self.response, self.gains
        d0, d1 = z - e[:, 0, 0], z - e[:, 1, 1]
        det = d0 * d1 - e[:, 0, 1] * e[:, 1, 0]
        w0 = (d1 * g[:, 0] + e[:, 0, 1] * g[:, 1]) / det
        w1 = (e[:, 1, 0] * g[:, 0] + d0 * g[:, 1]) / det
        v0 = (d1 * w0 + e[:, 0, 1] * w1) / det
        v1 = (e[:, 1, 0] * w0 + d0 * w1) / det
        value = 1.0 - np.sum(k[:, 0] * w0 + k[:, 1] * w1)
        slope = np.sum(k[:, 0] * v0 + k[:, 1] * v1)
        return complex(value), complex(slope)

    def follow(self, start: complex) -> complex | None:
        """Return the multiplier Newton's method reaches from ``start``; None if it does not."""
        z = complex(start)
        for _ in range(NEWTON_STEPS):
            value, slope = self.secular(z)
            if slope == 0.0 or not np.isfinite(slope):
                return None
            step = value / slope
            z -= step
            if abs(step) <= 1e-14 * max(abs(z), 1.0):
                return z
        return None


def _block_diagonal(blocks: np.ndarray) -> np.ndarray:
    n = blocks.shape[0]
    out = np.zeros((2 * n, 2 * n))
    idx = np.arange(n)
    for i in range(2):
        for j in range(2):
            out[2 * idx + i, 2 * idx + j] = blocks[:, i, j]
    return out


SERIES_LIMIT = 1e-6
"""
Below this |kappa| T^2 / I_rho a mode's held response comes from a 3 x 3 exponential: the
division below loses about 1e-16 / SERIES_LIMIT of its relative accuracy.
"""


def held_response(modes: ArmModes, period: float) -> tuple[np.ndarray, np.ndarray]:
    """
    Return E_n = exp(A_n T) and Gamma_n, each mode's state after T under a held unit moment.

    Both are the arm's alone: the law enters the map only through K, so a search over gains
    takes them once per plant. In closed form, with A_n = [[0, 1], [alpha, -beta]],
    D = beta^2 / 4 + alpha, and C = cosh(sqrt(D) T), S = sinh(sqrt(D) T) / sqrt(D) (cos and
    sin / sqrt(-D) when D < 0):

        E_n = exp(-beta T / 2) [[C + beta S / 2, S], [alpha S, C - beta S / 2]],
        Gamma_n = gamma [J, E_01],  alpha J = E_11 - 1 + beta E_01  (int of the ODE),

    and, where alpha T^2 is too small for that division, the exponential of the augmented
    3 x 3 matrix (a mode or two at most).
    """
    t = float(period)
    alpha = modes.stiffness / modes.inertia
    beta = modes.damping / modes.inertia
    gamma = modes.tip / modes.inertia
    d = 0.25 * beta**2 + alpha
    root = np.sqrt(np.abs(d))
    arg = root * t
    waves = d < 0.0
    c, wave = np.empty_like(arg), np.empty_like(arg)
    c[waves], wave[waves] = np.cos(arg[waves]), np.sin(arg[waves])
    c[~waves], wave[~waves] = np.cosh(arg[~waves]), np.sinh(arg[~waves])
    s = np.divide(wave, root, out=np.full_like(root, t), where=arg > 1e-300)
    decay = math.exp(-0.5 * beta * t)
    blocks = np.empty((modes.count, 2, 2))
    blocks[:, 0, 0] = decay * (c + 0.5 * beta * s)
    blocks[:, 0, 1] = decay * s
    blocks[:, 1, 0] = decay * alpha * s
    blocks[:, 1, 1] = decay * (c - 0.5 * beta * s)
    small = np.abs(alpha) * t**2 < SERIES_LIMIT
    safe = np.where(small, 1.0, alpha)
    integral = (blocks[:, 1, 1] - 1.0 + beta * blocks[:, 0, 1]) / safe
    response = np.stack([gamma * integral, gamma * blocks[:, 0, 1]], axis=1)
    for n in np.flatnonzero(small):
        augmented = np.array([[0.0, 1.0, 0.0], [alpha[n], -beta, gamma[n]], [0.0, 0.0, 0.0]])
        exponential = linalg.expm(augmented * t)
        blocks[n], response[n] = exponential[:2, :2], exponential[:2, 2]
    return blocks, response


def one_period_map(modes: ArmModes, law: ContinuousLaw, period: float,
                   held: tuple[np.ndarray, np.ndarray] | None = None) -> OnePeriodMap:
    """Return the exact one-period map of the modal loop under the law held for ``period``."""
    blocks, response = held_response(modes, period) if held is None else held
    gain_q, gain_v = law.rows(modes)
    return OnePeriodMap(blocks, response, np.stack([gain_q, gain_v], axis=1), period)


def partial_hold_abscissa(modes: ArmModes, held: ContinuousLaw, applied: ContinuousLaw,
                          period: float) -> float:
    """
    Return log|mu| / T when only the ``held`` terms are held and ``applied`` act continuously.

    The two laws add up to the one under test: ContinuousLaw(base_gain, 0, k2) held with
    ContinuousLaw(0, k1, 0) continuous holds the base and derivative terms only. This asks
    which term of (3.3) a hold destabilises; it takes one dense exponential of the whole
    loop, so keep ``modes`` to a few hundred.
    """
    n = modes.count
    tip = np.zeros(2 * n)
    tip[1::2] = modes.tip / modes.inertia
    augmented = np.zeros((2 * n + 1, 2 * n + 1))
    augmented[:2 * n, :2 * n] = continuous_matrix(modes, applied)
    augmented[:2 * n, -1] = tip
    exponential = linalg.expm(augmented * period)
    gain_q, gain_v = held.rows(modes)
    row = np.empty(2 * n)
    row[0::2], row[1::2] = gain_q, gain_v
    phi = exponential[:2 * n, :2 * n] + np.outer(exponential[:2 * n, -1], row)
    return math.log(float(np.max(np.abs(linalg.eigvals(phi))))) / period


@dataclass(frozen=True)
class Level:
    """One refinement level: its modes and its dominant multiplier."""

    modes: int
    multiplier: complex | None
    """None when a followed multiplier was lost (Newton did not converge)."""
    period: float

    @property
    def abscissa(self) -> float:
        """Return log|mu| / T of the dominant multiplier [1/s]; nan when it was lost."""
        if self.multiplier is None:
            return math.nan
        return math.log(abs(self.multiplier)) / self.period

    def to_dict(self) -> dict:
        """JSON form."""
        value = self.abscissa
        return {'modes': self.modes, 'abscissa': value if math.isfinite(value) else None}


@dataclass(frozen=True)
class ArmSampledSpectrum:
    """The arm's sampled-data loop at successive refinements, and whether it has converged."""

    levels: tuple[Level, ...]
    period: float

    @property
    def abscissa(self) -> float:
        """Return the finest level's abscissa [1/s]."""
        return self.levels[-1].abscissa

    @property
    def tolerance(self) -> float:
        """Return the convergence tolerance at the finest level's abscissa [1/s]."""
        value = self.abscissa
        return ABS_TOLERANCE + REL_TOLERANCE * (abs(value) if math.isfinite(value) else 0.0)

    @property
    def change(self) -> float:
        """Return |abscissa(finest) - abscissa(the level before)| [1/s]."""
        if len(self.levels) < 2:
            return math.nan
        return abs(self.levels[-1].abscissa - self.levels[-2].abscissa)

    @property
    def converged(self) -> bool:
        """Return whether the last two levels agree within the tolerance."""
        return bool(self.change <= self.tolerance)

    @property
    def verdict(self) -> str:
        """Return 'stable' or 'unstable' when converged and clear of 0; else why not."""
        if not self.converged:
            return 'unconverged'
        if abs(self.abscissa) <= self.tolerance:
            return 'marginal'
        return 'stable' if self.abscissa < 0.0 else 'unstable'

    @property
    def stable(self) -> bool | None:
        """Return True or False for a verdict, None when there is none."""
        return {'stable': True, 'unstable': False}.get(self.verdict)

    @property
    def spectral_radius(self) -> float:
        """Return |mu| of the finest level's dominant multiplier."""
        return math.exp(self.abscissa * self.period)

    def to_dict(self) -> dict:
        """JSON form."""
        value = self.abscissa
        return {'model': 'modal Galerkin, exact hold', 'control_period': self.period,
                'abscissa': value if math.isfinite(value) else None,
                'spectral_radius': self.spectral_radius if math.isfinite(value) else None,
                'converged': self.converged, 'verdict': self.verdict, 'stable': self.stable,
                'tolerance': self.tolerance,
                'change': self.change if math.isfinite(self.change) else None,
                'tolerance_rule': f'|change| <= {ABS_TOLERANCE:g} 1/s + {REL_TOLERANCE:g} '
                                  '|abscissa| between the last two levels',
                'refinement': [level.to_dict() for level in self.levels]}


def gravity_slope(model: ArmModel, q_star: np.ndarray
                  ) -> Callable[[np.ndarray], np.ndarray] | None:
    """Return g(s) = dh/dq at the grid's q*, interpolated (cubic); None without gravity."""
    if model.gravity.name == 'none':
        return None
    return interpolate.CubicSpline(model.grid.s, model.gravity.slope(q_star))


def leading_multipliers(phi: OnePeriodMap, count: int = CANDIDATES) -> np.ndarray:
    """Return the ``count`` largest multipliers of ``phi`` with Im >= 0, by a dense solve."""
    mu = linalg.eigvals(phi.matrix())
    mu = mu[mu.imag >= -1e-12 * np.abs(mu)]
    return mu[np.argsort(-np.abs(mu))][:count]


def _levels(levels: Sequence[int]) -> tuple[int, ...]:
    levels = tuple(int(n) for n in levels)
    if not levels or levels[0] < 2 or any(b <= a for a, b in zip(levels, levels[1:])):
        raise ValueError('levels must be increasing mode counts >= 2')
    return levels


def _first(modes: ArmModes, count: int) -> ArmModes:
    return ArmModes(modes.inertia, modes.damping, modes.stiffness[:count], modes.tip[:count],
                    modes.base[:count], modes.output[:count])


def level_modes(arm: ArmParams, counts: Sequence[int],
                slope: Callable[[np.ndarray], np.ndarray] | None = None
                ) -> dict[int, ArmModes]:
    """
    Return the modes at each of ``counts``, keyed by count.

    A level of at least COUPLED_MODES modes (any level without gravity) is the first
    ``count`` modes of the largest one, exactly as :func:`arm_modes` would build it, so the
    largest is built once and the others are its slices.
    """
    counts = sorted({int(n) for n in counts})
    largest = arm_modes(arm, counts[-1], slope)
    out = {}
    for count in counts:
        sliced = slope is None or count >= COUPLED_MODES
        out[count] = largest if count == counts[-1] else \
            _first(largest, count) if sliced else arm_modes(arm, count, slope)
    return out


def _maps(modes: dict[int, ArmModes], law: ContinuousLaw, period: float,
          held: dict[int, tuple[np.ndarray, np.ndarray]]) -> dict[int, OnePeriodMap]:
    return {count: one_period_map(m, law, period, held[count]) for count, m in modes.items()}


def _held(modes: dict[int, ArmModes], period: float
          ) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Return each level's held responses, slicing the largest where its modes are a slice."""
    counts = sorted(modes)
    top = modes[counts[-1]]
    blocks, response = held_response(top, period)
    out = {}
    for count in counts:
        m = modes[count]
        same = m.stiffness.base is top.stiffness or m is top
        out[count] = (blocks[:count], response[:count]) if same else held_response(m, period)
    return out


def track(start: OnePeriodMap, maps: Sequence[OnePeriodMap]) -> ArmSampledSpectrum:
    """
    Follow the leading multipliers of ``start`` (a dense solve) through ``maps``, coarse first.

    A level whose followed multiplier Newton's method loses ends the table there, with no
    abscissa: the refinement is then unconverged.
    """
    candidates = list(leading_multipliers(start))
    found = []
    for phi in maps:
        followed = candidates if phi is start else [phi.follow(z) for z in candidates]
        count = phi.blocks.shape[0]
        if any(z is None for z in followed):
            found.append(Level(count, None, phi.period))
            break
        candidates = followed
        found.append(Level(count, max(followed, key=abs), phi.period))
    return ArmSampledSpectrum(tuple(found), start.period)


class SampledArm:
    """
    One arm's sampled-data loop at every refinement level, for any law on it.

    The modes and the held responses are the arm's: without gravity they are taken once and
    kept for every law (a gain search); with gravity they depend on the rest point, which
    moves with the law, and are kept for the last rest point only.
    """

    def __init__(self, plant_model: ArmModel, period: float,
                 levels: Sequence[int] | None = None) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError('period must be finite and > 0')
        self.plant_model = plant_model
        self.period = float(period)
        self.levels = _levels(MODE_LEVELS if levels is None else levels)
        self.dense = min(self.levels[0], DENSE_MODES)
        self._key: bytes | None = None
        self._arm: tuple[dict, dict] = ({}, {})

    def _modes(self, law: PDLaw) -> tuple[dict, dict]:
        model, slope, key = self.plant_model, None, b''
        if model.gravity.name != 'none':
            q_star = linearisation_point(model, law)
            slope, key = gravity_slope(model, q_star), q_star.tobytes()
        if key != self._key:
            modes = level_modes(model.arm, (self.dense, *self.levels), slope)
            self._arm = (modes, _held(modes, self.period))
            self._key = key
        return self._arm

    def spectrum(self, law: PDLaw) -> ArmSampledSpectrum:
        """Return the dominant multiplier under ``law`` at each level, and the verdict."""
        modes, held = self._modes(law)
        maps = _maps(modes, ContinuousLaw.of(law), self.period, held)
        return track(maps[self.dense], [maps[count] for count in self.levels])


def refine(arm: ArmParams, law: ContinuousLaw, period: float,
           slope: Callable[[np.ndarray], np.ndarray] | None = None,
           levels: Sequence[int] | None = None) -> ArmSampledSpectrum:
    """Return the dominant multiplier of the modal loop of ``arm`` at each of ``levels``."""
    levels = _levels(MODE_LEVELS if levels is None else levels)
    dense = min(levels[0], DENSE_MODES)
    modes = level_modes(arm, (dense, *levels), slope)
    maps = _maps(modes, law, period, _held(modes, period))
    return track(maps[dense], [maps[count] for count in levels])


def arm_sampled_spectrum(plant_model: ArmModel, law: PDLaw, period: float,
                         levels: Sequence[int] | None = None) -> ArmSampledSpectrum:
    """
    Return the converged sampled-data loop of ``plant_model``'s arm under ``law`` held for T.

    Gravity is linearised at the rest point every spectrum of the project uses,
    :func:`linearisation_point` on ``plant_model``'s grid.
    """
    return SampledArm(plant_model, period, levels).spectrum(law)


def preset_arm_spectrum(preset, levels: Sequence[int] | None = None) -> ArmSampledSpectrum:
    """Return the converged sampled-data loop of ``preset``'s arm (plant.* included)."""
    return arm_sampled_spectrum(preset.plant_model, preset.law, preset.sim.control_period,
                                levels)


def hold_attribution(preset, modes: int = 256) -> dict[str, float]:
    """
    Return the abscissa of ``preset``'s sampled arm with each term of (3.3) held or not.

    The question the keys answer: which term does the hold destabilise. 'held' holds the
    whole law (the loop as a controller runs it); 'derivative_continuous' applies k2 e'
    continuously and holds the rest; 'base_continuous' the same for the base term
    EI w_s(0) q(t, 0); 'without_base' drops the base term altogether; 'continuous' holds
    nothing (the continuous loop on the modal model). Dense, on ``modes`` modes, without
    gravity's rest point (the presets this is asked of have none); +-0.05 1/s of converged.
    """
    if preset.plant_model.gravity.name != 'none':
        raise ValueError('hold_attribution takes an arm without gravity')
    basis = arm_modes(preset.plant, modes)
    law = ContinuousLaw.of(preset.law)
    none = ContinuousLaw(0.0, 0.0, 0.0)
    period = preset.sim.control_period
    cases = {
        'held': (law, none),
        'derivative_continuous': (ContinuousLaw(law.base_gain, law.k1, 0.0),
                                  ContinuousLaw(0.0, 0.0, law.k2)),
        'base_continuous': (ContinuousLaw(0.0, law.k1, law.k2),
                            ContinuousLaw(law.base_gain, 0.0, 0.0)),
        'without_base': (ContinuousLaw(0.0, law.k1, law.k2), none),
        'continuous': (none, law),
    }
    return {name: partial_hold_abscissa(basis, held, applied, period)
            for name, (held, applied) in cases.items()}


def held_derivative_edge(damping: float, inertia: float, period: float) -> float:
    """
    Return the k2 at which a held derivative term stops damping a rigid e-loop.

    I_rho e'' = -b e' - k2 e'(t_k) over one period maps e' by exp(-beta T) - (k2 / b)
    (1 - exp(-beta T)), beta = b / I_rho; that multiplier reaches -1 at k2 = b coth(beta T / 2),
    about 2 I_rho / T. Only k2 is held: the plant's own damping b acts continuously.
    """
    beta = damping / inertia
    if beta == 0.0:
        return 2.0 * inertia / period
    return damping / math.tanh(0.5 * beta * period)


def derivative_edge(preset, low: float, high: float, tolerance: float = 1e-4,
                    levels: Sequence[int] | None = None) -> float:
    """
    Return the k2 in [low, high] where ``preset``'s sampled arm crosses from stable to not.

    Bisection on the converged abscissa at the preset's k1: ``low`` must be stable and
    ``high`` not; one crossing is assumed. ``tolerance`` is relative to k2.
    """
    loop = SampledArm(preset.plant_model, preset.sim.control_period, levels)

    def abscissa(k2: float) -> float:
        gains = replace(preset.gains, k2=k2)
        return loop.spectrum(PDLaw(preset.arm, preset.output, preset.desired, gains)).abscissa

    if not (abscissa(low) < 0.0 <= abscissa(high)):
        raise ValueError('k2 = low must be stable and k2 = high not')
    while high - low > tolerance * high:
        middle = 0.5 * (low + high)
        low, high = (middle, high) if abscissa(middle) < 0.0 else (low, middle)
    return 0.5 * (low + high)
