# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""What each figure shows a reader, read back from its artists: bands, limits, scales, axes."""

from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.lyapunov import error_acceleration, lyapunov
from hyperarm_control.law.metrics import settling_time
from hyperarm_control.law.presets import Preset
from hyperarm_control.records import figures
from hyperarm_control.study import nyquist as ny
from hyperarm_control.study.gain_map import gain_map
from hyperarm_control.study.gain_map_figure import gain_map_figure
from hyperarm_control.study.nyquist_figures import polar_figure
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


def test_a_diverging_e_gets_no_settling_band_or_time():
    t = np.linspace(0.0, 3.0, 301)
    e = np.exp(3.0 * t)
    assert settling_time(t, e) == pytest.approx(3.0)  # the rule's answer: the last sample
    fig = figures.error_figure(t, e, 1.107)
    for ax in fig.axes:
        assert not labelled(ax, '2 % band') and not labelled(ax, 'settling time')
    assert fig.axes[1].get_title().startswith('not settled')


def test_moment_figure_marks_the_limit_and_explains_the_moment_at_t_0(gravity_run):
    preset, r = gravity_run.preset, gravity_run.result
    limit = preset.gains.tau_limit
    # As a bag holds it: the safe moment sent with the initial state, then the law's answers.
    t = np.concatenate([[0.0], r.t + preset.sim.dt])
    tau = np.concatenate([[preset.values['safe_moment']], r.tau])
    fig = figures.moment_figure(t, tau, preset=preset)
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
    assert f'= {answer:.4g} N m' in figure_text(fig)


def test_the_state_surface_has_a_colour_bar_and_q_d_in_view(gravity_run):
    preset, r = gravity_run.preset, gravity_run.result
    fig = figures.state_surface_figure(r.t, preset.grid.s, r.q, preset.law.q_desired,
                                       q_rest=gravity_run.certificate.spectrum.equilibrium)
    surface_axes, shapes = fig.axes[0], shapes_axes(fig)
    surface = surface_axes.collections[0]
    assert surface.colorbar is not None
    assert surface.colorbar.ax.get_ylabel() == 'q [rad]'
    assert surface_axes.get_zscale() == 'linear'
    desired, = labelled(shapes, 'q_d(s), desired')
    assert np.array_equal(desired.get_ydata(), preset.law.q_desired)
    assert labelled(shapes, "the closed loop's equilibrium")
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
    fig = figures.lyapunov_figure(r.t, run.lyapunov, {'certified e rate': cert.error.rate},
                                  v_rest=v_rest, e_rest=e_rest, alpha=cert.weights.alpha,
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
    assert labelled(ax, 'full loop abscissa')
    assert 'not bounds on V' in figure_text(fig)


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
