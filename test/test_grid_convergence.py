# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The simulator's grid study: its Courant rule, its orders and its settling time, checked."""

import math

from hyperarm_control.law.presets import Preset
from hyperarm_control.study import grid_convergence as gc
import numpy as np
import pytest


@pytest.mark.parametrize(('name', 'steps'), [
    ('stable', {51: 1, 101: 1, 201: 2, 401: 4, 801: 8}),
    ('describing_function', {51: 2, 101: 4, 201: 8, 401: 16, 801: 32}),
])
def test_the_courant_rule_keeps_the_presets_dt_and_then_halves_it_with_ds(name, steps):
    preset = Preset.load(name)
    assert {n: gc.steps_per_period(preset, n) for n in steps} == steps
    for nodes in steps:
        grid = gc.refined(preset, nodes)
        assert grid.grid.nodes == nodes
        assert grid.sim.control_period == preset.sim.control_period
        assert grid.stepper.cfl_number <= preset.stepper.cfl_number * (1.0 + 1e-12)
    assert gc.refined(preset, preset.grid.nodes).sim.dt == preset.sim.dt


def test_e_of_the_stable_loop_converges_at_second_order_under_refinement(stable):
    result = gc.study(stable, 'stable', (26, 51, 101), duration=1.0, spectra=False)
    summary = result.summary
    assert [run.t.size for run in result.runs] == [1001] * 3
    np.testing.assert_array_equal(result.runs[0].t, result.runs[-1].t)
    (order,) = summary['orders']
    assert order['e_sup'] == pytest.approx(2.0, abs=0.05)
    for probe in ('0.1', '0.5'):
        assert order['e_at'][probe] == pytest.approx(2.0, abs=0.05)
    # Halving ds quarters e's error against the extrapolated result.
    errors = [g['relative_error']['sup']['e'] for g in summary['grids']]
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.05)
    # The moment's step at t = 0 launches a kinked wave front: the tip converges slower.
    assert order['tip_sup'] < 1.5


def test_the_interpolated_settling_time_of_an_exponential_is_its_band_crossing():
    t = np.linspace(0.0, 10.0, 1001)
    e = np.exp(-t)
    final = math.exp(-10.0)
    exact = -math.log(final + gc.BAND * (1.0 - final))
    assert gc.settling_time(t, e) == pytest.approx(exact, abs=1e-4)
    assert gc.settling_time(t, np.full_like(t, 0.3)) == 0.0


def test_observed_order_of_a_second_order_sequence():
    h = np.array([0.4, 0.2, 0.1])
    assert gc.observed_order(*(1.0 + 3.0 * h**2)) == pytest.approx(2.0, abs=1e-12)
    assert math.isnan(gc.observed_order(1.0, 1.0, 1.0))
