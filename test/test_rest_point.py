# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Where a run rests: q* and e* only for a stable loop that can hold them, on the run's arm."""

from dataclasses import replace
import math

from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import certify, closed_loop_spectrum, rest_point
from hyperarm_control.records.rest_point import run_rest_point
from hyperarm_control.records.run_analysis import ParameterChange
import numpy as np
import pytest


def certified(*overrides: str):
    preset = Preset.load(overrides[0], list(overrides[1:]))
    return preset, certify(preset.model, preset.law)


def test_a_stable_loop_rests_at_the_certificate_s_rest_point():
    preset, certificate = certified('gravity')
    rest = run_rest_point(preset, certificate, ())
    assert np.array_equal(rest.q, certificate.spectrum.equilibrium)
    assert rest.e == pytest.approx(certificate.equilibrium.closed_loop_final_e)
    assert rest.tau == certificate.spectrum.equilibrium_tau and not rest.of_plant


def test_an_unstable_loop_rests_nowhere():
    preset, certificate = certified('paper_section4')
    assert not certificate.stable and math.isfinite(certificate.equilibrium.closed_loop_final_e)
    assert run_rest_point(preset, certificate, ()) is None


def test_a_rest_point_the_actuator_limit_cannot_hold_is_none():
    preset, certificate = certified('stable', 'tau_limit=4')
    assert certificate.stable and abs(certificate.spectrum.equilibrium_tau) >= 4.0
    assert run_rest_point(preset, certificate, ()) is None
    preset, certificate = certified('stable', 'tau_limit=4.2')
    assert run_rest_point(preset, certificate, ()) is not None


def test_no_rest_point_found_is_none_not_q_d():
    preset, certificate = certified('gravity')
    lost = replace(certificate, equilibrium=replace(certificate.equilibrium,
                                                    closed_loop_final_e=math.nan))
    assert run_rest_point(preset, lost, ()) is None


def test_a_live_change_of_the_law_moves_the_rest_point_away():
    preset, certificate = certified('gravity')
    gain = ParameterChange(1.0, '/hyperarm_controller', 'k1', 30.0)
    other = ParameterChange(1.0, '/hyperarm_sim', 'safe_moment', 0.0)
    assert run_rest_point(preset, certificate, [gain]) is None
    assert run_rest_point(preset, certificate, [other]) is not None


def test_with_plant_overrides_the_rest_point_is_the_plant_s():
    preset, certificate = certified('gravity', 'plant.elastic=4.5',
                                    'plant.bending_stiffness=1.35')
    rest = run_rest_point(preset, certificate, ())
    q_plant = rest_point(preset.plant_model, preset.law)
    assert rest.of_plant and np.allclose(rest.q, q_plant)
    assert not np.allclose(rest.q, certificate.spectrum.equilibrium)
    assert rest.e == pytest.approx(float(preset.law.error(q_plant)))
    assert rest.tau == closed_loop_spectrum(preset.plant_model, preset.law).equilibrium_tau
