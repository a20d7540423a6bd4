# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The certificate with gravity on, against a model built from the PDE, not from the grid.

The reference is written from (2.1)-(2.3) and the law (3.3) with the paper's continuous
constants (w = sin(k s), w_s(0) = k, k = pi / 2l) and shares no code with hyperarm's
finite-difference model:

- the closed-loop rest shape q* from ``scipy.integrate.solve_bvp``: EI q'' + c q - h(q) = 0,
  q'(0) = 0, EI q'(l) = tau, with the tip moment tau an unknown parameter tied to the law
  at rest, tau = tau_d - EI k (q(0) - q_d(0)) - k1 e. The integral e = int w (q - q_d) ds
  is a third state E' = w (q - q_d), E(0) = 0, e = E(l), so the collocation integrates it
  at the solver's own accuracy;
- the loop linearised about q*, I_rho phi_tt = EI phi_ss - b phi_t + (c - h'(q*)) phi,
  by Chebyshev collocation as a descriptor pencil A x = mu B x in x = (phi, phi_t): the
  phi_t rows at s = 0 and s = l are replaced by phi'(0) = 0 and the linearised law
  EI phi'(l) + EI k phi(0) + k1 int w phi + k2 int w phi_t = 0 (zero rows of B, so those
  rows give infinite eigenvalues, dropped). int w . is Clenshaw-Curtis quadrature.

The certificate's grid constants lambda_h, w_s(0)_h, its trapezoid output and its ghost
nodes all differ from these at O(ds^2), so every comparison checks second-order convergence
on 51, 101 and 201 nodes and that Richardson extrapolation of the grid values lands on the
reference: a difference that is not discretisation error would show in either.
"""

from functools import lru_cache
import math

from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import closed_loop_spectrum
import numpy as np
import pytest
from scipy import integrate, linalg, optimize

GRAVITY = (0.5, 1.0, 2.0)
"""rho g [N/m] of the sine model; q* reaches 1.73, 1.62 and 1.42 rad at the base."""
NODES = (51, 101, 201)
"""Each grid halves ds; 51 and 101 nodes are subsets of the 201."""
CHEB_POINTS = 48
"""Chebyshev degree of the reference; its low modes agree with degree 64 to ~1e-10."""
RESOLVED = 30.0
"""|mu| [1/s] below which the reference's modes are resolved; Chebyshev's O(N^4) outliers
(a real mode near -5e6 and a pair near +0.05 + 674j at N = 48) lie far above it."""
LOW_MODES = 6
"""Upper-half-plane eigenvalues compared: the e-pole and five zero-dynamics modes."""
ORDER_BAND = (3.9, 4.1)
"""Error ratio per halving of ds for a second-order method (measured 3.996-4.000)."""


def chebyshev(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Return Trefethen's differentiation matrix and the points x_j = cos(pi j / n)."""
    x = np.cos(np.pi * np.arange(n + 1) / n)
    c = np.ones(n + 1)
    c[[0, -1]] = 2.0
    c *= (-1.0) ** np.arange(n + 1)
    dx = x[:, None] - x[None, :] + np.eye(n + 1)
    d = np.outer(c, 1.0 / c) / dx
    d -= np.diag(d.sum(axis=1))
    return d, x


def clenshaw_curtis(n: int) -> np.ndarray:
    """Return the Clenshaw-Curtis weights on [-1, 1] at the points of :func:`chebyshev`."""
    if n % 2:
        raise ValueError('use an even Chebyshev degree')
    theta = np.pi * np.arange(1, n) / n
    v = np.ones(n - 1) - np.cos(n * theta) / (n * n - 1.0)
    for j in range(1, n // 2):
        v -= 2.0 * np.cos(2.0 * j * theta) / (4.0 * j * j - 1.0)
    ends = np.array([1.0 / (n * n - 1.0)])
    return np.concatenate([ends, 2.0 * v / n, ends])


def gravity_preset(rho_g: float, nodes: int = 101) -> Preset:
    """Return the stable preset with the sine gravity model (rho_g = 0: gravity off)."""
    changes = {'grid.nodes': nodes}
    if rho_g > 0.0:
        changes |= {'arm.gravity_model': 'sine', 'arm.rho_g': rho_g}
    return Preset.load('stable').replace(**changes)


def physical_constants(preset: Preset) -> dict:
    """Return the PDE's and the law's constants, read from the values, not the grid."""
    arm, gains, desired = preset.arm, preset.gains, preset.desired
    return {'length': arm.length, 'inertia': arm.inertia_density,
            'ei': arm.bending_stiffness, 'b': arm.damping, 'c': arm.elastic,
            'rho_g': arm.rho_g if arm.gravity_model == 'sine' else 0.0,
            'k1': gains.k1, 'k2': gains.k2, 'tau_d': gains.tau_d,
            'amplitude': desired.amplitude, 'kd': desired.wavenumber,
            'k': math.pi / (2.0 * arm.length)}


@lru_cache(maxsize=None)
def continuous_equilibrium(rho_g: float):
    """Solve the closed loop's rest shape; return the solution (``p[0]`` is tau*)."""
    p = physical_constants(gravity_preset(rho_g))
    length, ei, c, k = p['length'], p['ei'], p['c'], p['k']

    def q_d(s):
        return p['amplitude'] * np.cos(p['kd'] * s)

    def ode(s, y, tau):
        gravity = p['rho_g'] * (length - s) * np.sin(y[0])
        return np.vstack([y[1], (gravity - c * y[0]) / ei, np.sin(k * s) * (y[0] - q_d(s))])

    def boundary(ya, yb, tau):
        law = p['tau_d'] - ei * k * (ya[0] - q_d(0.0)) - p['k1'] * yb[2]
        return np.array([ya[1], ya[2], ei * yb[1] - tau[0], tau[0] - law])

    s = np.linspace(0.0, length, 41)
    guess = np.vstack([q_d(s), -p['amplitude'] * p['kd'] * np.sin(p['kd'] * s), 0.0 * s])
    tip = ei * guess[1, -1]
    solution = integrate.solve_bvp(ode, boundary, s, guess, p=[tip], tol=1e-10,
                                   bc_tol=1e-12, max_nodes=100000)
    assert solution.success, solution.message
    return solution


def chebyshev_spectrum(rho_g: float, at_rest: bool = True, n: int = CHEB_POINTS
                       ) -> np.ndarray:
    """Return the finite eigenvalues of the loop linearised at q* (or at q = 0)."""
    p = physical_constants(gravity_preset(rho_g))
    length, ei, k = p['length'], p['ei'], p['k']
    d, x = chebyshev(n)
    s = 0.5 * length * (1.0 - x)  # index 0 is the base, index n the tip
    deriv = -2.0 / length * d
    q_lin = continuous_equilibrium(rho_g).sol(s)[0] if at_rest else np.zeros(n + 1)
    gravity_slope = p['rho_g'] * (length - s) * np.cos(q_lin)
    w_quad = 0.5 * length * clenshaw_curtis(n) * np.sin(k * s)
    eye, zero = np.eye(n + 1), np.zeros((n + 1, n + 1))
    stiffness = ei * deriv @ deriv + np.diag(p['c'] - gravity_slope)
    a = np.block([[zero, eye], [stiffness, -p['b'] * eye]])
    b = np.block([[eye, zero], [zero, p['inertia'] * eye]])
    base, tip = n + 1, 2 * n + 1
    a[[base, tip]] = b[[base, tip]] = 0.0
    a[base, :n + 1] = deriv[0]
    a[tip, :n + 1] = ei * deriv[n] + p['k1'] * w_quad
    a[tip, 0] += ei * k
    a[tip, n + 1:] = p['k2'] * w_quad
    mu = linalg.eigvals(a, b)
    return mu[np.isfinite(mu)]


def low_modes(mu: np.ndarray) -> np.ndarray:
    """Return the LOW_MODES resolved eigenvalues with Im >= 0, by increasing Im."""
    upper = mu[(mu.imag >= 0.0) & (np.abs(mu) < RESOLVED)]
    return upper[np.argsort(upper.imag)][:LOW_MODES]


def matched(reference: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """Return the eigenvalues of ``mu`` paired one to one with ``reference``, nearest first."""
    rows, cols = optimize.linear_sum_assignment(np.abs(reference[:, None] - mu[None, :]))
    return mu[cols[np.argsort(rows)]]


def resolved_abscissa(mu: np.ndarray) -> float:
    """Return the largest real part among the resolved eigenvalues."""
    return float(np.max(mu[np.abs(mu) < RESOLVED].real))


@lru_cache(maxsize=None)
def certificate(rho_g: float, nodes: int):
    """Return the preset and the certificate's spectrum on ``nodes`` nodes."""
    preset = gravity_preset(rho_g, nodes)
    return preset, closed_loop_spectrum(preset.model, preset.law)


def assert_second_order(errors: np.ndarray) -> None:
    """Assert errors (rows: the NODES) fall by ORDER_BAND per halving of ds."""
    ratios = errors[:-1] / errors[1:]
    assert np.all((ratios > ORDER_BAND[0]) & (ratios < ORDER_BAND[1])), ratios


def test_clenshaw_curtis_integrates_the_output_weight_exactly():
    p = physical_constants(gravity_preset(0.0))
    k, kd, length = p['k'], p['kd'], p['length']
    s = 0.5 * length * (1.0 - chebyshev(CHEB_POINTS)[1])
    integrand = np.sin(k * s) * np.cos(kd * s)
    quadrature = 0.5 * length * clenshaw_curtis(CHEB_POINTS) @ integrand
    exact = 0.5 * ((1.0 - math.cos((k + kd) * length)) / (k + kd)
                   + (1.0 - math.cos((k - kd) * length)) / (k - kd))
    assert quadrature == pytest.approx(exact, abs=1e-14)


def test_bvp_equilibrium_matches_the_closed_form_without_gravity():
    # c = kd^2 EI: q* = a cos(kd s), and the tip condition is linear in a
    p = physical_constants(gravity_preset(0.0))
    ei, k, kd, length, amp = p['ei'], p['k'], p['kd'], p['length'], p['amplitude']
    assert p['c'] == pytest.approx(kd**2 * ei)
    overlap = integrate.quad(lambda s: math.sin(k * s) * math.cos(kd * s), 0.0, length)[0]
    stiffness = ei * k + p['k1'] * overlap
    a = (p['tau_d'] + stiffness * amp) / (stiffness - ei * kd * math.sin(kd * length))
    solution = continuous_equilibrium(0.0)
    s = np.linspace(0.0, length, 201)
    np.testing.assert_allclose(solution.sol(s)[0], a * np.cos(kd * s), atol=1e-10)
    assert solution.p[0] == pytest.approx(-ei * a * kd * math.sin(kd * length), abs=1e-10)


@pytest.mark.parametrize('rho_g', (0.0,) + GRAVITY)
def test_equilibrium_converges_to_the_bvp_at_second_order(rho_g):
    solution = continuous_equilibrium(rho_g)
    shapes, errors = [], []
    for nodes in NODES:
        preset, spectrum = certificate(rho_g, nodes)
        exact = solution.sol(preset.grid.s)
        q_star = spectrum.equilibrium
        shapes.append(q_star)
        errors.append([np.max(np.abs(q_star - exact[0])),
                       abs(spectrum.equilibrium_tau - solution.p[0]),
                       abs(preset.law.error(q_star) - exact[2, -1])])
    errors = np.array(errors)
    assert errors[1, 0] < 1e-4  # 2.0e-5 to 5.2e-5 rad at 101 nodes
    assert_second_order(errors)
    # Richardson on the shared nodes removes the ds^2 term: what is left is O(ds^4)
    extrapolated = (4.0 * shapes[2][::2] - shapes[1]) / 3.0
    exact = solution.sol(certificate(rho_g, NODES[1])[0].grid.s)[0]
    assert np.max(np.abs(extrapolated - exact)) < 0.01 * errors[2, 0]


def test_chebyshev_reference_is_converged():
    for rho_g in GRAVITY:
        reference = low_modes(chebyshev_spectrum(rho_g))
        finer = matched(reference, chebyshev_spectrum(rho_g, n=64))
        assert np.max(np.abs(finer - reference)) < 1e-8


@pytest.mark.parametrize('rho_g', (0.0,) + GRAVITY)
def test_low_spectrum_converges_to_the_continuous_one_at_second_order(rho_g):
    reference = low_modes(chebyshev_spectrum(rho_g))
    assert reference.size == LOW_MODES
    modes = np.array([matched(reference, certificate(rho_g, nodes)[1].eigenvalues)
                      for nodes in NODES])
    errors = np.abs(modes - reference)
    # 101 nodes: 1e-5 for the e-pole to 2.0e-2 for the mode at 19j: |mu| (|mu| ds)^2 growth
    assert np.all(errors[1] < 2e-4 * (1.0 + np.abs(reference)) ** 2)
    assert_second_order(errors)
    extrapolated = (4.0 * modes[2] - modes[1]) / 3.0
    assert np.all(np.abs(extrapolated - reference) < 0.01 * errors[2])


@pytest.mark.parametrize('rho_g', (0.0,) + GRAVITY)
def test_spectral_abscissa_matches_the_continuous_loop(rho_g):
    # the certificate's abscissa is over all 202 modes, the reference's over resolved ones:
    # equal means no unresolved grid mode is the rightmost
    reference = resolved_abscissa(chebyshev_spectrum(rho_g))
    assert certificate(rho_g, 101)[1].abscissa == pytest.approx(reference, rel=1e-4)


def test_linearising_at_zero_instead_of_the_equilibrium_changes_the_spectrum():
    rho_g = 2.0
    preset, spectrum = certificate(rho_g, 101)
    reference = low_modes(chebyshev_spectrum(rho_g))
    at_zero = low_modes(chebyshev_spectrum(rho_g, at_rest=False))
    grid_at_zero = np.linalg.eigvals(preset.model.closed_loop_matrix(
        preset.law.feedback, np.zeros(preset.grid.nodes)))
    grid_error = np.abs(matched(reference, spectrum.eigenvalues) - reference)
    # both models agree at q = 0 too: the shift is the linearisation point's, not the grid's
    zero_error = np.abs(matched(at_zero, grid_at_zero) - at_zero)
    assert np.all(zero_error < 2.0 * grid_error + 1e-6)
    shift = np.abs(matched(reference, at_zero) - reference)
    assert shift[0] > 1000.0 * grid_error[0]  # first zero-dynamics mode: 0.29 vs 1.8e-4
    abscissa_at_zero = float(np.max(grid_at_zero.real))
    assert abscissa_at_zero - spectrum.abscissa > 100.0 * abs(
        spectrum.abscissa - resolved_abscissa(chebyshev_spectrum(rho_g)))


def test_sine_model_at_zero_gravity_rests_where_gravity_off_does():
    preset = Preset.load('stable').replace(**{'arm.gravity_model': 'sine', 'arm.rho_g': 0.0})
    spectrum = closed_loop_spectrum(preset.model, preset.law)
    exact = continuous_equilibrium(0.0).sol(preset.grid.s)[0]
    assert np.max(np.abs(spectrum.equilibrium - exact)) < 1e-4
