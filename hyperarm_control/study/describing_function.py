# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Describing functions (3.24)-(3.26) of Remark 3, computed by quadrature over one period.

For an input x = A sin(theta), theta = omega t,

    h_1 = (1 / (pi A)) int_0^2pi f(A sin theta) sin theta dtheta,
    h_2 = (1 / (pi A)) int_0^2pi f(A sin theta) cos theta dtheta,

with the periodic trapezoid rule, which is spectrally accurate for smooth periodic integrands
and second order at a kink (a saturation). The sample count doubles until two estimates agree;
their last difference is reported as the quadrature error.

For a memory-less f the frequency never enters, and h_2 = 0 for every single-valued f (the
integrand is d/dtheta F(A sin theta) / A, F an antiderivative of f): the quadrature returns it
to round-off, and the frequency is carried along only as given.

The gravity term Delta h* of (3.11) is a functional of the whole shape q, not of e alone, as
Remark 3 treats it. A describing function of it needs an assumed shape:

    q(t, s) = q_d(s) + e(t) phi(s),   int w phi ds = 1,

so that the output error of q is exactly e. The default phi = w / int w^2 moves the arm along
the output's own direction. Remark 3 asks for y^d = 0, so q_d = 0 is the default.
"""

from dataclasses import asdict, dataclass, replace
import math
from typing import Callable

from hyperarm_control.law.output import OutputFunctional
from hyperarm_sim.errors import ParameterError, require_positive
from hyperarm_sim.physics.gravity import GRAVITY_MODELS, GravityModel
import numpy as np
from scipy import optimize

PAPER_H_G = complex(0.85, 0.0)
"""The paper's (3.27), h_G = 0.85 + j 0, computed there for I_rho 0.001, EI 1.2, b 0.06."""

MIN_SAMPLES = 64
MAX_SAMPLES = 2 ** 20
RTOL = 1e-11
"""Doubling stops when two trapezoid estimates agree to RTOL (relative) or below ATOL."""
ATOL = 1e-14


@dataclass(frozen=True)
class DescribingFunction:
    """h = h_G1 + j h_G2 of one nonlinearity at one amplitude and frequency."""

    h_G1: float
    h_G2: float
    amplitude: float
    frequency: float
    """omega [rad/s], as given: a memory-less nonlinearity does not depend on it."""
    samples: int
    """Trapezoid nodes over one period at the last estimate."""
    quadrature_error: float
    """|difference| of the last two estimates (samples and samples / 2), max over h_1, h_2."""

    @property
    def value(self) -> complex:
        """Return h_G1 + j h_G2."""
        return complex(self.h_G1, self.h_G2)

    def to_dict(self) -> dict:
        """JSON form."""
        return asdict(self)


def _trapezoid_harmonics(nonlinearity: Callable[[np.ndarray], np.ndarray], amplitude: float,
                         samples: int) -> tuple[float, float]:
    """Return the two first-harmonic integrals of (3.25), (3.26) on ``samples`` nodes."""
    theta = 2.0 * math.pi * np.arange(samples) / samples
    sin, cos = np.sin(theta), np.cos(theta)
    values = np.asarray(nonlinearity(amplitude * sin), dtype=float)
    if values.shape != theta.shape:
        raise ParameterError('nonlinearity', 'must map an array of inputs to an array of the '
                             f'same shape {theta.shape}', values.shape)
    # Periodic trapezoid: (2 pi / M) sum; divided by pi A as (3.25) asks.
    scale = 2.0 / (samples * amplitude)
    return float(scale * (values @ sin)), float(scale * (values @ cos))


def describing_function(nonlinearity: Callable[[np.ndarray], np.ndarray], amplitude: float,
                        frequency: float = 1.0, min_samples: int = MIN_SAMPLES,
                        max_samples: int = MAX_SAMPLES) -> DescribingFunction:
    """
    Return the describing function of a memory-less ``nonlinearity`` at ``amplitude``.

    ``nonlinearity`` maps a numpy array of inputs to the outputs, element by element. The
    sample count doubles from ``min_samples`` until two estimates agree to RTOL, or it reaches
    ``max_samples``; ``quadrature_error`` says how close the last two were either way.
    """
    amplitude = require_positive('amplitude', amplitude)
    frequency = require_positive('frequency', frequency)
    samples = int(min_samples)
    previous = _trapezoid_harmonics(nonlinearity, amplitude, samples)
    while True:
        samples *= 2
        current = _trapezoid_harmonics(nonlinearity, amplitude, samples)
        error = max(abs(a - b) for a, b in zip(current, previous))
        size = max(abs(v) for v in current)
        if error <= ATOL + RTOL * size or samples >= max_samples:
            return DescribingFunction(current[0], current[1], amplitude, frequency, samples,
                                      float(error))
        previous = current


def output_shape(output: OutputFunctional) -> np.ndarray:
    """Return phi = w / int w^2 on the grid: the output's own direction, int w phi = 1."""
    return output.weight / float(output.kernel @ output.weight)


def normalised_shape(output: OutputFunctional, shape: np.ndarray | None) -> np.ndarray:
    """Return ``shape`` scaled to int w phi ds = 1 (default :func:`output_shape`)."""
    if shape is None:
        return output_shape(output)
    shape = np.asarray(shape, dtype=float)
    if shape.shape != output.kernel.shape or not np.all(np.isfinite(shape)):
        raise ParameterError('shape', f'must be {output.kernel.size} finite values, one per '
                             'node', shape.shape)
    projection = float(output.kernel @ shape)
    if abs(projection) <= 1e-12 * float(np.abs(output.kernel) @ np.abs(shape)):
        raise ParameterError('shape', 'must have int w phi ds != 0: a shape the output does '
                             'not see carries no e', projection)
    return shape / projection


def gravity_error_term(gravity: GravityModel, output: OutputFunctional,
                       desired: np.ndarray | None = None,
                       shape: np.ndarray | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """
    Return e -> Delta h*(e) of (3.11) on the grid, for q = q_d + e phi.

    Delta h*(e) = int w (h(q_d + e phi) - h(q_d)) ds with the grid's quadrature (the output's
    kernel), h the model's own per-node load. ``desired`` is q_d (default 0, Remark 3's
    y^d = 0); ``shape`` is phi (default w / int w^2), scaled to int w phi = 1.
    """
    phi = normalised_shape(output, shape)
    q_d = np.zeros_like(phi) if desired is None else np.asarray(desired, dtype=float)
    if q_d.shape != phi.shape:
        raise ParameterError('desired', f'must have one value per node ({phi.size})',
                             q_d.shape)
    h_desired = gravity.load(q_d)

    def delta_h(e: np.ndarray) -> np.ndarray:
        e = np.asarray(e, dtype=float)
        q = q_d + e[..., None] * phi
        # The load acts node by node, so one call on the stacked shapes, with the profile
        # repeated per shape, is the same load evaluated shape by shape.
        stacked = replace(gravity, profile=np.tile(gravity.profile, q.size // phi.size))
        h = stacked.load(q.reshape(-1)).reshape(q.shape)
        return (h - h_desired) @ output.kernel
    return delta_h


def gravity_describing_function(gravity: GravityModel, output: OutputFunctional,
                                amplitude: float, frequency: float = 1.0,
                                desired: np.ndarray | None = None,
                                shape: np.ndarray | None = None) -> DescribingFunction:
    """Return (3.24)-(3.26) for Delta h* of (3.11), e = A sin(omega t), q = q_d + e phi."""
    return describing_function(gravity_error_term(gravity, output, desired, shape), amplitude,
                               frequency)


def small_amplitude_gain(gravity: GravityModel, output: OutputFunctional,
                         desired: np.ndarray | None = None,
                         shape: np.ndarray | None = None) -> float:
    """
    Return lim_{A -> 0} h_G1 = d Delta h* / de at e = 0 = int w h'(q_d) phi ds.

    The linearisation of Delta h* along phi, from the model's own slope dh/dq.
    """
    phi = normalised_shape(output, shape)
    q_d = np.zeros_like(phi) if desired is None else np.asarray(desired, dtype=float)
    return float(output.kernel @ (gravity.slope(q_d) * phi))


def sine_gravity(rho_g: float, output: OutputFunctional) -> GravityModel:
    """Return the 'sine' model h = rho_g (l - s) sin q on the output's grid."""
    grid = output.grid
    return GRAVITY_MODELS['sine'](rho_g, grid.length, grid.s)


def rho_g_for_small_amplitude_gain(target: float, output: OutputFunctional,
                                   desired: np.ndarray | None = None,
                                   shape: np.ndarray | None = None) -> float | None:
    """
    Return the rho g [N/m] whose small-amplitude h_G1 is ``target``, for sine gravity.

    The sine model is linear in rho g, so one evaluation at rho g = 1 scales. None when the
    gain at rho g = 1 is not of the target's sign (no rho g >= 0 reaches it).
    """
    unit = small_amplitude_gain(sine_gravity(1.0, output), output, desired, shape)
    if unit == 0.0 or target / unit < 0.0:
        return None
    return float(target / unit)


@dataclass(frozen=True)
class AmplitudeSearch:
    """The smallest A whose h_G1(A) equals a target, on a scan up to ``max_amplitude``."""

    target: float
    amplitude: float | None
    """None when h_G1(A) never meets the target on the scan."""
    small_amplitude_h_G1: float
    max_amplitude: float
    range_h_G1: tuple[float, float]
    """(min, max) of h_G1 over the scan: the values an amplitude can give."""

    def to_dict(self) -> dict:
        """JSON form."""
        return asdict(self)


def amplitude_for_gain(target: float, gravity: GravityModel, output: OutputFunctional,
                       desired: np.ndarray | None = None, shape: np.ndarray | None = None,
                       max_amplitude: float | None = None, points: int = 160) -> AmplitudeSearch:
    """
    Return the smallest amplitude A with h_G1(A) = ``target``, or None if there is none.

    h_G1(A) is scanned on ``points`` amplitudes up to ``max_amplitude`` (default: 12 rad at
    the node where |phi| is largest, past the third zero of J1, where the sine model's
    h_G1 has shrunk to a few per cent of its small-amplitude value); the first bracket of a
    sign change of h_G1 - target is solved with brentq.
    """
    phi = normalised_shape(output, shape)
    delta_h = gravity_error_term(gravity, output, desired, phi)
    if max_amplitude is None:
        max_amplitude = 12.0 / float(np.max(np.abs(phi)))
    max_amplitude = require_positive('max_amplitude', max_amplitude)

    def gain(amplitude: float) -> float:
        return describing_function(delta_h, amplitude).h_G1

    amplitudes = np.linspace(max_amplitude / points, max_amplitude, points)
    gains = np.array([gain(a) for a in amplitudes])
    small = small_amplitude_gain(gravity, output, desired, phi)
    low = np.concatenate(([0.0], amplitudes))
    values = np.concatenate(([small], gains)) - target
    found = None
    crossings = np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) <= 0.0)[0]
    if crossings.size:
        i = int(crossings[0])

        def excess(a: float) -> float:
            return gain(a) - target
        # (3.25) divides by A: the bracket starts just above 0, where h_G1 is its limit.
        left, right = max(low[i], 1e-9 * max_amplitude), float(low[i + 1])
        if excess(left) == 0.0:
            found = float(left)
        else:
            found = float(optimize.brentq(excess, left, right, xtol=1e-13, rtol=1e-12))
    return AmplitudeSearch(float(target), found, small, float(max_amplitude),
                           (float(min(small, gains.min())), float(max(small, gains.max()))))
