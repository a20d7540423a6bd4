# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""A gain pair tuned offline over an uncertain arm holds over DDS on a perturbed plant."""

from pathlib import Path

from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.presets import Preset
from hyperarm_control.ros.demo import run_loop
from hyperarm_control.study.tuning import GainBounds, tune
from hyperarm_control.study.uncertainty import build_box, parse_uncertainty
from hyperarm_sim.config.params import section_key
from hyperarm_sim.interface import CONTROLLER_NODE
import numpy as np
import pytest
from ros_harness import new_domain
import yaml

pytestmark = pytest.mark.ros
BOX = ('rho_g=1:3', 'EI=10%', 'b=0.4:0.6')
BOUNDS = GainBounds((5.0, 40.0), (0.5, 10.0))
"""Gains whose first moment from rest, |tau_d - k1 y_d|, stays within the preset's tau_limit."""
DURATION = 10.0


@pytest.fixture(scope='module')
def tuned():
    preset = Preset.load('gravity')
    box = build_box(preset.arm, [parse_uncertainty(spec) for spec in BOX])
    return preset, tune(preset, box, samples=4, seed=0, bounds=BOUNDS)


def test_the_tuned_gains_hold_over_dds_on_the_worst_plant(tuned, tmp_path, monkeypatch):
    preset, result = tuned
    assert result.tuned.worst_spectral_abscissa < result.preset.worst_spectral_abscissa < 0.0
    worst = result.tuned.points[result.tuned.worst_index]
    plant = {name.replace('arm.', 'plant.'): value
             for name, value in result.tuned.box.describe_dotted(worst).items()}
    gains = {'k1': result.k1, 'k2': result.k2}
    assert plant and all(plant[name] != preset.values[name.replace('plant.', 'arm.')]
                         for name in plant)

    document = yaml.safe_load(Path(preset.source).read_text())
    document[section_key(CONTROLLER_NODE)]['ros__parameters'].update(gains)
    params = tmp_path / 'tuned.yaml'
    params.write_text(yaml.safe_dump(document))
    monkeypatch.setenv('ROS_DOMAIN_ID', str(new_domain()))  # run_loop's processes use it
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    seen = run_loop(params, DURATION, True, tmp_path / 'run', sim_overrides=plant)

    # The same loop offline: the law on arm.*, the simulator on the perturbed plant.
    offline = run_closed_loop(Preset.load(str(params), [f'{k}={v!r}' for k, v in
                                                        plant.items()]), DURATION)
    assert offline.plant_spectrum is not None
    assert offline.plant_spectrum.abscissa == pytest.approx(
        result.tuned.worst_spectral_abscissa, rel=1e-6)
    t, e = np.asarray(seen.t), np.asarray(seen.e)
    ticks = np.rint(offline.result.t * 1e3).astype(int)
    common, here, there = np.intersect1d(np.rint(t * 1e3).astype(int), ticks,
                                         return_indices=True)
    # The tracking is every few states, on a keep-last writer: a reader that lags on a busy
    # machine misses some, at the end too. The comparison spans the run to its last second.
    assert common.size > 100 and common[-1] >= 1000 * (DURATION - 1.0)
    np.testing.assert_allclose(e[here], offline.result.e[there], rtol=0, atol=1e-9)

    # And it holds: e settles onto the perturbed plant's rest point, not the law's.
    e_star = offline.predicted_final_e
    start, end = np.abs(e[t < 2.0] - e_star).max(), np.abs(e[t > DURATION - 2.0] - e_star).max()
    assert end < 0.1 * start
    assert abs(e_star - offline.certificate.equilibrium.closed_loop_final_e) > 1e-3
