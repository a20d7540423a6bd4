# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Figures in the style of the paper's Figure 6 (q(t, s) surface) and Figure 7 (e(t))."""

from pathlib import Path

from matplotlib.figure import Figure
import numpy as np

MAX_SURFACE_ROWS = 150
MAX_SURFACE_COLS = 60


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
