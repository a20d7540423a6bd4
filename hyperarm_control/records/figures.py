# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Figures of one run: Figure 6 (q(t, s)) and Figure 7 (e(t)) of the paper, tau, V, backbones.

Beside them, what a reader looks for first: the shape errors to q_d and to the rest point
q*, the answer latency, and e(t) over DDS against the offline loop.

Every figure labels its axes with units and can carry a caption line with the preset and its
key constants (:func:`run_caption`), so that a figure read on its own says what was run.
"""

from dataclasses import dataclass
from pathlib import Path
import textwrap

from hyperarm_control.law.metrics import SETTLING_BAND, settling_time, unsettled
import matplotlib
from matplotlib import colors
from matplotlib.figure import Figure
import numpy as np

MAX_SURFACE_ROWS = 150
MAX_SURFACE_COLS = 60
SYMLOG_ABOVE = 4.0 * np.pi
"""|q| [rad] past which the state surface goes symlog: two turns of the slope is no shape of
an arm any more but a blow-up, whose growth a linear axis would flatten into a wall."""
SYMLOG_LINEAR = np.pi
"""Below this |q| [rad] the symlog axis stays linear: the range of a real shape."""
CAPTION_WIDTH = 120
"""Characters per caption line on a figure 7.5 in wide or wider; narrower ones wrap sooner."""
CAPTION_FIGURE_WIDTH = 7.5
DPI = 110


def run_caption(preset) -> str:
    """Return one line naming the preset and the constants a reader of a run's figure needs."""
    g, a, d = preset.gains, preset.arm, preset.desired
    gravity = f'rho_g {a.rho_g:g} N/m ({a.gravity_model})' if a.rho_g else 'no gravity'
    return (f'{Path(preset.source).stem}: k1 {g.k1:g}, k2 {g.k2:g}, tau_d {g.tau_d:g} N m, '
            f'tau_limit {g.tau_limit:g} N m, q_d = {d.amplitude:g} cos({d.wavenumber:g} s) '
            f'rad; l {a.length:g} m, EI {a.bending_stiffness:g} N m^2, I_rho '
            f'{a.inertia_density:g} kg m, b {a.damping:g}, c {a.elastic:g}, {gravity}')


def _lay_out(fig: Figure, caption: str = '') -> Figure:
    """Add the caption under the axes and lay the figure out."""
    # At the caption's font size a line of CAPTION_WIDTH fills 7.5 in: on the backbone's
    # 5.5 in it ran off the figure.
    width = int(CAPTION_WIDTH * min(1.0, fig.get_figwidth() / CAPTION_FIGURE_WIDTH))
    lines = textwrap.wrap(caption, width) if caption else []
    if lines:
        fig.text(0.01, 0.01, '\n'.join(lines), fontsize=7.5, color='0.25', va='bottom')
    height = fig.get_figheight()
    fig.tight_layout(rect=(0.0, (0.14 * len(lines) + 0.05) / height if lines else 0.0,
                           1.0, 1.0))
    return fig


def save(fig: Figure, path: Path) -> Path:
    """Write ``fig`` to ``path`` at the project's dpi; return the path."""
    path = Path(path)
    fig.savefig(path, dpi=DPI)
    return path


def _finish(fig: Figure, ax, xlabel: str, ylabel: str, title: str, legend: bool = True,
            caption: str = '', **grid) -> Figure:
    """Label and lay out a 2-D figure."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3, **grid)
    if legend:
        ax.legend(fontsize=8)
    return _lay_out(fig, caption)


def _thin(n: int, most: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, most)).round().astype(int))


def diverging(q: np.ndarray) -> bool:
    """Whether ``q`` reaches values no arm's shape has, :data:`SYMLOG_ABOVE`: a blow-up."""
    finite = np.asarray(q)[np.isfinite(q)]
    return bool(finite.size) and float(np.abs(finite).max()) > SYMLOG_ABOVE


def state_surface_figure(t: np.ndarray, s: np.ndarray, q: np.ndarray,
                         q_desired: np.ndarray | None = None, title: str = '', *,
                         q_rest: np.ndarray | None = None, caption: str = '') -> Figure:
    """
    Draw Figure 6: q(t, s) as a surface with a colour bar, and the shapes it runs between.

    The right panel sets q(0, s) and q(T, s) beside q_d(s) (and q*(s), when given: where
    the run's arm rests, which is not q_d where q_d is no equilibrium; give only
    :func:`~hyperarm_control.records.rest_point.run_rest_point`'s, None where the loop rests
    nowhere), where nothing can hide them; on the surface, q_d is drawn
    on the far edge t = T, over the surface. A run that blows up (:func:`diverging`) gets a
    symlog q axis and colour scale, linear below :data:`SYMLOG_LINEAR`.
    """
    rows, cols = _thin(t.size, MAX_SURFACE_ROWS), _thin(s.size, MAX_SURFACE_COLS)
    tt, ss = np.meshgrid(t[rows], s[cols], indexing='ij')
    shown = q[np.ix_(rows, cols)]
    symlog = diverging(q)
    finite = shown[np.isfinite(shown)]
    low, high = (float(finite.min()), float(finite.max())) if finite.size else (-1.0, 1.0)
    if q_desired is not None:
        low, high = min(low, float(np.min(q_desired))), max(high, float(np.max(q_desired)))
    norm = colors.SymLogNorm(SYMLOG_LINEAR, vmin=low, vmax=high) if symlog else \
        colors.Normalize(low, high)
    fig = Figure(figsize=(12.0, 5.6))
    grid = fig.add_gridspec(1, 2, width_ratios=(1.55, 1.0))
    ax = fig.add_subplot(grid[0], projection='3d')
    # Drawn in call order, not by depth, so that q_d on the far edge stays over the surface.
    ax.computed_zorder = False
    surface = ax.plot_surface(ss, tt, shown, cmap='viridis', norm=norm, linewidth=0,
                              antialiased=True, rstride=1, cstride=1)
    if q_desired is not None:
        ax.plot(s, np.full_like(s, t[-1]), q_desired, color='crimson', lw=2.5,
                label='q_d(s), drawn at t = T')
        ax.legend(loc='upper left', fontsize=8)
    if symlog:
        ax.set_zscale('symlog', linthresh=SYMLOG_LINEAR)
    fig.colorbar(surface, ax=ax, shrink=0.6, pad=0.08,
                 label='q [rad]' + (' (symlog)' if symlog else ''))
    ax.set_xlabel('s [m]')
    ax.set_ylabel('t [s]')
    ax.set_zlabel('q [rad]' + (' (symlog)' if symlog else ''))
    ax.set_title(title or 'State evolution q(t, s)')
    shapes = fig.add_subplot(grid[1])
    shapes.plot(s, q[0], color='0.5', lw=1.2, label=f'q(0, s), t = {t[0]:.3g} s')
    shapes.plot(s, q[-1], color='tab:blue', lw=1.8, label=f'q(T, s), T = {t[-1]:.3g} s')
    if q_desired is not None:
        shapes.plot(s, q_desired, color='crimson', ls='--', lw=1.8, label='q_d(s), desired')
    if q_rest is not None:
        shapes.plot(s, q_rest, color='black', ls=':', lw=1.5,
                    label='q*(s), where the loop rests')
    if symlog:
        shapes.set_yscale('symlog', linthresh=SYMLOG_LINEAR)
    shapes.set_xlabel('s [m]')
    shapes.set_ylabel('q [rad]' + (' (symlog)' if symlog else ''))
    shapes.set_title('first and last shape, against q_d', fontsize=10)
    shapes.grid(True, alpha=0.3)
    shapes.legend(fontsize=8)
    return _lay_out(fig, caption)


def settling_band(t: np.ndarray, e: np.ndarray, band: float = SETTLING_BAND
                  ) -> tuple[float, float, float]:
    """
    Return (e_final, half width, settling time) of the band that settling_time measures.

    The band is e_final +- band x max |e - e_final|, e_final the last sample: the rule of
    :func:`~hyperarm_control.law.metrics.settling_time`, so the marker is the printed time.
    """
    deviation = np.abs(e - e[-1])
    return float(e[-1]), float(band * deviation.max()), settling_time(t, e, band)


def error_figure(t: np.ndarray, e: np.ndarray, predicted_final: float | None = None,
                 title: str = '', *, band: float = SETTLING_BAND, caption: str = '') -> Figure:
    """
    Draw Figure 7: e(t) with its settling band and time, and the steady value predicted.

    The lower panel is a close-up of the band, where the settling is decided and where the
    measured and the predicted steady e can be told apart. A run that has not settled
    (:func:`unsettled`: it grows, still swings, or is cut short) gets no band and no
    marker, and the figure says why, as the settling time's rule would put both at its end.
    ``predicted_final`` is the steady e where the run's arm rests (the rest point's e*,
    :func:`~hyperarm_control.records.rest_point.run_rest_point`), None where it rests nowhere.
    """
    fig = Figure(figsize=(7.5, 5.6))
    whole, close = fig.subplots(2, 1, sharex=True, height_ratios=(2.0, 1.2))
    final, half, settled = settling_band(t, e, band)
    why = unsettled(t, e, band)
    predicted = predicted_final is not None and np.isfinite(predicted_final)
    for ax in (whole, close):
        if not why:
            ax.axhspan(final - half, final + half, color='tab:green', alpha=0.18, lw=0,
                       label=f'{band * 100:g} % band: e_final {final:+.4g} ± {half:.3g} rad m')
        ax.plot(t, e, lw=1.5, color='tab:blue', label='e(t)')
        ax.axhline(0.0, color='0.5', lw=0.8)
        if predicted:
            ax.axhline(predicted_final, color='crimson', ls='--', lw=1,
                       label=f'predicted steady e = {predicted_final:+.4g} rad m')
        if np.isfinite(settled) and not why:
            ax.axvline(t[0] + settled, color='tab:green', ls=':', lw=1.5,
                       label=f'settling time ({band * 100:g} %) {settled:.3g} s')
        ax.grid(True, alpha=0.3)
        ax.set_ylabel('e [rad m]')
    if why:
        close.set_title(f'not settled: {why}', fontsize=9)
    else:
        span = max(half, 1e-12)
        if predicted and abs(predicted_final - final) <= 10.0 * span:
            span = max(span, abs(predicted_final - final))  # both steady values in view
        close.set_ylim(final - 4.0 * span, final + 4.0 * span)
        close.set_title(f'close-up of the {band * 100:g} % band', fontsize=9)
    close.set_xlabel('t [s]')
    whole.set_title(title or 'Tracking weighted error e(t)')
    whole.legend(fontsize=8)
    return _lay_out(fig, caption)


def _initial_answer(preset, q: np.ndarray, v: np.ndarray, tau_rest: float | None,
                    tau_end: float) -> tuple[float, str]:
    """
    Return the moment applied for the state (q, v) at t = 0, and (3.3)'s terms, as text.

    The terms sum to the law before the actuator limit; the moment applied is the limited
    one, said where the limit acts. ``tau_rest`` is tau* where the loop rests, else None;
    ``tau_end`` the run's last moment, which says whether this run got there.
    """
    law = preset.law
    g = law.gains
    base = -preset.arm.bending_stiffness * law.output.base_slope * (q[0] - law.q_desired[0])
    e0 = float(law.error(q))
    e_dot0 = float(law.output(v))
    unclipped = float(law.feedback.unclipped(q, v))
    value = float(law(q, v))
    text = (f't = 0: the arm starts away from q_d (e(0) = {e0:+.3g} rad m, q(0, 0) - q_d(0) '
            f'= {q[0] - law.q_desired[0]:+.3g} rad), and (3.3) answers tau_d '
            f'({g.tau_d:+.3g}) - EI w_s(0) (q(0, 0) - q_d(0)) ({base:+.3g}) - k1 e(0) '
            f'({-g.k1 * e0:+.3g})' + (f' - k2 e_t(0) ({-g.k2 * e_dot0:+.3g})' if e_dot0 else '')
            + f' = {unclipped:.4g} N m')
    if value != unclipped:
        text += f', clipped to ±tau_limit = {value:+.4g} N m'
    if tau_rest is not None and np.isclose(abs(tau_end), g.tau_limit):
        # The certificate is local: a saturated start can leave q*'s basin.
        text += (f'; tau* = {tau_rest:+.4g} N m holds q*, but this run ends at the limit '
                 f'({tau_end:+.4g} N m): it does not come to rest at q*')
    elif tau_rest is not None:
        # Not a decay to 0 or with e: the base term follows q(t, 0), and tau ends at the
        # moment that holds q*.
        text += f'; tau settles to tau* = {tau_rest:+.4g} N m, the moment that holds q*'
    return value, text


def moment_figure(t: np.ndarray, tau: np.ndarray, title: str = '', *, preset,
                  first_state: tuple[np.ndarray, np.ndarray], tau_rest: float | None,
                  caption: str = '') -> Figure:
    """
    Plot the tip moment tau(t) actually applied, with ±tau_limit and tau_d from ``preset``.

    The moment at t[0] is explained, not cut: the law's answer to the run's first state
    ``first_state`` (q, q_t), term by term of (3.3) and after the actuator limit, and a first
    sample equal to the safe moment (limited to ±tau_limit, as the simulator sends it), which
    the simulator reports with the initial state before the controller's first answer.
    ``tau_rest`` is tau* where the loop rests (the rest point's,
    :func:`~hyperarm_control.records.rest_point.run_rest_point`), None where it rests
    nowhere.
    """
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot()
    ax.plot(t, tau, lw=1.2, color='tab:blue', label='tau(t), applied')
    notes = []
    g = preset.gains
    for sign in (1.0, -1.0):
        ax.axhline(sign * g.tau_limit, color='crimson', ls='--', lw=1.0,
                   label=f'±tau_limit = ±{g.tau_limit:g} N m' if sign > 0 else None)
    ax.axhline(g.tau_d, color='0.4', ls=':', lw=1.0, label=f'tau_d = {g.tau_d:g} N m')
    if tau_rest is not None:
        ax.axhline(tau_rest, color='black', ls='-.', lw=0.9,
                   label=f'tau* = {tau_rest:+.4g} N m, holds q*')
    if tau.size:
        answer, text = _initial_answer(preset, *first_state, tau_rest, float(tau[-1]))
        ax.plot([t[0]], [answer], 'o', ms=6, mfc='none', mec='black',
                label=f'the law at t = {t[0]:.3g} s: {answer:.4g} N m')
        notes.append(text)
        safe = float(np.clip(preset.values['safe_moment'], -g.tau_limit, g.tau_limit))
        if tau.size > 1 and np.isclose(tau[0], safe) and not np.isclose(tau[0], answer):
            ax.plot([t[0]], [tau[0]], 's', ms=5, color='0.3',
                    label=f'first sample: safe moment {safe:g} N m')
            notes.append('the first sample is the safe moment, reported with the initial '
                         "state before the controller's first answer")
    text = '; '.join(notes + ([caption] if caption else []))
    return _finish(fig, ax, 't [s]', 'tau [N m]', title or 'Tendon moment tau(t)',
                   caption=text)


def rest_point_floor(alpha: float, e_rest: float) -> float:
    """Return V's limit about y_d when e settles at e_rest: 1/2 alpha e_rest^2, (3.13)."""
    return 0.5 * alpha * e_rest ** 2


@dataclass(frozen=True)
class Slope:
    """A rate drawn on the V figure as V(t1) exp(-2 rate (t - t1)), and what it claims."""

    label: str
    rate: float
    """[1/s], of e: V, quadratic in e, decays at twice it."""
    claim: str
    """What the line is, printed with it: a bound on V, or not."""


def e_rate_slope(label: str, rate: float) -> Slope:
    """Return the slope of a decay rate of e's own dynamics (certified or fitted)."""
    return Slope(label, rate, "a decay rate of e's own dynamics, not a bound on V")


def remark1_slope(v_rate: float, established: bool) -> Slope:
    """
    Return Remark 1's slope V(0) exp(-v_rate t), (3.21), ``v_rate`` its guaranteed rate.

    ``established``: whether proof_check's lyapunov_check finds V positive definite and dV/dt
    negative definite at the weights, which makes the line a bound on V along the exact
    e-dynamics (3.18), without gravity; otherwise it bounds nothing.
    """
    claim = 'a bound on V along the exact e-dynamics (3.18)' if established else \
        'not established at these weights: no bound on V'
    return Slope('Remark 1 (3.21)', 0.5 * v_rate, claim)


def lyapunov_figure(t: np.ndarray, v: np.ndarray, slopes: list[Slope], title: str = '', *,
                    gravity: bool, v_rest: np.ndarray | None = None,
                    e_rest: float | None = None, alpha: float | None = None,
                    abscissa: float | None = None, caption: str = '') -> Figure:
    """
    Plot V(t) of (3.13) on a log scale, with the ``slopes`` V(t1) exp(-2 rate (t - t1)).

    ``v`` is V of e = y - y_d. The loop does not rest at y_d where q_d is no equilibrium: e
    tends to e_rest, and ``v`` to 1/2 alpha e_rest^2, a floor no decay rate goes through.
    ``v_rest``, V of e - e_rest (the same weights), is then the curve that decays: it is
    drawn, and the slopes start from it. Give it only where the run's arm rests
    (:func:`~hyperarm_control.records.rest_point.run_rest_point`). The slopes start at t1,
    the first sample where V > 0 (t[0] for a V that is positive definite). Each says what it
    claims: e's decay rates bound nothing, as the bending modes feed e (through ``gravity``
    where it acts, and through the simulated loop's time stepping and zero-order hold: the
    same grid integrated continuously keeps e on its own rate, as summation by parts is exact
    on the grid), and e's late decay is the full loop's ``abscissa``, whose slope is drawn
    through the late peaks of V.
    """
    fig = Figure(figsize=(10.5, 4.8))
    ax = fig.add_subplot()
    notes = []
    main = v if v_rest is None else v_rest
    positive = main > 0
    if v_rest is not None:
        label = 'V about y_d (e = y - y_d)'
        ax.semilogy(t[v > 0], v[v > 0], color='0.6', lw=1.0, label=label)
        if e_rest is not None and alpha is not None and e_rest != 0.0:
            floor = rest_point_floor(alpha, e_rest)
            ax.axhline(floor, color='0.45', ls='-.', lw=0.9,
                       label=f'½ α e*² = {floor:.2g}: its floor, e* = {e_rest:+.3g} rad m')
            notes.append(f'the loop rests at e* = {e_rest:+.4g} rad m, not at e = 0: V about '
                         'y_d stops at ½ α e*²; V about the rest point uses e - e*')
    ax.semilogy(t[positive], main[positive], lw=1.5, color='tab:blue',
                label='V(t) (3.13)' + (' about the rest point (e - e*)' if v_rest is not None
                                       else ''))
    if positive.any():
        first = int(np.argmax(positive))
        t1, v1 = float(t[first]), float(main[first])
        start = 'V(0)' if t1 == 0.0 else f'V({t1:.3g} s)'
        for slope, style in zip(slopes, ('--', (0, (5, 2, 1, 2)), '-.')):
            if np.isfinite(slope.rate):
                since = 't' if t1 == 0.0 else f'(t - {t1:.3g})'
                ax.semilogy(t, v1 * np.exp(-2.0 * slope.rate * (t - t1)), ls=style, lw=1,
                            label=f'{start} exp(-2 × {slope.rate:.3g} {since}), '
                            f'{slope.label}:\n{slope.claim}')
        if first:
            notes.append(f'the slopes start at t = {t1:.3g} s, the first sample where V > 0')
        if abscissa is not None and np.isfinite(abscissa) and abscissa < 0.0:
            late = positive & (t >= t[0] + 0.5 * (t[-1] - t[0]))
            if late.any():
                scale = np.max(main[late] * np.exp(-2.0 * abscissa * (t[late] - t[0])))
                ax.semilogy(t, scale * np.exp(2.0 * abscissa * (t - t[0])), ls=':',
                            color='black', lw=1.2,
                            label=f'slope exp(-2 × {-abscissa:.3g} t): full loop abscissa')
        # Up past V's largest value: a V that is no Lyapunov function can rise above V(t1).
        ax.set_ylim(bottom=max(main[positive].min(), v1 * 1e-12) / 2.0,
                    top=3.0 * max(v1, main[positive].max()))
    feeds = 'gravity and the simulated loop' if gravity else 'the simulated loop'
    notes.append(f"e's own rate is not V's: the bending modes feed e through {feeds} (time "
                 'stepping and the zero-order hold of the command, not the grid, on which '
                 "summation by parts is exact) and set e's late decay, at the full loop's "
                 'abscissa')
    text = '; '.join(notes + ([caption] if caption else []))
    # Beside the axes: inside, it covers the late decay, which is what the figure is about.
    ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.01, 1.0))
    # (3.13) weighs terms of different units by alpha, beta, gamma: V has no unit of its own
    return _finish(fig, ax, 't [s]', 'V of (3.13), certificate weights',
                   title or 'Lyapunov function V(t)', legend=False, caption=text, which='both')


def backbone_figure(curves: list[tuple[float, np.ndarray, np.ndarray]],
                    desired: tuple[np.ndarray, np.ndarray] | None = None, title: str = '',
                    *, rest: tuple[np.ndarray, np.ndarray] | None = None,
                    caption: str = '') -> Figure:
    """
    Plot backbone snapshots r(s) = (x, z) at the given times, with q_d's and q*'s backbones.

    ``rest`` is the backbone of q*, where the loop rests (give only
    :func:`~hyperarm_control.records.rest_point.run_rest_point`'s, None where it rests
    nowhere): where q_d is no equilibrium the last snapshot lies on it, not on q_d's.
    """
    fig = Figure(figsize=(5.5, 6.0))
    ax = fig.add_subplot()
    colours = matplotlib.colormaps['viridis'](np.linspace(0, 1, max(1, len(curves))))
    for (t, x, z), colour in zip(curves, colours):
        ax.plot(x, z, color=colour, lw=1.5, label=f't = {t:.3g} s')
    if desired is not None:
        ax.plot(*desired, color='crimson', ls='--', lw=1.5, label='q_d, desired')
    if rest is not None:
        ax.plot(*rest, color='black', ls=':', lw=1.8, label='q*, where the loop rests')
    ax.plot([0.0], [0.0], 'ks', label='base')
    ax.set_aspect('equal', adjustable='datalim')
    return _finish(fig, ax, 'x [m]', 'z [m]', title or 'Backbone snapshots',
                   caption=caption)


def compare_figure(runs: list[tuple[str, np.ndarray, np.ndarray, list[tuple[float, str]]]],
                   title: str = '', *, caption: str = '') -> Figure:
    """Overlay e(t) of several runs; vertical lines mark each run's (time, change)."""
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot()
    for label, t, e, marks in runs:
        line, = ax.plot(t, e, lw=1.4, label=label)
        for mark, change in marks:
            ax.axvline(mark, color=line.get_color(), ls=':', lw=1.2,
                       label=f'{label}: {change} at t = {mark:.3g} s')
    ax.axhline(0.0, color='0.5', lw=0.8)
    return _finish(fig, ax, 't [s]', 'e [rad m]', title or 'e(t), compared',
                   caption=caption)


def shape_error_figure(t: np.ndarray, q: np.ndarray, q_desired: np.ndarray, grid,
                       title: str = '', *, q_rest: np.ndarray | None = None,
                       caption: str = '') -> Figure:
    """
    Plot the shape errors ||q(t) - q_d|| and ||q(t) - q*|| in L2(0, l), on a log scale.

    e is one number: it settles where the loop rests, at q*, which is not q_d where q_d is
    no equilibrium. There ||q - q_d|| tends to ||q* - q_d||, drawn as a level, and only
    ||q - q*|| goes on to 0. ``q_desired`` is q_d(s), or one row per sample where q_d
    changed during the run; ``grid`` integrates over s (its ``norm``). Give ``q_rest`` only
    where the run's arm rests (:func:`~hyperarm_control.records.rest_point.run_rest_point`).
    """
    fig = Figure(figsize=(7.5, 4.4))
    ax = fig.add_subplot()
    notes = []
    to_desired = grid.norm(q - q_desired)
    shown = np.isfinite(to_desired) & (to_desired > 0.0)
    ax.semilogy(t[shown], to_desired[shown], color='crimson', lw=1.5,
                label='‖q(t) − q_d‖, to the desired shape')
    if q_rest is not None:
        to_rest = grid.norm(q - q_rest)
        shown = np.isfinite(to_rest) & (to_rest > 0.0)
        ax.semilogy(t[shown], to_rest[shown], color='black', lw=1.5,
                    label='‖q(t) − q*‖, to where the loop rests')
        gap = q_rest - (q_desired if np.ndim(q_desired) == 1 else q_desired[-1])
        level = float(grid.norm(gap))
        if level > 0.0:
            ax.axhline(level, color='crimson', ls='--', lw=1.0,
                       label=f'‖q* − q_d‖ = {level:.3g} rad m^½: what ‖q − q_d‖ tends to')
            notes.append(f'at rest the arm keeps ‖q* − q_d‖ = {level:.3g} rad m^½ from q_d '
                         f'(up to {np.abs(gap).max():.3g} rad at a node), whatever e does')
    else:
        notes.append('no rest point q* is drawn: the loop rests nowhere, or the law changed '
                     'during the run')
    text = '; '.join(notes + ([caption] if caption else []))
    return _finish(fig, ax, 't [s]', 'L2 norm over s, ‖·‖ [rad m^½]',
                   title or 'Shape errors ‖q − q_d‖ and ‖q − q*‖', caption=text, which='both')


LATENCY_BINS = 60


def latency_figure(latency_ms: np.ndarray, title: str = '', *, lost: int | None = None,
                   caption: str = '') -> Figure:
    """
    Draw the histogram of the answer latencies [ms], one count per answered state.

    The latencies are those of ``hyperarm analyze`` (the controller's source time of the
    first answer to a state, minus the simulator's of the state), p50 and p99 as it reports
    them (numpy's linear percentile). The bins are log-spaced when every latency is above
    0, so the tail past p99, a few states of thousands, stays in view beside the bulk.
    """
    latency_ms = np.asarray(latency_ms, dtype=float)
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot()
    heading = (title or 'Answer latency') + ': ' + (
        f'{latency_ms.size} answered states' if latency_ms.size else 'no answered state') + (
        '' if lost is None else f', {lost} lost')
    if not latency_ms.size:
        return _finish(fig, ax, 'answer latency [ms]', 'answered states per bin', heading,
                       legend=False, caption=caption)
    low, high = float(latency_ms.min()), float(latency_ms.max())
    logarithmic = low > 0.0 and high > low
    if logarithmic:
        edges = np.geomspace(low, high, LATENCY_BINS + 1)
    elif high > low:
        edges = np.linspace(low, high, LATENCY_BINS + 1)
    else:  # one value: one bin about it
        width = max(abs(low) * 1e-3, 1e-6)
        edges = np.array([low - width, low + width])
    ax.hist(latency_ms, bins=edges, color='tab:blue', alpha=0.8,
            label=f'{latency_ms.size} answered states')
    p50, p99 = np.percentile(latency_ms, [50, 99])
    ax.axvline(p50, color='tab:green', ls='--', lw=1.2, label=f'p50 {p50:.3f} ms')
    ax.axvline(p99, color='tab:orange', ls='--', lw=1.2, label=f'p99 {p99:.3f} ms')
    ax.axvline(high, color='crimson', ls=':', lw=1.2, label=f'max {high:.3f} ms')
    if logarithmic:
        ax.set_xscale('log')
        ax.set_xlim(low / 1.2, high * 1.2)  # room past the max, whose line is no frame
    ax.set_yscale('log')
    # Above the middle of the axis: the bulk is on the left, and the max line on the right.
    ax.legend(fontsize=8, loc='upper center')
    return _finish(fig, ax, 'answer latency: state sent to answer sent [ms]'
                   + (' (log)' if logarithmic else ''), 'answered states per bin (log)',
                   heading, legend=False, caption=caption, which='both')


GAP_SPACINGS = 10
"""A DDS series' samples further apart than this many median spacings leave a gap."""


def offline_dds_figure(dds: tuple[np.ndarray, np.ndarray],
                       offline: tuple[np.ndarray, np.ndarray], title: str = '', *,
                       lockstep: bool, source: str, changes: list[tuple[float, str]] = (),
                       caption: str = '') -> Figure:
    """
    Overlay e(t) of the loop over DDS and of the offline closed loop of the same preset.

    ``dds`` and ``offline`` are (t, e); ``source`` says where the DDS series comes from.
    The lower panel is e_DDS - e_offline at the DDS samples (the offline e interpolated):
    in lockstep the simulator steps only on each answer, as the offline loop does, so the two
    differ by rounding; in free run the simulator steps on its clock under the latest command, so
    late and lost commands, and the wall-clock stamps, make them differ. ``changes`` are the
    live parameter changes, (t, what): the offline loop keeps the preset's law, so from the
    first of them the two part for that reason alone, and the figure marks and says so.
    """
    (t_dds, e_dds), (t_off, e_off) = (tuple(np.asarray(a, dtype=float) for a in pair)
                                      for pair in (dds, offline))
    fig = Figure(figsize=(7.5, 5.6))
    whole, apart = fig.subplots(2, 1, sharex=True, height_ratios=(2.0, 1.2))
    mode = 'lockstep' if lockstep else 'free run'
    difference = e_dds - np.interp(t_dds, t_off, e_off)
    worst = float(np.nanmax(np.abs(difference))) if difference.size else float('nan')
    spacing = np.diff(t_dds)
    gaps = np.flatnonzero(spacing > GAP_SPACINGS * np.median(spacing)) if spacing.size \
        else np.zeros(0, dtype=int)
    # A straight line across a stretch without states would look like data.
    t_shown, e_shown, difference = (np.insert(a, gaps + 1, np.nan)
                                    for a in (t_dds, e_dds, difference))
    # Wide and pale under the DDS line: in lockstep the two coincide, and both must show.
    whole.plot(t_off, e_off, color='tab:orange', lw=4.0, alpha=0.45,
               label='offline: hyperarm simulate, same preset, one process')
    whole.plot(t_shown, e_shown, color='tab:blue', lw=1.2, label=f'DDS, {mode}: {source}')
    whole.axhline(0.0, color='0.5', lw=0.8)
    whole.set_ylabel('e [rad m]')
    whole.set_title(title or f'e(t) offline and over DDS ({mode})')
    whole.grid(True, alpha=0.3)
    whole.legend(fontsize=8)
    apart.plot(t_shown, difference, color='tab:blue', lw=1.0,
               label=f'e_DDS − e_offline, max |·| = {worst:.3g} rad m')
    apart.axhline(0.0, color='0.5', lw=0.8)
    notes = [f'{gaps.size} gap(s) between DDS states longer than {GAP_SPACINGS} sample '
             f'spacings ({spacing[gaps].sum():.3g} s in all), left blank'] if gaps.size else []
    for t_change, _ in changes:
        for ax in (whole, apart):
            ax.axvline(t_change, color='0.3', ls=':', lw=1.0)
    if changes:
        notes.insert(0, f'live changes (dotted) from t = {changes[0][0]:.3g} s: '
                     + ', '.join(what for _, what in changes)
                     + "; the offline loop keeps the preset's law, so the two part there")
    text = '; '.join(notes + ([caption] if caption else []))
    return _finish(fig, apart, 't [s]', 'difference [rad m]',
                   'lockstep: the simulator waits for each answer, as the offline loop does'
                   if lockstep else
                   'free run: the simulator keeps its clock; late and lost commands shift e',
                   caption=text)


def state_surface(path: Path, *args, **kwargs) -> Path:
    """Write :func:`state_surface_figure` to ``path``; return the path."""
    return save(state_surface_figure(*args, **kwargs), path)


def error_plot(path: Path, *args, **kwargs) -> Path:
    """Write :func:`error_figure` to ``path``; return the path."""
    return save(error_figure(*args, **kwargs), path)


def moment_plot(path: Path, *args, **kwargs) -> Path:
    """Write :func:`moment_figure` to ``path``; return the path."""
    return save(moment_figure(*args, **kwargs), path)


def lyapunov_plot(path: Path, *args, **kwargs) -> Path:
    """Write :func:`lyapunov_figure` to ``path``; return the path."""
    return save(lyapunov_figure(*args, **kwargs), path)


def compare_plot(path: Path, *args, **kwargs) -> Path:
    """Write :func:`compare_figure` to ``path``; return the path."""
    return save(compare_figure(*args, **kwargs), path)
