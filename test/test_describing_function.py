# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The describing functions (3.24)-(3.26) against their closed forms."""

import math

from hyperarm_control.law.presets import Preset
from hyperarm_control.study import describing_function as df
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.gravity import GRAVITY_MODELS
import numpy as np
import pytest
from scipy import special


@pytest.fixture(scope='module')
def remark3() -> Preset:
    """Load Remark 3's constants."""
    return Preset.load('describing_function')


def saturation_gain(amplitude: float, limit: float) -> float:
    """Return the textbook describing function of a unit-slope saturation at +-limit."""
    if amplitude <= limit:
        return 1.0
    ratio = limit / amplitude
    return 2.0 / math.pi * (math.asin(ratio) + ratio * math.sqrt(1.0 - ratio**2))


def bessel_gain(output, rho_g: float, amplitude: float, desired=None) -> float:
    """
    Return h_G1 of sine gravity from its closed form, node by node, with the same kernel.

    sin(q_d + x) - sin q_d = cos q_d sin x + sin q_d (cos x - 1); only cos q_d sin x has a
    first sine harmonic: (1 / (pi A)) int sin(a sin t) sin t dt = 2 J1(a) / A, a = A phi.
    """
    grid = output.grid
    phi = output.weight / float(output.kernel @ output.weight)
    q_d = np.zeros(grid.nodes) if desired is None else desired
    profile = rho_g * (grid.length - grid.s)
    return float(output.kernel @ (profile * np.cos(q_d) * 2.0 * special.j1(amplitude * phi)
                                  / amplitude))


@pytest.mark.parametrize('gain', [-2.5, 0.3, 1.0, 7.0])
@pytest.mark.parametrize('amplitude', [1e-3, 0.7, 40.0])
def test_linear_gain_is_its_own_describing_function(gain, amplitude):
    result = df.describing_function(lambda x: gain * x, amplitude, frequency=3.0)
    assert result.h_G1 == pytest.approx(gain, rel=1e-13)
    assert abs(result.h_G2) < 1e-13 * abs(gain)
    assert result.frequency == 3.0 and result.amplitude == amplitude


@pytest.mark.parametrize('amplitude', [0.2, 0.5, 0.999, 1.0, 1.001, 1.5, 3.0, 25.0])
def test_saturation_matches_its_closed_form(amplitude):
    result = df.describing_function(lambda x: np.clip(x, -1.0, 1.0), amplitude)
    assert result.h_G1 == pytest.approx(saturation_gain(amplitude, 1.0), abs=1e-9)
    assert abs(result.h_G2) < 1e-12
    assert result.quadrature_error < 1e-9


def relay_step_gain(amplitude: float, threshold: float) -> float:
    """Return h_1 of f = 1 for x > d: (1 / pi A) int_{sin t > d/A} sin t dt."""
    return 2.0 * math.sqrt(1.0 - (threshold / amplitude) ** 2) / (math.pi * amplitude)


def test_any_single_valued_nonlinearity_has_no_quadrature_part():
    # h_2 = (1 / pi A^2) int dF(A sin t)/dt dt = 0, even for f neither odd nor smooth;
    # h_1 of exp is 2 I1(A) / A, of |x| is 0 (|sin| sin is odd), of the step the relay's.
    amplitude = 1.7
    result = df.describing_function(lambda x: np.exp(x) + np.abs(x) + (x > 0.3), amplitude)
    assert abs(result.h_G2) < 1e-6
    expected = 2.0 * special.iv(1, amplitude) / amplitude + relay_step_gain(amplitude, 0.3)
    assert result.h_G1 == pytest.approx(expected, abs=1e-6)


def test_a_step_has_the_relay_closed_form():
    # a jump in the integrand: the trapezoid rule is first order there, and says so
    d, amplitude = 0.3, 1.7
    result = df.describing_function(lambda x: (x > d).astype(float), amplitude)
    assert result.h_G1 == pytest.approx(relay_step_gain(amplitude, d),
                                        abs=max(1e-6, 10 * result.quadrature_error))


@pytest.mark.parametrize('rho_g', [0.5, 2.0, 9.81])
@pytest.mark.parametrize('amplitude', [1e-4, 0.3, 1.0, 1.9, 3.0, 6.0])
def test_gravity_matches_the_bessel_closed_form(remark3, rho_g, amplitude):
    output = remark3.output
    gravity = df.sine_gravity(rho_g, output)
    result = df.gravity_describing_function(gravity, output, amplitude, frequency=0.1)
    assert result.h_G1 == pytest.approx(bessel_gain(output, rho_g, amplitude), rel=1e-11,
                                        abs=1e-13)
    assert abs(result.h_G2) < 1e-12 * rho_g


def test_gravity_about_the_desired_shape_matches_its_closed_form(remark3):
    output, q_d = remark3.output, remark3.law.q_desired
    gravity = df.sine_gravity(3.0, output)
    for amplitude in (0.2, 1.3):
        result = df.gravity_describing_function(gravity, output, amplitude, desired=q_d)
        assert result.h_G1 == pytest.approx(bessel_gain(output, 3.0, amplitude, q_d),
                                            rel=1e-11)


def test_frequency_does_not_enter(remark3):
    gravity = df.sine_gravity(2.0, remark3.output)
    slow = df.gravity_describing_function(gravity, remark3.output, 0.8, frequency=0.01)
    fast = df.gravity_describing_function(gravity, remark3.output, 0.8, frequency=1e4)
    assert slow.h_G1 == fast.h_G1 and slow.h_G2 == fast.h_G2


def test_no_gravity_gives_zero(remark3):
    gravity = remark3.model.gravity
    assert gravity.name == 'none'
    result = df.gravity_describing_function(gravity, remark3.output, 0.6)
    assert result.h_G1 == 0.0 and result.h_G2 == 0.0


def test_small_amplitude_limit_is_the_continuous_integral(remark3):
    # h_G1(A -> 0) = rho_g int w^2 (l - s) ds / int w^2 ds = rho_g (1/2 - 2/pi^2) for l = 1
    output = remark3.output
    gravity = df.sine_gravity(1.0, output)
    small = df.small_amplitude_gain(gravity, output)
    assert small == pytest.approx(0.5 - 2.0 / math.pi**2, rel=1e-3)  # the grid's O(ds^2)
    tiny = df.gravity_describing_function(gravity, output, 1e-5).h_G1
    assert tiny == pytest.approx(small, rel=1e-9)


def test_rho_g_for_the_papers_value(remark3):
    output = remark3.output
    rho_g = df.rho_g_for_small_amplitude_gain(0.85, output)
    small = df.small_amplitude_gain(df.sine_gravity(rho_g, output), output)
    assert small == pytest.approx(0.85, rel=1e-12)
    assert df.rho_g_for_small_amplitude_gain(-0.85, output) is None


def test_amplitude_for_gain_solves_the_closed_form(remark3):
    output = remark3.output
    gravity = df.sine_gravity(5.0, output)
    search = df.amplitude_for_gain(0.85, gravity, output)
    assert search.amplitude is not None
    assert bessel_gain(output, 5.0, search.amplitude) == pytest.approx(0.85, abs=1e-9)
    # the smallest one: h_G1 stays above 0.85 below it
    below = np.linspace(1e-3, search.amplitude * (1 - 1e-6), 50)
    assert all(bessel_gain(output, 5.0, a) > 0.85 for a in below)


def test_amplitude_for_gain_is_none_out_of_range(remark3):
    output = remark3.output
    gravity = df.sine_gravity(1.0, output)  # small-amplitude h_G1 0.297 < 0.85
    search = df.amplitude_for_gain(0.85, gravity, output)
    assert search.amplitude is None
    assert search.range_h_G1[1] == pytest.approx(bessel_gain(output, 1.0, 1e-6), rel=1e-6)


def test_a_given_shape_is_normalised_and_a_blind_one_is_refused(remark3):
    output = remark3.output
    gravity = df.sine_gravity(2.0, output)
    uniform = np.ones(output.grid.nodes)
    scaled = df.gravity_describing_function(gravity, output, 0.5, shape=7.0 * uniform)
    plain = df.gravity_describing_function(gravity, output, 0.5, shape=uniform)
    assert scaled.h_G1 == pytest.approx(plain.h_G1, rel=1e-13)
    # phi = 1 / int w: the closed form with that shape
    phi = uniform / float(output.kernel @ uniform)
    profile = 2.0 * (1.0 - output.grid.s)
    expected = float(output.kernel @ (profile * 2.0 * special.j1(0.5 * phi) / 0.5))
    assert plain.h_G1 == pytest.approx(expected, rel=1e-11)
    blind = np.cos(np.pi * output.grid.s)
    blind -= (output.kernel @ blind) / (output.kernel @ output.weight) * output.weight
    with pytest.raises(ParameterError, match='shape'):
        df.gravity_describing_function(gravity, output, 0.5, shape=blind)


def test_gravity_uses_the_models_own_load(remark3):
    # the same model the simulator builds, not a re-derivation
    output = remark3.output
    model = GRAVITY_MODELS['sine'](2.0, output.grid.length, output.grid.s)
    delta_h = df.gravity_error_term(model, output)
    phi = df.output_shape(output)
    e = np.array([0.1, -0.4])
    expected = [output.kernel @ model.load(x * phi) for x in e]
    np.testing.assert_allclose(delta_h(e), expected, rtol=1e-14)


@pytest.mark.parametrize('amplitude', [0.0, -1.0, math.inf])
def test_bad_amplitude_is_refused(amplitude):
    with pytest.raises(ParameterError, match='amplitude'):
        df.describing_function(lambda x: x, amplitude)
