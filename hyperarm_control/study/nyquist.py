# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Remark 3's transfer functions (3.28), (3.29) and a Nyquist verdict computed, not read off.

(3.28)  G(s)    = 1 / (I_rho s^2 + b s + (lambda EI - c + n h_G1))
(3.29)  G_SA(s) = (k1 + k2 s) / (I_rho s^2 + B s + (lambda EI - c + n h_G1))

for an arm of n segments, lambda = (pi / 2l)^2 (the paper's continuous lambda) and B = b, the
paper's damping (it writes B in (3.29) and b in (3.28) for the same constant). The paper calls
G_SA the closed-loop transfer function; it is the open loop C G of the PD law C = k1 + k2 s
and the arm G, and the Nyquist criterion is applied to it as such: unity negative feedback,
closed-loop characteristic polynomial den + num.

The verdict is generic for any proper rational L = num / den. P counts the roots of den with
Re > 0. N is the counter-clockwise winding number of 1 + L(j w) about 0 for w from -inf to
+inf, from the unwrapped phase of the sampled curve. The D-contour (up the imaginary axis,
back along the right half-plane at infinity) runs clockwise, so the argument principle with
counter-clockwise N reads Z = P - N: Z closed-loop roots with Re > 0. The arc at infinity adds
nothing, as L is proper and 1 + L(inf) != 0 (checked).

Sampling: w = scale tan(theta) covers (-inf, inf), and around each root r of den and of
den + num (where the phase of 1 + L turns fastest) w = Im r + d tan(phi) with d the root's
distance from the contour. With phi uniform, each root factor turns by at most pi / (K + 1)
between samples. The grid doubles until N is the same twice and the largest phase step is
below PHASE_STEP_BOUND.

Roots on the imaginary axis (|Re r| <= AXIS_RTOL times the largest root modulus) get the
standard indentation: the contour is taken at Re s = +sigma, with sigma between the axis
tolerance and the smallest real part in the open right half-plane. Open-loop poles there are
then not counted in P (they are reported as ``open_loop_axis_poles``); closed-loop roots there
make the loop marginal, which is reported as not stable.
"""

from dataclasses import dataclass
import math
from typing import Iterable, Sequence

from hyperarm_sim.errors import ComputationError, ParameterError
import numpy as np
from scipy import optimize

AXIS_RTOL = 1e-10
"""Roots with |Re| below this times the largest root modulus lie on the imaginary axis."""
PHASE_STEP_BOUND = math.pi / 8.0
"""The largest phase step of 1 + L between samples that a converged count may have [rad]."""
MAX_SAMPLES = 2 ** 22


class NyquistMismatch(ComputationError):
    """The Nyquist count and the closed-loop roots disagree: never reported silently."""


def polynomial(coefficients: Sequence[float], name: str) -> np.ndarray:
    """Return real coefficients, highest power first, without leading zeros ([0] if none)."""
    try:
        array = np.atleast_1d(np.asarray(coefficients, dtype=float))
    except (TypeError, ValueError):
        raise ParameterError(name, 'must be real polynomial coefficients', coefficients) \
            from None
    if array.ndim != 1 or not np.all(np.isfinite(array)):
        raise ParameterError(name, 'must be a list of finite coefficients', coefficients)
    trimmed = np.trim_zeros(array, 'f')
    return trimmed if trimmed.size else np.zeros(1)


@dataclass(frozen=True)
class NyquistVerdict:
    """The Nyquist criterion for L = num / den under unity negative feedback."""

    numerator: tuple[float, ...]
    denominator: tuple[float, ...]
    open_loop_poles: tuple[complex, ...]
    closed_loop_roots: tuple[complex, ...]
    """Roots of den + num: the closed-loop poles."""
    open_loop_unstable_poles: int
    """P: poles of L with Re > 0."""
    open_loop_axis_poles: int
    """Poles of L on the imaginary axis, passed by the indentation (not in P)."""
    encirclements: int
    """N: counter-clockwise encirclements of -1 by L(j w), w from -inf to inf."""
    closed_loop_unstable_roots: int
    """Z = P - N, which the closed-loop roots confirm."""
    closed_loop_axis_roots: int
    """Closed-loop roots on the imaginary axis: a marginal loop, not a stable one."""
    contour_shift: float
    """sigma: the contour is Re s = sigma (0 unless a root lies on the axis) [1/s]."""
    samples: int
    max_phase_step: float
    """Largest phase step of 1 + L between consecutive samples [rad]."""
    modulus_margin: float
    """min over the contour of |1 + L|: the distance of the curve from -1 (0 when a
    closed-loop root lies on the imaginary axis)."""

    @property
    def closed_loop_stable(self) -> bool:
        """Whether no closed-loop root has Re >= 0: Z = 0 and none on the axis."""
        return self.closed_loop_unstable_roots == 0 and self.closed_loop_axis_roots == 0

    def to_dict(self) -> dict:
        """JSON form; complex numbers as [re, im] pairs."""
        return {
            'numerator': list(self.numerator),
            'denominator': list(self.denominator),
            'open_loop_unstable_poles': self.open_loop_unstable_poles,
            'encirclements': self.encirclements,
            'closed_loop_stable': self.closed_loop_stable,
            'closed_loop_unstable_roots': self.closed_loop_unstable_roots,
            'closed_loop_roots': [[z.real, z.imag] for z in self.closed_loop_roots],
            'open_loop_poles': [[p.real, p.imag] for p in self.open_loop_poles],
            'open_loop_axis_poles': self.open_loop_axis_poles,
            'closed_loop_axis_roots': self.closed_loop_axis_roots,
            'contour_shift': self.contour_shift,
            'samples': self.samples,
            'max_phase_step': self.max_phase_step,
            'modulus_margin': self.modulus_margin,
        }


def _padded(poly: np.ndarray, size: int) -> np.ndarray:
    return np.concatenate((np.zeros(size - poly.size), poly))


def _frequencies(roots: np.ndarray, sigma: float, scale: float, base: int,
                 local: int) -> np.ndarray:
    """Sorted w: ``base`` on scale tan(theta), ``local`` around each root's Im r."""
    theta = np.linspace(-0.5 * math.pi, 0.5 * math.pi, base + 2)[1:-1]
    phi = np.linspace(-0.5 * math.pi, 0.5 * math.pi, local + 2)[1:-1]
    parts = [scale * np.tan(theta)]
    for root in roots:
        distance = abs(root.real - sigma)
        parts.append(root.imag + distance * np.tan(phi))
    return np.unique(np.concatenate(parts))


def _contour_shift(roots: np.ndarray, tolerance: float, scale: float) -> float:
    """Return sigma: 0, or between the axis tolerance and the smallest Re > tolerance."""
    if not np.any(np.abs(roots.real) <= tolerance):
        return 0.0
    right = roots.real[roots.real > tolerance]
    nearest = min(float(right.min()), scale) if right.size else scale
    return math.sqrt(tolerance * nearest)


def nyquist_verdict(numerator: Sequence[float], denominator: Sequence[float],
                    phase_step_bound: float = PHASE_STEP_BOUND,
                    max_samples: int = MAX_SAMPLES) -> NyquistVerdict:
    """
    Return P, N and Z = P - N for L = num / den, checked against the closed-loop roots.

    Coefficients are highest power first. L must be proper (deg num <= deg den) and the loop
    well posed (1 + L(inf) != 0). Raises :class:`NyquistMismatch` if Z and the roots of
    den + num disagree, ComputationError if the sampling does not converge within max_samples.
    """
    num = polynomial(numerator, 'numerator')
    den = polynomial(denominator, 'denominator')
    if not np.any(den):
        raise ParameterError('denominator', 'must not be zero', den.tolist())
    if num.size > den.size and np.any(num):
        raise ParameterError('numerator', 'degree must not exceed that of the denominator: L '
                             'must be proper', num.tolist())
    char = _padded(den, den.size) + _padded(num, den.size) if np.any(num) else den.copy()
    at_infinity = 1.0 + (num[0] / den[0] if num.size == den.size and np.any(num) else 0.0)
    if abs(at_infinity) <= 1e-12:
        raise ParameterError('numerator', '1 + L(inf) = 0: the closed loop is not proper '
                             '(a closed-loop root at infinity)', num.tolist())
    try:
        with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
            poles = np.roots(den).astype(complex)
            closed = np.roots(char).astype(complex)
    except np.linalg.LinAlgError:
        raise ParameterError('denominator', 'coefficient ratios overflow double precision: '
                             'rescale the loop', den.tolist()) from None
    roots = np.concatenate((poles, closed))
    scale = float(np.max(np.abs(roots))) if roots.size else 1.0
    scale = scale if scale > 0.0 else 1.0
    tolerance = AXIS_RTOL * scale
    sigma = _contour_shift(roots, tolerance, scale)

    def one_plus_loop(w: np.ndarray) -> np.ndarray:
        s = sigma + 1j * w
        return np.polyval(char, s) / np.polyval(den, s)

    base, local, previous = 64, 16, None
    while True:
        w = _frequencies(roots, sigma, scale, base, local)
        values = np.concatenate(([at_infinity], one_plus_loop(w), [at_infinity]))
        if not np.all(np.isfinite(values)):
            raise ParameterError('denominator', 'L(j w) overflows on the contour: rescale the '
                                 'coefficients', den.tolist())
        phase = np.unwrap(np.angle(values))
        max_step = float(np.max(np.abs(np.diff(phase))))
        turns = (phase[-1] - phase[0]) / (2.0 * math.pi)
        count = int(round(turns))
        if abs(turns - count) > 1e-6:
            raise ComputationError(f'1 + L(j w) is not a closed curve: {turns} turns')
        if max_step < phase_step_bound and count == previous:
            break
        if w.size * 2 > max_samples:
            raise ComputationError(f'Nyquist sampling did not converge at {w.size} samples '
                                   f'(largest phase step {max_step:.3g} rad)')
        previous, base, local = count, base * 2, local * 2

    unstable = int(np.sum(poles.real > tolerance))
    closed_unstable = unstable - count
    from_roots = int(np.sum(closed.real > tolerance))
    if closed_unstable != from_roots:
        raise NyquistMismatch(f'Nyquist gives Z = P - N = {unstable} - {count} = '
                              f'{closed_unstable}, but {from_roots} roots of den + num have '
                              f'Re > 0: {closed.tolist()}')
    axis_roots = int(np.sum(np.abs(closed.real) <= tolerance))
    return NyquistVerdict(
        tuple(float(c) for c in num), tuple(float(c) for c in den),
        tuple(complex(p) for p in poles), tuple(complex(z) for z in closed),
        unstable, int(np.sum(np.abs(poles.real) <= tolerance)), count, closed_unstable,
        axis_roots, sigma, int(w.size), max_step,
        # A closed-loop root on the axis puts -1 on the curve itself; the shifted contour
        # would only pass near it.
        0.0 if axis_roots else _modulus_margin(one_plus_loop, w, np.abs(values[1:-1]),
                                               abs(at_infinity)))


def _modulus_margin(one_plus_loop, w: np.ndarray, magnitude: np.ndarray,
                    at_infinity: float) -> float:
    """Return min |1 + L| on the contour: the best sample, refined between its neighbours."""
    best = int(np.argmin(magnitude))
    if magnitude[best] >= at_infinity:
        return float(at_infinity)
    low, high = w[max(best - 1, 0)], w[min(best + 1, w.size - 1)]
    if high <= low:
        return float(magnitude[best])
    refined = optimize.minimize_scalar(lambda x: abs(one_plus_loop(np.array([x]))[0]),
                                       bounds=(low, high), method='bounded',
                                       options={'xatol': 1e-12 * max(1.0, abs(w[best]))})
    return float(min(magnitude[best], refined.fun))


def frequency_response(numerator: Sequence[float], denominator: Sequence[float],
                       frequencies: np.ndarray) -> np.ndarray:
    """Return L(j w) at ``frequencies`` [rad/s]."""
    s = 1j * np.asarray(frequencies, dtype=float)
    return np.polyval(polynomial(numerator, 'numerator'), s) / np.polyval(
        polynomial(denominator, 'denominator'), s)


@dataclass(frozen=True)
class RemarkConstants:
    """The constants (3.28) and (3.29) take from a preset."""

    inertia: float
    """I_rho [kg m]."""
    damping: float
    """b, which (3.29) calls B [N m s/rad per m]."""
    bending_stiffness: float
    elastic: float
    """c [N m/rad per m]."""
    lam: float
    """The paper's lambda = (pi / 2l)^2 [1/m^2]."""
    k1: float
    k2: float

    @classmethod
    def from_preset(cls, preset) -> 'RemarkConstants':
        """Take I_rho, b, EI, c, lambda, k1 and k2 from a :class:`Preset`."""
        arm = preset.arm
        return cls(arm.inertia_density, arm.damping, arm.bending_stiffness, arm.elastic,
                   preset.output.lam_continuous, preset.gains.k1, preset.gains.k2)

    def stiffness(self, segments: int, h_g1: float) -> float:
        """Return lambda EI - c + n h_G1, the constant term of (3.28) [N m/(rad m)]."""
        return self.lam * self.bending_stiffness - self.elastic + segments * h_g1


def _require_segments(segments: int) -> int:
    if isinstance(segments, bool) or not isinstance(segments, (int, np.integer)) \
            or segments < 1:
        raise ParameterError('segments', 'must be a whole number >= 1', segments)
    return int(segments)


def arm_transfer_function(constants: RemarkConstants, segments: int,
                          h_g1: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (num, den) of (3.28), G = 1 / (I_rho s^2 + b s + lambda EI - c + n h_G1)."""
    segments = _require_segments(segments)
    return np.array([1.0]), np.array([constants.inertia, constants.damping,
                                      constants.stiffness(segments, h_g1)])


def loop_transfer_function(constants: RemarkConstants, segments: int, h_g1: float,
                           k2: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return (num, den) of (3.29), G_SA = (k1 + k2 s) / (I_rho s^2 + B s + ...), B = b."""
    _, den = arm_transfer_function(constants, segments, h_g1)
    return np.array([constants.k2 if k2 is None else float(k2), constants.k1]), den


@dataclass(frozen=True)
class SegmentResult:
    """The Nyquist verdict of (3.29) for one segment count and one k2."""

    segments: int
    k2: float
    h_G1_used: float
    stiffness: float
    """lambda EI - c + n h_G1: P = 1 iff it is < 0 (I_rho > 0)."""
    verdict: NyquistVerdict

    def to_dict(self) -> dict:
        """JSON form: n, the verdict's keys, h_G1_used, k2 and the stiffness."""
        return {'n': self.segments, **self.verdict.to_dict(), 'h_G1_used': self.h_G1_used,
                'k2': self.k2, 'stiffness': self.stiffness}


def segment_result(constants: RemarkConstants, segments: int, h_g1: float,
                   k2: float | None = None) -> SegmentResult:
    """Return the verdict of (3.29) for ``segments`` segments, at k2 (default the preset's)."""
    num, den = loop_transfer_function(constants, segments, h_g1, k2)
    return SegmentResult(int(segments), float(num[0]), float(h_g1),
                         constants.stiffness(int(segments), h_g1), nyquist_verdict(num, den))


def segment_study(constants: RemarkConstants, segments: Iterable[int],
                  h_g1: float) -> list[SegmentResult]:
    """Return Figure 4's verdicts: (3.29) for each segment count, at the preset's k2."""
    return [segment_result(constants, n, h_g1) for n in segments]


def k2_study(constants: RemarkConstants, k2_values: Iterable[float], h_g1: float,
             segments: int = 2) -> list[SegmentResult]:
    """Return Figure 5's verdicts: (3.29) for a ``segments``-segment arm at each k2."""
    return [segment_result(constants, segments, h_g1, k2) for k2 in k2_values]


@dataclass(frozen=True)
class PaperReading:
    """Where Remark 3's reading (P = 1 and N = 1, so Z = 0) holds, as c varies."""

    segments: int
    elastic_min: float
    """P = 1 iff c > lambda EI + n h_G1 (the open-loop constant turns negative)."""
    elastic_max: float
    """The closed loop is stable iff c < lambda EI + n h_G1 + k1 (and b + k2 > 0)."""
    holds: bool
    """Whether the interval is not empty and the Nyquist checks agree with it."""
    checks: tuple[tuple[float, int, int, int, bool], ...]
    """(c, P, N, Z, closed_loop_stable) at points inside and just outside the interval."""

    def to_dict(self) -> dict:
        """JSON form."""
        return {'n': self.segments, 'elastic_min': self.elastic_min,
                'elastic_max': self.elastic_max, 'holds': self.holds,
                'checks': [{'c': c, 'P': p, 'N': n, 'Z': z, 'closed_loop_stable': ok}
                           for c, p, n, z, ok in self.checks]}


def paper_reading(constants: RemarkConstants, segments: int, h_g1: float) -> PaperReading:
    """
    Return the interval of c where (3.29) has P = 1 and N = 1, with Nyquist checks.

    The bounds come from the coefficients (a quadratic with I_rho > 0 has one root in the
    right half-plane iff its constant term is negative); the checks count N from the curve
    just inside and just outside each bound, and in the middle.
    """
    c_min = constants.stiffness(segments, h_g1) + constants.elastic
    c_max = c_min + constants.k1
    if constants.damping + constants.k2 <= 0.0:
        c_max = c_min  # the closed loop has no damping: never stable
    margin = 1e-3 * max(1.0, abs(c_max - c_min))
    points = [c_min - margin, c_min + margin, 0.5 * (c_min + c_max), c_max - margin,
              c_max + margin]
    checks, agree = [], c_max > c_min
    for c in points:
        varied = RemarkConstants(constants.inertia, constants.damping,
                                 constants.bending_stiffness, c, constants.lam, constants.k1,
                                 constants.k2)
        v = segment_result(varied, segments, h_g1).verdict
        inside = c_min < c < c_max
        reading = v.open_loop_unstable_poles == 1 and v.encirclements == 1
        agree = agree and (reading == inside)
        checks.append((float(c), v.open_loop_unstable_poles, v.encirclements,
                       v.closed_loop_unstable_roots, v.closed_loop_stable))
    return PaperReading(int(segments), float(c_min), float(c_max), bool(agree), tuple(checks))
