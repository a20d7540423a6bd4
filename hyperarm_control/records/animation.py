# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The backbone over time as a GIF or MP4: ``hyperarm analyze BAG --animate FILE --fps N``.

Each frame draws the backbone r(s) of the last state at or before the frame's time, the
backbone of the desired shape q_d in force then (live changes of ``desired.*`` included),
the base, and the time and e. Frames are taken at the requested rate from the states, so the
work does not grow with the run's state rate; past MAX_FRAMES the playback speeds up instead
(the frame says by how much), so it does not grow without bound with the run's length either.

The suffix picks the writer: ``.gif`` matplotlib's Pillow writer (no ffmpeg needed), ``.mp4``
its ffmpeg writer, only where ffmpeg is installed.
"""

from dataclasses import dataclass
import logging
import math
from pathlib import Path
import subprocess

from hyperarm_control.records.rest_point import run_rest_point
from hyperarm_control.records.run_analysis import AnalysisError, law_segments
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.kinematics import backbone
from matplotlib import animation, ticker
from matplotlib.figure import Figure
import numpy as np

DEFAULT_FPS = 20.0
MAX_FRAMES = 600
"""At 20 fps, 30 s of run in real time; a longer run plays faster. Each frame is a full draw
of the figure (FuncAnimation saves without blitting): the bound keeps the work bounded."""
MAX_FPS = 100.0
"""GIF frame delays are whole centiseconds: more than 100 frames per second cannot play."""
SUFFIXES = ('.gif', '.mp4')
DPI = 80
MARGIN = 0.08
"""Of the swept extent, around the drawing, so the tip never touches the frame."""


class AnimationError(RuntimeError):
    """The movie writer (ffmpeg) failed; the message is one line: the file, and why."""


def _not_writer_output(record: logging.LogRecord) -> bool:
    """Drop matplotlib's multi-line log of a failed writer's output: AnimationError says it."""
    return not str(record.msg).startswith(('MovieWriter stdout', 'MovieWriter stderr'))


def _last_line(text) -> str:
    if isinstance(text, bytes):
        text = text.decode(errors='replace')
    lines = [line.strip() for line in (text or '').splitlines() if line.strip()]
    return lines[-1] if lines else ''


def check_target(path: Path, fps: float) -> None:
    """
    Raise ParameterError if ``path`` and ``fps`` cannot give an animation, before any work.

    The names are the CLI's options (``--animate``, ``--fps``), so its one-line error says
    which to change. Call it before reading a bag, so that an MP4 without ffmpeg fails at
    once.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in SUFFIXES:
        raise ParameterError('--animate', 'must name a .gif or an .mp4 file, not '
                             f'{suffix or "a file without suffix"}', str(path))
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or \
            not (math.isfinite(fps) and 0.0 < fps <= MAX_FPS):
        raise ParameterError('--fps', f'must be a number in (0, {MAX_FPS:g}] frames per '
                             'second', fps)
    if suffix == '.mp4' and not animation.writers.is_available('ffmpeg'):
        raise ParameterError('--animate', 'an .mp4 needs ffmpeg, which is not installed; '
                             'write a .gif instead (no ffmpeg needed)', str(path))


def frame_times(t: np.ndarray, fps: float, max_frames: int = MAX_FRAMES
                ) -> tuple[np.ndarray, int]:
    """
    Return the run times [s] of the frames, and the playback speed (1: real time).

    One frame every 1 / fps of the run, from its first state to its last; where that gives
    more than ``max_frames``, one every speed / fps, speed the smallest integer that fits.
    """
    span = float(t[-1] - t[0]) if len(t) else 0.0
    count = int(math.floor(span * fps + 1e-9)) + 1
    speed = max(1, math.ceil(count / max_frames))
    count = int(math.floor(span * fps / speed + 1e-9)) + 1
    return t[0] + np.arange(count) * speed / fps, speed


def _rows(t: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Index of the last state at or before each time."""
    return np.clip(np.searchsorted(t, times + 1e-12, side='right') - 1, 0, len(t) - 1)


def _writer(path: Path, fps: float):
    if Path(path).suffix.lower() == '.gif':
        return animation.PillowWriter(fps=fps)
    return animation.FFMpegWriter(fps=fps)


@dataclass(frozen=True)
class FramePlan:
    """What each frame of an animation shows: its run time, state and desired shape."""

    times: np.ndarray
    """Run time of each frame [s]."""
    speed: int
    """Playback speed: 1 is real time."""
    rows: np.ndarray
    """The state each frame draws: the last at or before its time."""
    shapes: list[tuple[np.ndarray, np.ndarray]]
    """The backbone (x, z) [m] of each frame's state."""
    desired: list[tuple[np.ndarray, np.ndarray]]
    """The backbone of each q_d the run had, in order."""
    in_force: np.ndarray
    """For each frame, the index into ``desired`` of the q_d in force then."""


def plan_frames(preset, t: np.ndarray, q: np.ndarray, fps: float, changes=(),
                max_frames: int = MAX_FRAMES) -> FramePlan:
    """
    Plan the frames of ``q`` (one row a state, at times ``t`` [s]) at ``fps``.

    The desired shape is the preset's q_d, changed by ``changes`` (the analysis's
    :class:`~hyperarm_control.records.run_analysis.ParameterChange` list) from their times.
    Only the frames' states are turned into backbones: the work follows the frame count.
    """
    t, q = np.asarray(t, dtype=float), np.asarray(q, dtype=float)
    if t.size == 0 or q.ndim != 2 or q.shape[0] != t.size:
        raise AnalysisError('no states to animate')
    times, speed = frame_times(t, fps, max_frames)
    rows = _rows(t, times)
    model = preset.model
    segments = law_segments(preset, list(changes))
    starts = np.array([start for start, _ in segments])
    return FramePlan(times, speed, rows, [backbone(model, q[i]) for i in rows],
                     [backbone(model, law.q_desired) for _, law in segments],
                     np.searchsorted(starts, times, side='right') - 1)


def write_animation(path: Path, preset, t: np.ndarray, q: np.ndarray,
                    fps: float = DEFAULT_FPS, *, e: np.ndarray | None = None,
                    changes=(), q_rest: np.ndarray | None = None, title: str = '',
                    max_frames: int = MAX_FRAMES) -> Path:
    """
    Write the backbone of ``q`` over time, with the desired shape, to ``path``.

    ``t``, ``q``, ``changes`` and ``max_frames`` are :func:`plan_frames`'; ``e``, where
    given, is printed beside the time. ``q_rest``, where given, is drawn too: the shape the
    loop settles at, which is not q_d when q_d is no equilibrium of the arm (under gravity,
    say); give only :func:`~hyperarm_control.records.rest_point.run_rest_point`'s, None where
    the loop rests nowhere. Returns ``path``; raises ParameterError for a target
    :func:`check_target` refuses, and AnimationError where the writer fails (ffmpeg exits
    with an error, or stops reading frames), the partial file removed.
    """
    check_target(path, fps)
    plan = plan_frames(preset, t, q, fps, changes, max_frames)
    times, speed, rows, shapes, desired = plan.times, plan.speed, plan.rows, plan.shapes, \
        plan.desired
    rest = [] if q_rest is None else [backbone(preset.model, np.asarray(q_rest, dtype=float))]
    xs = np.concatenate([x for x, _ in shapes + desired + rest])
    zs = np.concatenate([z for _, z in shapes + desired + rest])
    finite = np.isfinite(xs) & np.isfinite(zs)
    low = np.array([xs[finite].min(), zs[finite].min()])
    high = np.array([xs[finite].max(), zs[finite].max()])
    pad = MARGIN * max(float(np.max(high - low)), preset.arm.length)
    fig = Figure(figsize=(5.0, 5.6))
    ax = fig.add_subplot()
    ax.set_xlim(low[0] - pad, high[0] + pad)
    ax.set_ylim(low[1] - pad, high[1] + pad)
    ax.set_aspect('equal', adjustable='box')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('z [m]')
    ax.grid(True, alpha=0.3)
    played = 'real time' if speed == 1 else f'{speed}x real time'
    fig.suptitle(title or 'backbone r(s) over time', fontsize=10)
    fig.text(0.01, 0.01, f'{Path(preset.source).stem}: k1 {preset.gains.k1:g}, k2 '
             f'{preset.gains.k2:g}, tau_d {preset.gains.tau_d:g} N m; {fps:g} fps, {played}',
             fontsize=7.5, color='0.25', va='bottom')
    goal, = ax.plot([], [], color='crimson', ls='--', lw=1.5, label='q_d, desired')
    for x, z in rest:
        ax.plot(x, z, color='black', ls=':', lw=1.2, label='q*, where the loop rests')
    arm, = ax.plot([], [], color='tab:blue', lw=2.5, label='backbone r(s)')
    tip, = ax.plot([], [], 'o', color='tab:blue', ms=5)
    ax.plot([0.0], [0.0], 'ks', label='base')
    # The axes' title, where no backbone can run over it; laid out with a full-width text.
    clock = ax.set_title(f't = {0.0:6.2f} s   e = {0.0:+.4f} rad m', loc='left', fontsize=9,
                         family='monospace')
    # Under the axes: a backbone can sweep any part of them.
    ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.1), ncol=2, fontsize=8)
    fig.tight_layout(rect=(0.0, 0.03, 1.0, 1.0))
    for axis in (ax.xaxis, ax.yaxis):
        # The limits are fixed: ticks chosen once spare every frame choosing them again.
        axis.set_major_locator(ticker.FixedLocator(axis.get_majorticklocs()))

    def draw(frame: int):
        x, z = shapes[frame]
        arm.set_data(x, z)
        tip.set_data([x[-1]], [z[-1]])
        goal.set_data(*desired[plan.in_force[frame]])
        text = f't = {times[frame]:6.2f} s'
        if e is not None:
            text += f'   e = {e[rows[frame]]:+.4f} rad m'
        clock.set_text(text)
        return arm, tip, goal, clock

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    movie = animation.FuncAnimation(fig, draw, frames=len(times), blit=False)
    log = logging.getLogger(animation.__name__)
    log.addFilter(_not_writer_output)
    try:
        movie.save(str(path), writer=_writer(path, fps), dpi=DPI)
    except subprocess.CalledProcessError as err:
        Path(path).unlink(missing_ok=True)
        why = _last_line(err.stderr)
        writer = Path(str(err.cmd[0])).name if err.cmd else 'the movie writer'
        raise AnimationError(f'{path}: {writer} failed (exit status {err.returncode})'
                             + (f': {why}' if why else '')) from None
    except BrokenPipeError:
        Path(path).unlink(missing_ok=True)
        raise AnimationError(f'{path}: the movie writer stopped reading frames') from None
    finally:
        log.removeFilter(_not_writer_output)
    return Path(path)


def animate_run(path: Path, metrics: dict, fps: float = DEFAULT_FPS, label: str = '') -> Path:
    """Write the animation of an analysed run: ``metrics`` as :func:`analyse` returns them."""
    series = metrics['_series']
    title = f'backbone over time, {label}' if label else ''
    rest = run_rest_point(series['preset'], series['certificate'], series['changes'])
    return write_animation(path, series['preset'], series['t'], series['q'], fps,
                           e=series['e'], changes=series['changes'],
                           q_rest=None if rest is None else rest.q, title=title)
