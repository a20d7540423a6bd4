# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Run metrics against series whose answer is known in closed form."""

import math

from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.metrics import settling_time
from hyperarm_control.records.run_analysis import fitted_decay_rate, overshoot_percent
import numpy as np
import pytest


def test_settling_time_of_a_first_order_decay():
    t = np.linspace(0.0, 20.0, 200_001)
    e = 0.3 + 2.0 * np.exp(-0.5 * t)
    # |e - e(20)| = 2 (exp(-t/2) - exp(-10)) drops below 2 % of its start at t = 2 ln 50
    expected = -2.0 * math.log(0.02 + (1 - 0.02) * math.exp(-10.0))
    assert settling_time(t, e) == pytest.approx(expected, abs=1e-3)


def test_settling_time_of_a_series_at_rest_is_zero():
    assert settling_time(np.arange(5.0), np.full(5, 1.5)) == 0.0
    assert math.isnan(settling_time(np.array([0.0]), np.array([1.0])))


def test_the_fitted_decay_rate_of_a_pure_exponential_is_exact():
    t = np.linspace(0.0, 10.0, 5001)
    e = 0.4 + 2.0 * np.exp(-0.7 * t) * np.cos(3.0 * t)
    assert fitted_decay_rate(t, e) == pytest.approx(0.7, rel=0.02)
    assert math.isnan(fitted_decay_rate(t, np.full_like(t, 0.3)))


def test_the_fitted_decay_rate_of_the_stable_preset_matches_its_certificate(stable):
    run = run_closed_loop(stable, 10.0, progress=False)
    fitted = fitted_decay_rate(run.result.t, run.result.e)
    assert fitted == pytest.approx(run.certificate.error.rate, rel=0.05)


def test_overshoot_is_measured_past_the_final_value():
    assert overshoot_percent(np.array([1.0, -0.5, 0.1, 0.0])) == pytest.approx(50.0)
    assert overshoot_percent(np.array([1.0, 0.5, 0.0])) == 0.0
