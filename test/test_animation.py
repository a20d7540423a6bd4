# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The backbone animation: frames at the requested rate, bounded, and the right writer."""

from pathlib import Path
import subprocess

from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import certify
from hyperarm_control.records import animation
from hyperarm_control.records.run_analysis import analyse, ParameterChange, RunRecord
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.kinematics import backbone
import matplotlib.animation
import numpy as np
from PIL import Image
import pytest


@pytest.fixture(scope='module')
def gravity():
    return Preset.load('gravity')


@pytest.fixture(scope='module')
def short_run(gravity):
    """One second of the gravity preset, offline."""
    return run_closed_loop(gravity, 1.0, progress=False).result


def test_a_gif_has_duration_times_fps_frames_of_the_figure_s_size(tmp_path, gravity, short_run):
    path = animation.write_animation(tmp_path / 'arm.gif', gravity, short_run.t, short_run.q,
                                     5.0, e=short_run.e)
    with Image.open(path) as gif:
        assert abs(gif.n_frames - short_run.t[-1] * 5.0) <= 1
        assert gif.size == (5.0 * animation.DPI, 5.6 * animation.DPI)


def test_a_long_run_is_subsampled_to_the_fps_and_past_max_frames_plays_faster():
    t = np.arange(0, 20001) * 1e-3  # 20 s of states at 1 kHz
    times, speed = animation.frame_times(t, 15.0)
    assert speed == 1 and times.size == 301 and np.allclose(np.diff(times), 1 / 15.0)
    long = np.arange(0, 3_600_001) * 1e-3  # an hour
    times, speed = animation.frame_times(long, 20.0)
    # 72 001 frames at 20 fps, 600 at most: every 121st, the fewest skipped that fit
    assert times.size <= animation.MAX_FRAMES and speed == 121
    assert 3600 * 20 // (speed - 1) + 1 > animation.MAX_FRAMES  # one speed less: too many
    assert times[-1] <= long[-1] and long[-1] - times[-1] < speed / 20.0


def test_max_frames_bounds_the_gif(tmp_path, gravity, short_run):
    path = animation.write_animation(tmp_path / 'fast.gif', gravity, short_run.t, short_run.q,
                                     20.0, max_frames=5)
    with Image.open(path) as gif:
        assert gif.n_frames == 5


def test_each_frame_shows_the_state_at_its_time_and_the_q_d_then_in_force(gravity, short_run):
    change = ParameterChange(0.5, '/hyperarm_controller', 'desired.amplitude', 1.0)
    plan = animation.plan_frames(gravity, short_run.t, short_run.q, 10.0, [change])
    assert np.allclose(short_run.t[plan.rows], plan.times)
    x, z = backbone(gravity.model, short_run.q[plan.rows[3]])
    assert np.array_equal(plan.shapes[3][0], x) and np.array_equal(plan.shapes[3][1], z)
    assert list(plan.in_force) == [0] * 5 + [1] * 6
    before, after = (plan.desired[i] for i in (0, 1))
    assert np.allclose(before[0], backbone(gravity.model, gravity.law.q_desired)[0])
    assert not np.allclose(before[0], after[0])


def test_an_mp4_without_ffmpeg_is_a_one_line_error_before_any_work(tmp_path, monkeypatch):
    monkeypatch.setattr(matplotlib.animation.writers, 'is_available', lambda name: False)
    with pytest.raises(ParameterError) as err:
        animation.check_target(tmp_path / 'arm.mp4', 20.0)
    message = str(err.value)
    assert '\n' not in message and message.startswith('--animate: ')
    assert 'ffmpeg' in message and '.gif' in message
    assert not (tmp_path / 'arm.mp4').exists()


@pytest.mark.parametrize('name, fps, match', [('arm.png', 20.0, '--animate: .*gif or an .mp4'),
                                              ('arm', 20.0, 'without suffix'),
                                              ('arm.gif', 0.0, '--fps: '),
                                              ('arm.gif', float('nan'), '--fps')])
def test_a_bad_target_is_refused(tmp_path, name, fps, match):
    with pytest.raises(ParameterError, match=match):
        animation.check_target(tmp_path / name, fps)


def test_animate_run_writes_an_analysed_run(tmp_path, gravity, short_run):
    stamps = np.round(short_run.t * 1e9).astype(np.int64)
    record = RunRecord(dict(gravity.values), stamps, stamps.copy(), stamps.copy(),
                       short_run.q, short_run.q_t)
    path = animation.animate_run(tmp_path / 'run' / 'arm.gif', analyse(record), 5.0, 'test')
    with Image.open(path) as gif:
        assert abs(gif.n_frames - short_run.t[-1] * 5.0) <= 1


def test_animate_run_draws_q_star_only_where_the_run_rests(monkeypatch, gravity, short_run):
    drawn = []
    monkeypatch.setattr(animation, 'write_animation',
                        lambda *args, q_rest, **kwargs: drawn.append(q_rest))
    stamps = np.round(short_run.t * 1e9).astype(np.int64)
    for preset in (gravity, Preset.load('paper_section4')):
        record = RunRecord(dict(preset.values), stamps, stamps.copy(), stamps.copy(),
                           short_run.q, short_run.q_t)
        animation.animate_run(Path('unused.gif'), analyse(record), 5.0)
    stable, unstable = drawn
    assert np.allclose(stable, certify(gravity.model, gravity.law).spectrum.equilibrium)
    assert unstable is None


def test_a_failing_movie_writer_is_one_line_and_leaves_no_partial_file(
        tmp_path, monkeypatch, gravity, short_run):
    target = tmp_path / 'arm.gif'

    def fail(self, filename, **kwargs):
        Path(filename).write_bytes(b'partial')
        raise subprocess.CalledProcessError(
            1, ['/usr/bin/ffmpeg', '-y'], '', 'ffmpeg version 6\nUnknown encoder libx264\n')
    monkeypatch.setattr(matplotlib.animation.FuncAnimation, 'save', fail)
    with pytest.raises(animation.AnimationError) as err:
        animation.write_animation(target, gravity, short_run.t[:50], short_run.q[:50], 5.0)
    assert str(err.value) == f'{target}: ffmpeg failed (exit status 1): Unknown encoder libx264'
    assert not target.exists()
