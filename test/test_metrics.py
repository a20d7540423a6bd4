# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Run metrics against series whose answer is known in closed form."""

import math

from hyperarm_control.metrics import settling_time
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
