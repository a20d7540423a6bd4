# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The gain map as a picture: the full loop's spectral abscissa over (k1, k2), and settling.

Left: the abscissa on a diverging colour scale centred at 0 (blue decays, red grows), with
the boundaries of the full loop's stability (abscissa = 0), the exact error dynamics and
Theorem 1's hypotheses drawn over it, and the preset's own gains marked. A map that is stable
(or unstable) throughout gets only that half of the scale, so the colour bar never shows a
value that no point has. Right: the simulated 2 % settling time of e on its sub-grid, grey
where the loop is unstable or was not run.
"""

from pathlib import Path

from hyperarm_control.study.gain_map import GainMap, SETTLING_MAX_S, SETTLING_MIN_S
from matplotlib import colormaps, colors
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
import numpy as np

BOUNDARIES = (
    # (what, line colour, line style, width, legend label); drawn in this order, widest
    # first, so that boundaries that coincide stay visible one over the other
    ('abscissa', 'black', '-', 3.2, 'full loop: abscissa = 0'),
    ('error', 'tab:green', '--', 2.0, 'exact e dynamics stable'),
    ('theorem1', 'magenta', ':', 2.0, 'Theorem 1 (3.4)-(3.7) hold'),
    ('remark2', 'tab:orange', '-.', 1.6, 'Remark 2 (3.22) k1 > c + eta'),
)


def _edges(axis: np.ndarray) -> np.ndarray:
    """Cell edges around equally or unequally spaced centres."""
    mid = 0.5 * (axis[1:] + axis[:-1])
    return np.concatenate([[2 * axis[0] - mid[0]], mid, [2 * axis[-1] - mid[-1]]])


def _fields(gain_map: GainMap) -> dict[str, np.ndarray]:
    c = gain_map.conditions
    return {'abscissa': -gain_map.grid.abscissa, 'error': c.error, 'theorem1': c.theorem1,
            'remark2': c.remark2}


def _corners(gain_map: GainMap) -> dict[str, tuple[float, float]]:
    """Return the corner (k1_min, k2_min) of each closed-form region: k1 > k1_min, k2 > k2_min."""
    c = gain_map.conditions
    return {'error': (c.error_k1, c.error_k2),
            'theorem1': (max(c.theorem1_k1, 0.0), max(c.error_k2, 0.0)),
            'remark2': (max(c.remark2_k1, 0.0), 0.0)}


def _draw_boundaries(ax, gain_map: GainMap) -> list[Line2D]:
    """
    Draw each region's edge; return the legend handles.

    The full loop's edge is the 0 contour of the sampled abscissa. The condition regions are
    quadrants k1 > k1_min, k2 > k2_min, drawn from their closed-form corners, so a coarse
    grid does not cut them, and only where they cross the map's cells.
    """
    k1, k2 = gain_map.k1, gain_map.k2
    box = (_edges(k1)[[0, -1]], _edges(k2)[[0, -1]])
    corners = _corners(gain_map)
    handles = []
    for key, colour, style, width, label in BOUNDARIES:
        field = _fields(gain_map)[key]
        inside = int(np.sum(field > 0.0))
        if key in corners:
            label = f'{label}: {_corner_text(key, corners[key])}'
        if not 0 < inside < field.size:
            label = f'{label} ({"everywhere" if inside else "nowhere"} here)'
        elif key in corners:
            for xs, ys in _quadrant_edges(corners[key], box):
                ax.plot(xs, ys, color=colour, ls=style, lw=width)
        else:
            ax.contour(k1, k2, field.T, levels=[0.0], colors=[colour], linestyles=[style],
                       linewidths=width)
        handles.append(Line2D([], [], color=colour, ls=style, lw=width, label=label))
    ax.set_xlim(_edges(k1)[0], _edges(k1)[-1])
    ax.set_ylim(_edges(k2)[0], _edges(k2)[-1])
    return handles


def _corner_text(key: str, corner: tuple[float, float]) -> str:
    """Name the corner's values, so the legend says where the boundary lies."""
    low1, low2 = corner
    return f'k1 > {low1:.4g}' if key == 'remark2' else f'k1 > {low1:.4g}, k2 > {low2:.4g}'


def _quadrant_edges(corner: tuple[float, float], box) -> list[tuple[list, list]]:
    """
    Return the parts of the edge of k1 > corner[0], k2 > corner[1] inside ``box``.

    ``box`` is ((k1 low, k1 high), (k2 low, k2 high)), the map's cell edges. An edge that lies
    outside the map is not drawn: a line beyond the cells would mark a boundary the map does
    not show (and axis limits set later would move it into view).
    """
    (k1_low, k1_high), (k2_low, k2_high) = box
    low1, low2 = corner
    parts = []
    if k1_low <= low1 <= k1_high and low2 < k2_high:
        parts.append(([low1, low1], [max(low2, k2_low), k2_high]))
    if k2_low <= low2 <= k2_high and low1 < k1_high:
        parts.append(([max(low1, k1_low), k1_high], [low2, low2]))
    return parts


def _draw_sampled(ax, gain_map: GainMap) -> list[Line2D]:
    """Draw the sampled loop's abscissa = 0 edge on its sub-grid; return the legend handle."""
    m = gain_map.sampled
    if m is None:
        return []
    s1, s2 = m.stride
    sub = m.abscissa[::s1, ::s2]
    label = f'as simulated (law held {m.period:g} s): abscissa = 0, bisected along k2'
    if m.edges:  # each bisected crossing on its own: a column can cross more than once
        k1, k2 = np.array(m.edges).T
        ax.plot(k1, k2, color='cyan', ls='none', marker='o', ms=5, mec='black', mew=0.6)
    stable = sub < 0.0
    if np.all(stable) or not np.any(stable):
        label += f' ({"everywhere stable" if np.all(stable) else "nowhere stable"} here)'
    elif not m.edges:
        label += ' (no crossing along k2 here)'
    return [Line2D([], [], color='cyan', ls='none', marker='o', ms=5, mec='black', mew=0.6,
                   label=label)]


LEGEND_ROW_IN = 0.19
"""Height of one row of the legend at font size 8 [in]."""
ARM_MARKS = {'unstable': ('x', 'red', 'unstable'),
             'marginal': ('D', 'none', 'no verdict (marginal or unconverged)')}
"""How the arm's sampled-data verdicts are drawn: marker, face colour, legend text."""


def _draw_sampled_arm(ax, gain_map: GainMap, arm: dict | None) -> list[Line2D]:
    """
    Mark the sub-grid pairs where the arm's sampled-data loop is not stable.

    ``arm`` is :func:`hyperarm_control.study.sweep_command.arm_map`'s JSON. A pair without a
    verdict (marginal, or a refinement that did not converge clear of 0) is marked as such:
    it is neither stable nor unstable.
    """
    if arm is None:
        return []
    verdict = np.array(arm['verdict'], dtype=object)
    ran = verdict != ''
    k1, k2 = np.meshgrid(gain_map.k1, gain_map.k2, indexing='ij')
    groups = {'unstable': verdict == 'unstable',
              'marginal': ran & (verdict != 'stable') & (verdict != 'unstable')}
    held = f"{arm['control_period']:g} s"
    handles = [Line2D([], [], ls='none', label=(
        f'sampled arm (modal, exact hold, law held {held}): stable at '
        f"{int(np.sum(verdict == 'stable'))} of {int(ran.sum())} pairs checked"))]
    for key, where in groups.items():
        marker, face, text = ARM_MARKS[key]
        style = {'ls': 'none', 'marker': marker, 'ms': 6, 'mfc': face, 'mew': 1.2,
                 'color': 'red' if key == 'unstable' else 'black'}
        count = int(where.sum())
        if count:
            ax.plot(k1[where], k2[where], **style)
            handles.append(Line2D([], [], **style, label=f'sampled arm {text}: {count} '
                                  f'pair{"" if count == 1 else "s"}'))
    return handles


def _mark_preset(ax, gain_map: GainMap) -> Line2D:
    k1, k2 = gain_map.preset_gains
    label = f'preset k1={k1:g}, k2={k2:g}: abscissa {gain_map.preset_abscissa:+.3g} 1/s'
    inside = gain_map.k1[0] <= k1 <= gain_map.k1[-1] and gain_map.k2[0] <= k2 <= gain_map.k2[-1]
    if inside:
        ax.plot([k1], [k2], marker='*', ms=14, color='gold', mec='black', ls='none')
    else:
        label += ' (off the map)'
    return Line2D([], [], marker='*', ms=12, color='gold', mec='black', ls='none', label=label)


def _abscissa_scale(values: np.ndarray
                    ) -> tuple[colors.Normalize, colors.Colormap, np.ndarray]:
    """
    Return the norm, colour map and colour bar ticks of the abscissa.

    Stable and unstable points both: the diverging map centred at 0, each half with its own
    ticks, as the halves span very different ranges. One sign only: that half alone, from 0,
    so no tick names a value of the other sign.
    """
    low, high = float(np.min(values)), float(np.max(values))
    diverging = colormaps['RdBu_r']
    if low < 0.0 < high:
        norm = colors.TwoSlopeNorm(vcenter=0.0, vmin=low, vmax=high)
        ticks = np.unique(np.concatenate([np.linspace(low, 0.0, 3), np.linspace(0.0, high, 4)]))
        return norm, diverging, ticks
    if high <= 0.0:
        low = min(low, -1e-12)
        half = colors.ListedColormap(diverging(np.linspace(0.0, 0.5, 128)), 'RdBu_r_stable')
        return colors.Normalize(low, 0.0), half, np.linspace(low, 0.0, 4)
    high = max(high, 1e-12)
    half = colors.ListedColormap(diverging(np.linspace(0.5, 1.0, 128)), 'RdBu_r_unstable')
    return colors.Normalize(0.0, high), half, np.linspace(0.0, high, 4)


def _settling_title(gain_map: GainMap) -> str:
    """Say what was run (how many runs, how long) and on which gains."""
    settling = gain_map.settling
    s1, s2 = settling.stride
    n1, n2 = len(gain_map.k1), len(gain_map.k2)
    sub1, sub2 = len(range(0, n1, s1)), len(range(0, n2, s2))
    runs = int(settling.simulated.sum())
    if (s1, s2) == (1, 1):
        where = f'at the stable pairs of the {n1} x {n2} map'
    else:
        where = (f'at the stable pairs of a {sub1} x {sub2} sub-grid (every {_nth(s1)}k1, '
                 f'every {_nth(s2)}k2 of the {n1} x {n2} map)')
    return (f'simulated settling of e: {runs} run{"" if runs == 1 else "s"} of '
            f'{SETTLING_MIN_S:g} to {SETTLING_MAX_S:g} s,\n{where}\n(grey: unstable, off the '
            f'sub-grid, too slow for a {SETTLING_MAX_S:g} s run, or saturated)')


def _nth(stride: int) -> str:
    """Return '3rd ' for 3, '' for 1: 'every 3rd k1', 'every k1'."""
    if stride == 1:
        return ''
    suffix = 'th' if 10 <= stride % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(
        stride % 10, 'th')
    return f'{stride}{suffix} '


def gain_map_figure(gain_map: GainMap, title: str = '', caption: str = '',
                    arm: dict | None = None) -> Figure:
    """
    Return the heat map (and the settling panel when settling was simulated).

    ``arm``, the arm's sampled-data verdicts (``hyperarm sweep --sampled-arm``), marks the
    pairs where that loop is not stable.
    """
    panels = 2 if gain_map.settling is not None else 1
    fig = Figure(figsize=(6.6 * panels + 0.4, 5.6))
    axes = [fig.add_subplot(1, panels, p + 1) for p in range(panels)]
    k1, k2 = gain_map.k1, gain_map.k2
    ax = axes[0]
    norm, cmap, ticks = _abscissa_scale(gain_map.grid.abscissa)
    mesh = ax.pcolormesh(_edges(k1), _edges(k2), gain_map.grid.abscissa.T, cmap=cmap,
                         norm=norm, shading='flat')
    bar = fig.colorbar(mesh, ax=ax, ticks=ticks,
                       label='spectral abscissa of the full loop [1/s]')
    bar.ax.set_yticklabels([f'{t:+.3g}' for t in ticks])
    handles = _draw_boundaries(ax, gain_map) + _draw_sampled(ax, gain_map) \
        + _draw_sampled_arm(ax, gain_map, arm) + [_mark_preset(ax, gain_map)]
    ax.set_title(f'full closed loop, {gain_map.nodes} nodes ({gain_map.grid.method}, '
                 f'{gain_map.grid.fallbacks} fallbacks)', fontsize=10)
    if panels == 2:
        settling = gain_map.settling
        s1, s2 = settling.stride
        sub = settling.times[::s1, ::s2]
        cmap = colormaps['viridis'].with_extremes(bad='0.8')
        right = axes[1]
        shown = right.pcolormesh(_edges(k1[::s1]), _edges(k2[::s2]),
                                 np.ma.masked_invalid(sub).T, cmap=cmap, shading='flat')
        fig.colorbar(shown, ax=right, label='settling time of e, 2 % band [s]')
        field = _fields(gain_map)['abscissa']
        if 0 < np.sum(field > 0.0) < field.size:
            right.contour(k1, k2, field.T, levels=[0.0], colors=['black'], linewidths=3.2)
        right.set_title(_settling_title(gain_map), fontsize=9)
        _mark_preset(right, gain_map)
    for axis in axes:
        axis.set_xlabel('k1 [N m/(rad m)]')
        axis.set_ylabel('k2 [N m s/(rad m)]')
        axis.set_xlim(_edges(k1)[[0, -1]])
        axis.set_ylim(_edges(k2)[[0, -1]])
    # The legend's long entries take three columns under two panels (two with the sampled
    # arm's, longer still), one under one; the figure grows by the rows it needs, so that
    # the panels keep their size.
    columns = 1 if panels == 1 else 2 if arm is not None else 3
    legend_in = LEGEND_ROW_IN * -(-len(handles) // columns) + 0.15
    caption_in = 0.3 if caption else 0.0
    width, height = fig.get_size_inches()
    fig.set_size_inches(width, height + legend_in + caption_in - 0.5)
    height = fig.get_size_inches()[1]
    if caption:
        fig.text(0.01, 0.01, caption, fontsize=7.5, color='0.25', va='bottom')
    bottom = caption_in / height
    fig.legend(handles=handles, loc='lower center', ncol=columns, fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, bottom))
    fig.suptitle(title or f'gain map of {Path(gain_map.source).stem}', fontsize=12)
    fig.tight_layout(rect=(0.0, bottom + legend_in / height, 1.0, 1.0))
    return fig


def save_gain_map(path: Path, gain_map: GainMap, title: str = '', caption: str = '',
                  arm: dict | None = None) -> Path:
    """Write the gain map figure to ``path`` (PNG at 110 dpi); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    gain_map_figure(gain_map, title, caption, arm).savefig(path, dpi=110)
    return path
