# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Figures in the style of the paper's Figure 6 (q(t, s) surface) and Figure 7 (e(t))."""

from pathlib import Path

import matplotlib
from matplotlib.figure import Figure
import numpy as np

MAX_SURFACE_ROWS = 150
MAX_SURFACE_COLS = 60


def _finish(fig: Figure, ax, path: Path, xlabel: str, ylabel: str, title: str,
            legend: bool = True, **grid) -> Path:
    """Label, lay out and save a 2-D figure."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3, **grid)
    if legend:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def _thin(n: int, most: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, most)).round().astype(int))


def state_surface(path: Path, t: np.ndarray, s: np.ndarray, q: np.ndarray,
                  q_desired: np.ndarray | None = None, title: str = '') -> Path:
    """Figure 6: the slope q(t, s) as a surface; q_d as a line on the far edge."""
    rows, cols = _thin(t.size, MAX_SURFACE_ROWS), _thin(s.size, MAX_SURFACE_COLS)
    tt, ss = np.meshgrid(t[rows], s[cols], indexing='ij')
    fig = Figure(figsize=(7.5, 5.5))
    ax = fig.add_subplot(projection='3d')
    ax.plot_surface(ss, tt, q[np.ix_(rows, cols)], cmap='viridis', linewidth=0,
                    antialiased=True, rstride=1, cstride=1)
    if q_desired is not None:
        ax.plot(s, np.full_like(s, t[-1]), q_desired, color='crimson', lw=2, label='q_d(s)')
        ax.legend(loc='upper left')
    ax.set_xlabel('s [m]')
    ax.set_ylabel('t [s]')
    ax.set_zlabel('q [rad]')
    ax.set_title(title or 'State evolution q(t, s)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def error_plot(path: Path, t: np.ndarray, e: np.ndarray, predicted_final: float | None = None,
               title: str = '') -> Path:
    """Figure 7: the weighted tracking error e(t), with the steady value the model predicts."""
    fig = Figure(figsize=(7.0, 4.0))
    ax = fig.add_subplot()
    ax.plot(t, e, lw=1.5, label='e(t)')
    ax.axhline(0.0, color='0.5', lw=0.8)
    if predicted_final is not None and np.isfinite(predicted_final):
        ax.axhline(predicted_final, color='crimson', ls='--', lw=1,
                   label=f'predicted steady e = {predicted_final:.4g}')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('e [rad m]')
    ax.set_title(title or 'Tracking weighted error e(t)')
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def moment_plot(path: Path, t: np.ndarray, tau: np.ndarray, title: str = '') -> Path:
    """Plot the tip moment tau(t) actually applied."""
    fig = Figure(figsize=(7.0, 3.5))
    ax = fig.add_subplot()
    ax.plot(t, tau, lw=1.2)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('tau [N m]')
    ax.set_title(title or 'Tendon moment tau(t)')
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def lyapunov_plot(path: Path, t: np.ndarray, v: np.ndarray, rates: dict[str, float],
                  title: str = '') -> Path:
    """Plot V(t) on a log scale with exponential envelopes V(0) exp(-2 rate t)."""
    fig = Figure(figsize=(7.0, 4.0))
    ax = fig.add_subplot()
    positive = v > 0
    ax.semilogy(t[positive], v[positive], lw=1.5, label='V(t) (3.13)')
    if positive.any():
        v0 = v[positive][0]
        for label, rate in rates.items():
            if np.isfinite(rate):
                ax.semilogy(t, v0 * np.exp(-2.0 * rate * (t - t[0])), ls='--', lw=1,
                            label=f'V(0) exp(-2 x {rate:.3g} t), {label}')
        ax.set_ylim(bottom=max(v[positive].min(), v0 * 1e-12))
    return _finish(fig, ax, path, 't [s]', 'V', title or 'Lyapunov function V(t)',
                   which='both')


def backbone_plot(path: Path, curves: list[tuple[float, np.ndarray, np.ndarray]],
                  desired: tuple[np.ndarray, np.ndarray] | None = None, title: str = '') -> Path:
    """Plot backbone snapshots r(s) = (x, z) at the given times, with q_d's backbone."""
    fig = Figure(figsize=(5.5, 6.0))
    ax = fig.add_subplot()
    colours = matplotlib.colormaps['viridis'](np.linspace(0, 1, max(1, len(curves))))
    for (t, x, z), colour in zip(curves, colours):
        ax.plot(x, z, color=colour, lw=1.5, label=f't = {t:.3g} s')
    if desired is not None:
        ax.plot(*desired, color='crimson', ls='--', lw=1.5, label='q_d')
    ax.plot([0.0], [0.0], 'ks', label='base')
    ax.set_aspect('equal', adjustable='datalim')
    return _finish(fig, ax, path, 'x [m]', 'z [m]', title or 'Backbone snapshots')


def compare_plot(path: Path,
                 runs: list[tuple[str, np.ndarray, np.ndarray, list[tuple[float, str]]]],
                 title: str = '') -> Path:
    """Overlay e(t) of several runs; vertical lines mark each run's (time, change)."""
    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.add_subplot()
    for label, t, e, marks in runs:
        line, = ax.plot(t, e, lw=1.4, label=label)
        for mark, change in marks:
            ax.axvline(mark, color=line.get_color(), ls=':', lw=1.2,
                       label=f'{label}: {change} at t = {mark:.3g} s')
    ax.axhline(0.0, color='0.5', lw=0.8)
    return _finish(fig, ax, path, 't [s]', 'e [rad m]', title or 'e(t), compared')
