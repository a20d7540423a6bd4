# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Offline runs: step the arm under a feedback law and return its time series."""

from dataclasses import dataclass
import math
import sys
import time
from typing import Callable

from hyperarm_sim.physics.feedback import LinearFeedback
from hyperarm_sim.physics.stepper import ArmState, Stepper, Trajectory
import numpy as np
from tqdm import tqdm

MAX_SAMPLES = 4_000
"""
Recorded samples per run at most; longer runs record every n-th control tick (writing
every tick of a long run into fresh memory costs more than stepping it)."""

PROGRESS_CHUNK_S = 0.05
"""Wall time between progress-bar updates, roughly (the kernel runs in chunks)."""


@dataclass
class SimulationResult:
    """Time series of one run, sampled at control ticks; rows are samples."""

    t: np.ndarray
    q: np.ndarray
    q_t: np.ndarray
    tau: np.ndarray
    y: np.ndarray
    e: np.ndarray
    final: ArmState
    """State at the end of the run (or where it stopped, if it diverged)."""
    steps: int
    diverged: bool
    wall_s: float
    """Wall time of the stepping itself, compilation excluded [s]."""


def simulate(stepper: Stepper, initial: ArmState, duration: float, steps_per_tick: int,
             feedback: LinearFeedback,
             output: Callable[[np.ndarray], np.ndarray] | None = None,
             y_desired: float = 0.0, max_samples: int = MAX_SAMPLES,
             progress: bool | None = None) -> SimulationResult:
    """
    Run for ``duration`` seconds under ``feedback``, held for ``steps_per_tick`` steps.

    ``output`` maps q (rows) to the weighted output y; e = y - ``y_desired``. With
    ``progress`` None, a progress bar shows on a terminal for runs of many ticks.
    """
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f'duration must be a finite number > 0 (got {duration!r})')
    tick_s = stepper.dt * steps_per_tick
    ticks = max(1, round(duration / tick_s))
    every = max(1, -(-ticks // max_samples))
    record = Trajectory(-(-ticks // every) + 1, initial.q.size, every)
    state = initial.copy()
    stepper.advance(state.copy(), 0, steps_per_tick, feedback)  # compile before timing
    show = sys.stderr.isatty() and ticks > 200_000 if progress is None else progress
    bar = tqdm(total=ticks, unit='tick', unit_scale=True, desc='simulate', leave=False,
               disable=not show)
    chunk = every * max(1, 20_000 // every)
    done, diverged = 0, False
    start = time.perf_counter()
    while done < ticks and not diverged:
        step = stepper.advance(state, min(chunk, ticks - done), steps_per_tick, feedback,
                               record)
        done += step.ticks
        diverged = step.diverged
        bar.update(step.ticks)
        chunk = _next_chunk(chunk, every, time.perf_counter() - start, done)
    wall_s = time.perf_counter() - start
    bar.close()
    record.append(state.t, state.q, state.v, float(feedback(state.q, state.v)))
    record.trimmed()
    y = output(record.q) if output is not None else np.full(record.count, np.nan)
    return SimulationResult(record.t, record.q, record.v, record.tau, y, y - y_desired,
                            state, done * steps_per_tick, diverged, wall_s)


def _next_chunk(chunk: int, every: int, elapsed: float, done: int) -> int:
    """Ticks per kernel call so that progress updates about every PROGRESS_CHUNK_S."""
    rate = done / max(elapsed, 1e-9)
    return max(every, int(rate * PROGRESS_CHUNK_S) // every * every)
