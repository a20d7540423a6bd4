# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""What each figure shows a reader, read back from its artists: bands, limits, scales, axes."""

from dataclasses import replace
import io
import re

from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.lyapunov import error_acceleration, lyapunov
from hyperarm_control.law.metrics import settling_time, unsettled
from hyperarm_control.law.presets import Preset
from hyperarm_control.records import figures
from hyperarm_control.records.analyze import backbone_snapshots
from hyperarm_control.records.rest_point import run_rest_point
from hyperarm_control.study import nyquist as ny
from hyperarm_control.study.gain_map import gain_map
from hyperarm_control.study.gain_map_figure import gain_map_figure
from hyperarm_control.study.nyquist_figures import polar_figure
from hyperarm_sim.physics.kinematics import backbone
import numpy as np
import pytest

REMARK2_COLOUR = 'tab:orange'


@pytest.fixture(scope='module')
def gravity_run():
    """Run the gravity preset offline for 4 s, past its settling."""
    return run_closed_loop(Preset.load('gravity'), 4.0, progress=False)


def labelled(ax, text: str) -> list:
    """Return the artists of ``ax`` whose label contains ``text``."""
    return [a for a in ax.get_children() if text in str(a.get_label())]


def figure_text(fig) -> str:
    return '\n'.join(t.get_text() for t in fig.texts)


def shapes_axes(fig):
    """Return the state surface's 2-D panel of shapes."""
    return next(ax for ax in fig.axes if ax.get_title().startswith('first and last shape'))


def test_error_figure_draws_the_2_percent_band_and_the_printed_settling_time(gravity_run):
    r = gravity_run.result
    predicted = gravity_run.certificate.equilibrium.closed_loop_final_e
    fig = figures.error_figure(r.t, r.e, predicted, 'e(t)',
                               caption=figures.run_caption(gravity_run.preset))
    whole, close = fig.axes
    final, half = r.e[-1], 0.02 * np.abs(r.e - r.e[-1]).max()
    for ax in (whole, close):
        band, = labelled(ax, '2 % band')
        assert band.get_y() == pytest.approx(final - half)
        assert band.get_y() + band.get_height() == pytest.approx(final + half)
        marker, = labelled(ax, 'settling time (2 %)')
        assert np.allclose(marker.get_xdata(), settling_time(r.t, r.e))
    low, high = close.get_ylim()
    assert low < final - half and final + half < high  # the close-up shows the whole band
    assert 'gravity: k1 18, k2 2' in figure_text(fig)


@pytest.mark.parametrize('rate, settles', [(1e3, 2.994), (1e2, 3.0)])
def test_a_diverging_e_sampled_at_1_khz_or_100_hz_gets_no_settling_band_or_time(rate, settles):
    t = np.arange(0.0, 3.0 + 0.5 / rate, 1.0 / rate)
    e = np.exp(3.0 * t)
    # The band about the last sample: at 1 kHz the rule has e^(3t) settle before the end.
    assert settling_time(t, e) == pytest.approx(settles)
    fig = figures.error_figure(t, e, 1.107)
    for ax in fig.axes:
        assert not labelled(ax, '2 % band') and not labelled(ax, 'settling time')
    assert fig.axes[1].get_title() == 'not settled: e grows: its largest swing is in the ' \
        'last 10% of the run'


def test_an_e_that_keeps_swinging_or_is_not_finite_has_not_settled():
    t = np.arange(0.0, 10.0005, 1e-3)
    assert 'leaves its 2 % band' in unsettled(t, np.exp(-0.05 * t) * np.sin(6.0 * t))
    assert unsettled(t, np.where(t < 9.0, np.exp(-t), np.nan)) == 'e is not finite'
    # Decaying with a late, small ripple: settled, as the band says.
    assert unsettled(t, np.exp(-2.0 * t) * np.cos(5.0 * t)) == ''


def test_moment_figure_marks_the_limit_and_explains_the_moment_at_t_0(gravity_run):
    preset, r = gravity_run.preset, gravity_run.result
    limit = preset.gains.tau_limit
    # As a bag holds it: the safe moment sent with the initial state, then the law's answers.
    t = np.concatenate([[0.0], r.t + preset.sim.dt])
    tau = np.concatenate([[preset.values['safe_moment']], r.tau])
    initial = preset.initial_state()
    fig = figures.moment_figure(t, tau, preset=preset, first_state=(initial.q, initial.v),
                                tau_rest=gravity_run.certificate.spectrum.equilibrium_tau)
    ax = fig.axes[0]
    levels = {float(line.get_ydata()[0]) for line in ax.get_lines()
              if line.get_linestyle() == '--'}
    assert levels == {limit, -limit}
    answer = preset.law(preset.initial_state().q, preset.initial_state().v)
    assert answer == pytest.approx(r.tau[0]) == pytest.approx(11.55, abs=0.01)
    law, = labelled(ax, 'the law at t = 0')
    assert law.get_ydata()[0] == pytest.approx(answer)
    safe, = labelled(ax, 'safe moment')
    assert safe.get_ydata()[0] == preset.values['safe_moment']
    data, = labelled(ax, 'tau(t), applied')
    assert np.array_equal(data.get_ydata(), tau)  # nothing cut
    assert ax.get_ylim()[1] > tau.max()
    text = figure_text(fig)
    assert f'= {answer:.4g} N m' in text and 'clipped' not in text
    tau_star = gravity_run.certificate.spectrum.equilibrium_tau
    assert f'settles to tau* = {tau_star:+.4g} N m' in text and 'decays' not in text


def test_a_saturated_first_moment_is_shown_clipped_and_its_terms_sum_to_the_unclipped():
    preset = Preset.load('stable', ['tau_limit=5', 'safe_moment=-7'])
    initial = preset.initial_state()
    unclipped = preset.law.feedback.unclipped(initial.q, initial.v)
    assert unclipped > 5.0
    # As a bag starting at t = 2 s holds it: the safe moment, limited, then the law's answers.
    t = np.array([2.0, 2.001, 2.002])
    tau = np.array([-5.0, 5.0, 5.0])
    fig = figures.moment_figure(t, tau, preset=preset, first_state=(initial.q, initial.v),
                                tau_rest=None)
    text = ' '.join(figure_text(fig).split())
    terms = [float(x) for x in re.findall(r'\(([+-][0-9.e+-]+)\)', text.split('answers')[1]
                                          .split('=')[0])]
    assert sum(terms) == pytest.approx(unclipped, rel=1e-3)
    assert f'= {unclipped:.4g} N m, clipped to ±tau_limit = +5 N m' in text
    assert 'settles' not in text
    ax = fig.axes[0]
    law, = labelled(ax, 'the law at t = 2 s')
    assert law.get_xdata()[0] == 2.0 and law.get_ydata()[0] == 5.0
    safe, = labelled(ax, 'safe moment -5 N m')
    assert safe.get_xdata()[0] == 2.0
    # A run that ends saturated is not said to settle at tau*, which holds q*.
    fig = figures.moment_figure(t, -tau, preset=preset, first_state=(initial.q, initial.v),
                                tau_rest=-4.125)
    text = ' '.join(figure_text(fig).split())
    assert 'this run ends at the limit (-5 N m)' in text and 'settles' not in text


def test_the_state_surface_has_a_colour_bar_and_q_d_in_view(gravity_run):
    preset, r = gravity_run.preset, gravity_run.result
    rest = run_rest_point(preset, gravity_run.certificate, ())
    fig = figures.state_surface_figure(r.t, preset.grid.s, r.q, preset.law.q_desired,
                                       q_rest=rest.q)
    surface_axes, shapes = fig.axes[0], shapes_axes(fig)
    surface = surface_axes.collections[0]
    assert surface.colorbar is not None
    assert surface.colorbar.ax.get_ylabel() == 'q [rad]'
    assert surface_axes.get_zscale() == 'linear'
    desired, = labelled(shapes, 'q_d(s), desired')
    assert np.array_equal(desired.get_ydata(), preset.law.q_desired)
    rested, = labelled(shapes, 'where the loop rests')
    assert np.array_equal(rested.get_ydata(), gravity_run.certificate.spectrum.equilibrium)
    # Drawn in call order, so q_d on the far edge is never behind the surface.
    assert surface_axes.computed_zorder is False


def test_a_diverging_run_gets_a_symlog_surface_and_colour_scale():
    preset = Preset.load('paper_section4')
    r = run_closed_loop(preset, 2.5, progress=False).result
    assert np.abs(r.q).max() > figures.SYMLOG_ABOVE
    fig = figures.state_surface_figure(r.t, preset.grid.s, r.q, preset.law.q_desired)
    surface_axes, shapes = fig.axes[0], shapes_axes(fig)
    assert surface_axes.get_zscale() == 'symlog'
    assert shapes.get_yscale() == 'symlog'
    assert type(surface_axes.collections[0].norm).__name__ == 'SymLogNorm'


def test_lyapunov_figure_draws_v_about_the_rest_point_and_v_s_floor_about_y_d(gravity_run):
    run, preset, r = gravity_run, gravity_run.preset, gravity_run.result
    cert = run.certificate
    e_rest = cert.equilibrium.closed_loop_final_e
    e_ddot = error_acceleration(preset.model, preset.law, r.q, r.q_t, r.tau)
    v_rest = lyapunov(cert.weights, preset.arm.inertia_density, r.e - e_rest, run.e_dot,
                      e_ddot)
    slopes = [figures.e_rate_slope('certified e rate', cert.error.rate),
              figures.remark1_slope(0.1, established=True),
              figures.remark1_slope(0.2, established=False)]
    fig = figures.lyapunov_figure(r.t, run.lyapunov, slopes, gravity=True, v_rest=v_rest,
                                  e_rest=e_rest, alpha=cert.weights.alpha,
                                  abscissa=cert.spectrum.abscissa)
    ax = fig.axes[0]
    main, = labelled(ax, 'about the rest point')
    assert np.array_equal(main.get_ydata(), v_rest[v_rest > 0])
    floor, = labelled(ax, 'its floor')
    level = 0.5 * cert.weights.alpha * e_rest ** 2
    assert floor.get_ydata()[0] == pytest.approx(level)
    # About y_d V stays near the floor; about the rest point it goes on decaying.
    assert run.lyapunov[-1] > 0.5 * level > 10.0 * v_rest[-1]
    envelope, = labelled(ax, 'certified e rate')
    assert envelope.get_ydata()[0] == pytest.approx(v_rest[0])
    assert envelope.get_label().endswith("e's own dynamics, not a bound on V")
    bound, unproven = labelled(ax, 'Remark 1 (3.21)')
    assert bound.get_label().startswith('V(0) exp(-2 × 0.05 t)')
    assert bound.get_label().endswith('a bound on V along the exact e-dynamics (3.18)')
    assert unproven.get_label().endswith('no bound on V')
    assert labelled(ax, 'full loop abscissa')
    text = ' '.join(figure_text(fig).split())
    assert 'through gravity and the simulated loop (time stepping' in text
    assert 'through the grid' not in text


def test_lyapunov_slopes_start_at_and_are_labelled_by_the_first_positive_sample():
    t = np.linspace(0.0, 2.0, 201)
    v = np.where(t < 0.5, -1.0, np.exp(-t))
    fig = figures.lyapunov_figure(t, v, [figures.e_rate_slope('fitted', 0.5)], gravity=False)
    ax = fig.axes[0]
    slope, = labelled(ax, 'fitted')
    assert slope.get_label().startswith('V(0.5 s) exp(-2 × 0.5 (t - 0.5))')
    first = np.argmax(v > 0)
    assert slope.get_ydata()[first] == pytest.approx(v[first])
    text = ' '.join(figure_text(fig).split())
    assert 'the slopes start at t = 0.5 s' in text and 'through the simulated loop' in text


def l2_over_s(s: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Return sqrt(int (rows)^2 ds) by numpy's trapezoid rule, row by row."""
    return np.sqrt(np.trapezoid(np.square(rows), s, axis=-1))


def test_shape_errors_are_the_l2_distances_to_q_d_and_to_the_rest_point():
    preset = Preset.load('gravity', ['grid.nodes=21'])
    run = run_closed_loop(preset, 30.0, progress=False)
    r, q_d, s = run.result, preset.law.q_desired, preset.grid.s
    rest = run_rest_point(preset, run.certificate, ())
    fig = figures.shape_error_figure(r.t, r.q, q_d, preset.grid, q_rest=rest.q)
    ax = fig.axes[0]
    to_desired, = labelled(ax, 'to the desired shape')
    to_rest, = labelled(ax, 'to where the loop rests')
    level, = labelled(ax, 'what ‖q − q_d‖ tends to')
    for line, shape in ((to_desired, q_d), (to_rest, rest.q)):
        assert np.array_equal(line.get_xdata(), r.t)
        np.testing.assert_allclose(line.get_ydata(), l2_over_s(s, r.q - shape), rtol=1e-12)
    gap = l2_over_s(s, rest.q - q_d)
    assert level.get_ydata()[0] == pytest.approx(gap)
    # Settled, the arm is at q*, and as far from q_d as q* is: e alone does not show that.
    assert to_rest.get_ydata()[-1] < 0.01 * gap
    assert to_desired.get_ydata()[-1] == pytest.approx(gap, rel=0.01)
    assert ax.get_yscale() == 'log' and '[rad m^½]' in ax.get_ylabel()


def test_a_run_that_rests_nowhere_gets_no_q_star_and_says_why():
    preset = Preset.load('paper_section4', ['grid.nodes=21'])
    r = run_closed_loop(preset, 2.0, progress=False).result
    fig = figures.shape_error_figure(r.t, r.q, preset.law.q_desired, preset.grid)
    ax = fig.axes[0]
    assert len(labelled(ax, '‖q(t) − q_d‖')) == 1 and not labelled(ax, 'q*')
    assert 'no rest point q* is drawn' in figure_text(fig)


def test_the_backbone_figure_draws_q_star_beside_q_d(gravity_run):
    preset, r = gravity_run.preset, gravity_run.result
    rest = run_rest_point(preset, gravity_run.certificate, ())
    curves, desired = backbone_snapshots(preset, r.t, r.q)
    fig = figures.backbone_figure(curves, desired, rest=backbone(preset.model, rest.q))
    ax = fig.axes[0]
    rested, = labelled(ax, 'q*, where the loop rests')
    x, z = backbone(preset.model, gravity_run.certificate.spectrum.equilibrium)
    assert np.array_equal(rested.get_xdata(), x) and np.array_equal(rested.get_ydata(), z)
    wanted, = labelled(ax, 'q_d, desired')
    tip_apart = np.hypot(x[-1] - wanted.get_xdata()[-1], z[-1] - wanted.get_ydata()[-1])
    assert tip_apart > 0.05  # [m]: q* is visibly not q_d
    assert not labelled(figures.backbone_figure(curves, desired).axes[0], 'q*')


@pytest.mark.parametrize('latency_ms', [
    np.concatenate([np.full(900, 0.2), np.linspace(0.3, 2.0, 95), [7.5, 12.0, 40.0, 41.0, 90.0]]),
    np.array([0.0, 0.1, 0.1, 0.4]),
    np.full(5, 0.3),
])
def test_the_latency_histogram_counts_each_latency_once_with_analyze_s_percentiles(latency_ms):
    fig = figures.latency_figure(latency_ms, lost=3)
    ax = fig.axes[0]
    counts = np.array([bar.get_height() for bar in ax.patches])
    assert counts.sum() == latency_ms.size
    p50, = labelled(ax, 'p50')
    p99, = labelled(ax, 'p99')
    largest, = labelled(ax, 'max')
    assert p50.get_xdata()[0] == pytest.approx(np.percentile(latency_ms, 50))
    assert p99.get_xdata()[0] == pytest.approx(np.percentile(latency_ms, 99))
    assert largest.get_xdata()[0] == latency_ms.max() < ax.get_xlim()[1]
    assert ax.get_title().endswith(f'{latency_ms.size} answered states, 3 lost')
    assert ax.get_xscale() == ('log' if latency_ms.min() > 0 and np.ptp(latency_ms) else
                               'linear')
    assert '[ms]' in ax.get_xlabel()


def test_the_offline_and_dds_overlay_shows_both_and_blanks_a_stretch_without_states():
    t_off = np.arange(0.0, 2.0005, 1e-3)
    e_off = np.exp(-t_off) * np.cos(4.0 * t_off)
    kept = (t_off < 0.5) | (t_off > 0.8)  # 0.3 s without a state, as a stalled run has
    t_dds = t_off[kept][::10]
    e_dds = np.interp(t_dds, t_off, e_off) + 1e-3 * t_dds
    fig = figures.offline_dds_figure((t_dds, e_dds), (t_off, e_off), lockstep=False,
                                     source='the bag')
    whole, apart = fig.axes
    offline, = labelled(whole, 'offline: hyperarm simulate')
    assert np.array_equal(offline.get_ydata(), e_off)
    dds, = labelled(whole, 'DDS, free run: the bag')
    blank = np.isnan(dds.get_ydata())
    assert blank.sum() == 1 and np.array_equal(dds.get_ydata()[~blank], e_dds)
    difference, = labelled(apart, 'e_DDS − e_offline')
    np.testing.assert_allclose(difference.get_ydata()[~blank], 1e-3 * t_dds, atol=1e-15)
    assert f'max |·| = {1e-3 * t_dds.max():.3g} rad m' in difference.get_label()
    gap = t_dds[1:][t_dds[1:] > 0.8][0] - t_dds[t_dds < 0.5][-1]
    assert f'1 gap(s) between DDS states longer than 10 sample spacings ({gap:.3g} s in all)' \
        in ' '.join(figure_text(fig).split())


@pytest.fixture(scope='module')
def stable_map():
    """Map a coarse (k1, k2) grid of a small stable arm, all stable, k2 above 0."""
    preset = Preset.load('stable', ['grid.nodes=21'])
    return gain_map(preset, np.linspace(1.0, 40.0, 6), np.linspace(1.0, 5.0, 3),
                    settling=True, settling_grid=2, progress=False)


def test_an_all_stable_gain_map_shows_no_unstable_tick_and_no_line_off_its_cells(stable_map):
    assert np.all(stable_map.grid.abscissa < 0.0)
    fig = gain_map_figure(stable_map)
    ax = fig.axes[0]
    ticks = ax.collections[0].colorbar.get_ticks()
    assert np.all(ticks <= 0.0) and ticks.min() == pytest.approx(stable_map.grid.abscissa.min())
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    remark2 = [line for line in ax.get_lines() if line.get_color() == REMARK2_COLOUR]
    assert remark2  # k1 > c + eta = 3.375 crosses the map
    for line in remark2:
        assert np.all((x0 <= line.get_xdata()) & (line.get_xdata() <= x1))
        assert np.all((y0 <= line.get_ydata()) & (line.get_ydata() <= y1))


def test_the_sampled_arm_s_unstable_and_undecided_pairs_are_marked_where_they_are(stable_map):
    verdict = [[''] * 3 for _ in range(6)]
    verdict[0][0], verdict[3][0], verdict[0][2], verdict[3][2] = \
        'stable', 'unstable', 'unconverged', 'marginal'
    arm = {'loop': 'arm', 'stride': [3, 2], 'control_period': 0.001, 'verdict': verdict}
    ax = gain_map_figure(stable_map, arm=arm).axes[0]
    k1, k2 = stable_map.k1, stable_map.k2
    marks = {line.get_marker(): list(zip(line.get_xdata(), line.get_ydata()))
             for line in ax.get_lines() if line.get_marker() in ('x', 'D')}
    assert marks == {'x': [(k1[3], k2[0])], 'D': [(k1[0], k2[2]), (k1[3], k2[2])]}
    labels = [h.get_label() for h in ax.figure.legends[0].legend_handles]
    assert 'sampled arm (modal, exact hold, law held 0.001 s): stable at 1 of 4 pairs ' \
        'checked' in labels
    assert 'sampled arm unstable: 1 pair' in labels
    assert 'sampled arm no verdict (marginal or unconverged): 2 pairs' in labels
    for panels in (stable_map, replace(stable_map, settling=None)):
        fig = gain_map_figure(panels, arm=arm)
        fig.savefig(io.BytesIO(), format='png')  # lays the figure out
        legend = fig.legends[0].get_window_extent()
        assert fig.bbox.x0 <= legend.x0 and legend.x1 <= fig.bbox.x1, (legend, fig.bbox)


def test_the_settling_panel_says_what_was_run_on_which_grid(stable_map):
    title = gain_map_figure(stable_map).axes[1].get_title()
    runs = int(stable_map.settling.simulated.sum())
    assert f'{runs} runs of 5 to 60 s' in title
    # at most 2 gains a side: every ceil(6 / 2) = 3rd k1, every ceil(3 / 2) = 2nd k2
    assert 'a 2 x 2 sub-grid (every 3rd k1, every 2nd k2 of the 6 x 3 map)' in title
    assert 'every 1 x 1' not in title


def test_nyquist_axes_are_equal_write_omega_and_the_close_up_shows_where_n_parts():
    constants = ny.RemarkConstants.from_preset(Preset.load('describing_function'))
    results = ny.segment_study(constants, (1, 2, 3), 0.85)
    fig = polar_figure(results, [f'n = {r.segments}' for r in results],
                       'Figure 4: G_SA(jω) of (3.29)')
    whole, zoom = fig.axes
    for ax in (whole, zoom):
        assert ax.get_aspect() == 1.0
        assert 'ω' in ax.get_xlabel() and ' w' not in ax.get_xlabel()
    starts = sorted(line.get_xdata()[0] for line in zoom.get_lines()
                    if line.get_marker() == 'o')
    low, high = zoom.get_xlim()
    assert len(starts) == 3 and low < starts[0] and starts[-1] < high
    assert np.min(np.diff(starts)) > 0.05 * (high - low)  # three points a reader can tell
