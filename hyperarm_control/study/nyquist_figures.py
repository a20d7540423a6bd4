# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Figures 4 and 5 of the paper: polar (Nyquist) plots of G_SA(jω), (3.29).

Each figure has two panels, both at equal scale on Re and Im (a circle stays a circle): the
whole curve, and a close-up of the critical point -1, where the encirclements are decided.
ω >= 0 is drawn solid with arrows for increasing ω, ω <= 0 (the mirror image) dashed. The
legend gives each curve's computed verdict P, N, Z and its closest approach to -1, which is
marked. Curves that coincide are drawn in decreasing widths and distinct dashes, so that
each stays visible, and the close-up says where they coincide.
"""

from pathlib import Path
from typing import Sequence

from hyperarm_control.study.nyquist import frequency_response, SegmentResult
from matplotlib.figure import Figure
import numpy as np

ZOOM_HALF_WIDTH = 2.5
"""Half width of the close-up around -1."""
ZOOM_REACH = 3.0
"""The close-up widens to take in the curves' ω = 0 points within this many half widths of
-1: there the curves of a family part, where near -1 they may run together."""
ARROWS = 4
COINCIDE = 0.01
"""Curves closer than this share of the close-up's width everywhere in it coincide there."""
DASHES = ('-', (0, (6, 2)), (0, (2, 2)), (0, (6, 2, 2, 2)), (0, (1, 1)))


def _frequencies(result: SegmentResult) -> np.ndarray:
    """Return w >= 0, log spaced over the roots' decades, dense near each pole's Im."""
    verdict = result.verdict
    roots = np.array(verdict.open_loop_poles + verdict.closed_loop_roots, dtype=complex)
    sizes = np.abs(roots[np.abs(roots) > 0]) if roots.size else np.array([1.0])
    sizes = sizes if sizes.size else np.array([1.0])
    low, high = np.log10(sizes.min()) - 3.0, np.log10(sizes.max()) + 3.0
    parts = [np.zeros(1), np.logspace(low, high, 3000)]
    for root in roots:
        if root.imag > 0.0:
            parts.append(root.imag + abs(root.real) * np.tan(np.linspace(-1.5, 1.5, 201)))
    w = np.unique(np.concatenate(parts))
    return w[w >= 0.0]


def _verdict_text(result: SegmentResult) -> str:
    v = result.verdict
    state = 'stable' if v.closed_loop_stable else 'UNSTABLE'
    return (f'P = {v.open_loop_unstable_poles}, N = {v.encirclements}, '
            f'Z = {v.closed_loop_unstable_roots}: {state}')


def _arrows(ax, curve: np.ndarray, colour, window=None) -> None:
    """Draw ARROWS arrowheads, evenly along the visible arc of ``curve``, towards larger w."""
    visible = np.ones(curve.size, dtype=bool)
    if window is not None:
        (x0, x1), (y0, y1) = window
        visible = (curve.real > x0) & (curve.real < x1) & (curve.imag > y0) & (curve.imag < y1)
    # Only steps with both ends in view count, so an arrow never spans a gap of the curve.
    steps = np.abs(np.diff(curve)) * (visible[:-1] & visible[1:])
    arc = np.concatenate(([0.0], np.cumsum(steps)))
    if arc[-1] <= 0.0:
        return
    for fraction in (np.arange(ARROWS) + 0.5) / ARROWS:
        i = int(np.searchsorted(arc, fraction * arc[-1]))
        i = min(max(i, 1), curve.size - 1)
        start, end = curve[i - 1], curve[i]
        if start == end or steps[i - 1] == 0.0:
            continue
        ax.annotate('', xy=(end.real, end.imag), xytext=(start.real, start.imag),
                    arrowprops={'arrowstyle': '-|>', 'color': colour, 'lw': 1.2,
                                'mutation_scale': 14})


def _closest(curve: np.ndarray, w: np.ndarray) -> tuple[int, float]:
    """Return the index and the distance |1 + G| of the curve's point nearest -1."""
    distance = np.abs(1.0 + curve)
    i = int(np.argmin(distance))
    return i, float(distance[i])


def _coincide(curves: list[np.ndarray], window) -> bool:
    """Whether all curves, inside ``window``, lie within COINCIDE of its width of each other."""
    if len(curves) < 2:
        return False
    (x0, x1), (y0, y1) = window
    tolerance = COINCIDE * (x1 - x0)
    for curve in curves:
        inside = curve[(curve.real > x0) & (curve.real < x1) & (curve.imag > y0)
                       & (curve.imag < y1)]
        for other in curves:
            if other is curve:
                continue
            if inside.size and np.min(np.abs(inside[:, None] - other[None, ::4]),
                                      axis=1).max() > tolerance:
                return False
    return True


def _window(curves: list[np.ndarray]) -> tuple[tuple[float, float], tuple[float, float]]:
    """Return the close-up: -1 +- ZOOM_HALF_WIDTH, widened to near ω = 0 points, square."""
    low, high = -1.0 - ZOOM_HALF_WIDTH, -1.0 + ZOOM_HALF_WIDTH
    starts = np.array([curve[0].real for curve in curves if np.isfinite(curve[0])])
    near = starts[np.abs(starts + 1.0) <= ZOOM_REACH * ZOOM_HALF_WIDTH]
    if near.size:
        pad = 0.1 * ZOOM_HALF_WIDTH
        low, high = min(low, near.min() - pad), max(high, near.max() + pad)
    half = 0.5 * (high - low)
    return (low, high), (-half, half)


def _nearest_text(w: np.ndarray, near: int, distance: float) -> str:
    if near == w.size - 1:  # the curve's last point: G -> 0 at large ω, |1 + G| -> 1
        return f'nearest -1 as ω → ∞: |1 + G| → {distance:.3g}'
    return f'nearest -1: |1 + G| = {distance:.3g} at ω = {w[near]:.3g} rad/s'


def polar_figure(results: Sequence[SegmentResult], labels: Sequence[str],
                 title: str) -> Figure:
    """Return the polar plots of G_SA(jω) of ``results``, one labelled curve each."""
    fig = Figure(figsize=(12.0, 5.8))
    whole, zoom = fig.subplots(1, 2)
    colours = [f'C{i}' for i in range(len(results))]
    count = len(results)
    frequencies = [_frequencies(result) for result in results]
    curves = [frequency_response(r.verdict.numerator, r.verdict.denominator, w)
              for r, w in zip(results, frequencies)]
    window = _window(curves)
    for k, (result, label, colour) in enumerate(zip(results, labels, colours)):
        w, curve = frequencies[k], curves[k]
        near, distance = _closest(curve, w)
        text = f'{label}: {_verdict_text(result)}; {_nearest_text(w, near, distance)}'
        # Wider first, in later curves' colours on top: coinciding curves all stay visible.
        width, dash = 1.2 + 1.6 * (count - 1 - k) / max(count - 1, 1), DASHES[k % len(DASHES)]
        for ax, arrow_window in ((whole, None), (zoom, window)):
            ax.plot(curve.real, curve.imag, color=colour, lw=width, ls=dash, label=text,
                    zorder=2 + k)
            ax.plot(curve.real, -curve.imag, color=colour, lw=1.0, ls='--', alpha=0.6,
                    zorder=1)
            ax.plot(curve.real[0], curve.imag[0], 'o', color=colour, ms=4, zorder=2 + k)
            ax.plot(curve.real[near], curve.imag[near], 'D', color=colour, ms=5, mfc='none',
                    zorder=3 + count)
            _arrows(ax, curve, colour, arrow_window)
    for ax in (whole, zoom):
        ax.plot([-1.0], [0.0], marker='x', color='crimson', ms=10, mew=2.5, ls='none',
                label='(-1, 0); open diamonds: each curve nearest it')
        ax.axhline(0.0, color='0.6', lw=0.8)
        ax.axvline(0.0, color='0.6', lw=0.8)
        ax.set_xlabel('Re G_SA(jω) (dimensionless)')
        ax.set_ylabel('Im G_SA(jω) (dimensionless)')
        ax.grid(True, alpha=0.3)
    whole.set_aspect('equal', adjustable='datalim')
    whole.set_title('whole curve (solid ω ≥ 0, dashed ω ≤ 0, dot at ω = 0)', fontsize=9)
    zoom.set_xlim(*window[0])
    zoom.set_ylim(*window[1])
    zoom.set_aspect('equal', adjustable='box')
    zoom_title = 'close-up of -1 (N: counter-clockwise turns around it)'
    if _coincide(curves, window):
        same_k2 = len({r.k2 for r in results}) == 1
        zoom_title += ('\nthe curves coincide here: at large ω, G_SA → k2 / (I_rho jω) '
                       'whatever n' if same_k2 else '\nthe curves coincide here') \
            + '; they part at low ω (left)'
    zoom.set_title(zoom_title, fontsize=9)
    fig.legend(*zoom.get_legend_handles_labels(), loc='lower center', ncol=2, fontsize=8,
               frameon=False)
    fig.suptitle(title)
    fig.tight_layout(rect=(0.0, 0.04 * (count + 2) / 2 + 0.02, 1.0, 1.0))
    return fig


def describing_function_figure(amplitudes: np.ndarray, curves: Sequence[tuple[str, np.ndarray]],
                               paper: float, title: str) -> Figure:
    """Return h_G1(A) of (3.25) for each (label, values) of ``curves``, and the paper's value."""
    fig = Figure(figsize=(7.5, 4.6))
    ax = fig.add_subplot()
    for i, (label, values) in enumerate(curves):
        ax.plot(amplitudes, values, color=f'C{i}', lw=1.6, label=label)
        crossing = np.flatnonzero(np.diff(np.sign(values - paper)))
        if crossing.size:  # the first amplitude where this curve meets the paper's value
            j = crossing[0]
            a = amplitudes[j] + (paper - values[j]) * (amplitudes[j + 1] - amplitudes[j]) \
                / (values[j + 1] - values[j])
            ax.plot([a], [paper], 'o', color=f'C{i}', ms=5)
    ax.axhline(paper, color='crimson', lw=1.2, ls='--', label=f"paper's (3.27): {paper:g}")
    ax.set_xlabel('amplitude A* of e [rad m]')
    ax.set_ylabel('h_G1 [N m/(rad m)]')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def save(fig: Figure, path: Path) -> Path:
    """Write ``fig`` to ``path`` at the project's dpi; create the directory."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
