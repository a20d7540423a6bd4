# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The recovery window: how long the arm may run open loop and still be brought back.

While commands are stale (a controller late, stalled or not yet started) the free-running
simulator holds ``safe_moment``, clipped to its ``tau_limit`` (``SimLoop._limit``). With
c > 0 the arm is unstable in open loop, so an open-loop interval that is too long loses it
for good: the saturated law can no longer pull the uniform mode back.

**Definition.** A trial of open-loop length T starts at rest at the closed loop's rest
point x* = (q*, 0): the shape the simulated arm rests at under the law, which the
sampled-data spectrum linearises at (and the certificate too, unless plant.* overrides make
the simulated arm differ from the law's). It holds the clipped safe moment for T (whole
control periods), then applies the law (3.3) clipped at ``tau_limit``, evaluated once per
control period and held, as the simulator and the controller do (without transport delay:
as ``hyperarm simulate`` and a lockstep run). The law *brings the arm back* when, at every
control tick of the last ``dwell_s`` of a horizon of ``horizon_s`` after the law resumes,
the distance

    d = max over the nodes i of max(|q_i - q*_i| [rad], |q_t,i| [rad/s] x 1 s)

is at most ``tolerance``: the arm has settled within the tolerance and stays there. A trial
whose state trips the stepper's divergence guard (in open loop or after) is a failure and
ends there; so does the first tick of the dwell with d above the tolerance. A loop that
needs longer than the horizon to settle counts as not brought back, which errs on the safe
side. The **recovery window** is the longest T (a multiple of the control period, found by
bisection to within ``resolution_s``) after which the law brings the arm back; T = 0 is the
rest point itself, which the certified stable sampled loop keeps. Bisection assumes one
crossing: every T below the window recovers, every T above does not.

The max norm over the nodes does not depend on the grid, and the verdict does not hang on
the numbers: near the window's edge the certified presets settle within 0.01 about 35 s
after the law resumes and recovering trials end near 1e-5, while failing ones run away in
the uniform mode until the divergence guard stops them.

Not applicable when there is no stable rest point to return to: the certificate's loop is
not stable, nor the simulated arm's (plant.*) or the sampled-data loop, no rest point is
found, or holding it needs a moment at or beyond ``tau_limit``. When the arm is still
brought back after the longest open loop searched (``search_range_s``), the window exceeds
the range and is reported as inf, not as that number.

Everything runs on the preset's own compiled stepper (the simulator's dt and control
period), one stepper for every trial.
"""

from dataclasses import dataclass, replace
import math
import time

from hyperarm_control.law.presets import Preset
from hyperarm_control.law.sampled_data import sampled_spectrum, SampledSpectrum
from hyperarm_control.law.stability import Certificate, closed_loop_spectrum, rest_point
from hyperarm_sim.config.loop_settings import LoopSettings
from hyperarm_sim.physics.stepper import ArmState, Trajectory
import numpy as np

SEARCH_RANGE_S = 10.0
"""The longest open loop tried [s]."""
RESOLUTION_S = 0.01
"""Bisection stops when its bracket is this narrow [s] (rounded to control periods)."""
TOLERANCE = 0.01
"""Distance to x* that counts as back [rad, and rad/s over 1 s]."""
HORIZON_S = 60.0
"""Time the law gets after it resumes [s]: 15 time constants of the slowest certified
presets (spectral abscissa -0.25 1/s)."""
DWELL_S = 10.0
"""The last stretch of the horizon in which d must stay within the tolerance at every tick."""
CHUNK_TICKS = 500
"""Ticks per stepper call during the dwell, each recorded and checked."""

RECOVERS, EXCEEDS_RANGE, NO_WINDOW = 'recovers', 'exceeds_range', 'no_window'
NOT_APPLICABLE = 'not_applicable'


@dataclass(frozen=True)
class RecoveryWindow:
    """The recovery window of one preset and how it was found."""

    verdict: str
    """RECOVERS (a window within the range), EXCEEDS_RANGE, NOT_APPLICABLE, or NO_WINDOW
    (from a given start that the law does not bring back even without open loop)."""
    reason: str
    window_s: float | None
    """The longest open loop found to be recovered from [s]; inf beyond the range, None
    when not applicable."""
    bracket: tuple[float, float] | None
    """(recovers, does not) [s]: the window is bracket[0], the boundary lies in between;
    (search_range_s, inf) beyond the range."""
    tolerance: float
    horizon_s: float
    dwell_s: float
    resolution_s: float
    search_range_s: float
    safe_moment: float
    """The moment held in open loop, after the simulator's limit [N m]."""
    control_period: float
    trials: int
    wall_s: float

    def to_dict(self) -> dict:
        """JSON form (``hyperarm certify --json``: ``recovery_window``)."""
        return {
            'verdict': self.verdict, 'reason': self.reason, 'window_s': self.window_s,
            'bracket': None if self.bracket is None else list(self.bracket),
            'tolerance': self.tolerance, 'horizon_s': self.horizon_s,
            'dwell_s': self.dwell_s, 'resolution_s': self.resolution_s,
            'search_range_s': self.search_range_s, 'safe_moment': self.safe_moment,
            'control_period': self.control_period, 'trials': self.trials,
            'wall_s': self.wall_s,
        }


@dataclass(frozen=True)
class Trial:
    """The outcome of one open-loop interval followed by the law."""

    recovered: bool
    why: str
    """'back', 'diverged in open loop', 'diverged', or 'not settled'."""


class RecoveryTrials:
    """Open loop for a number of ticks, then the law: on one stepper, from one start."""

    def __init__(self, preset: Preset, q_star: np.ndarray, start: ArmState | None = None,
                 tolerance: float = TOLERANCE, horizon_s: float = HORIZON_S,
                 dwell_s: float = DWELL_S) -> None:
        if not (0.0 < dwell_s <= horizon_s and math.isfinite(horizon_s)):
            raise ValueError(f'need 0 < dwell_s <= horizon_s < inf (got {dwell_s}, '
                             f'{horizon_s})')
        if not tolerance > 0.0:
            raise ValueError(f'tolerance must be > 0 (got {tolerance})')
        limit, self.safe_moment = actuator(preset)
        self.stepper = preset.stepper
        self.steps_per_tick = preset.sim.steps_per_tick
        self.period = preset.sim.control_period
        law = preset.law.feedback
        self.feedback = replace(law, limit=min(law.limit, limit))
        self.q_star = np.asarray(q_star, dtype=float)
        self.start = ArmState(self.q_star, np.zeros_like(self.q_star)) if start is None \
            else start.copy()
        self.tolerance = tolerance
        self.dwell_ticks = max(1, round(dwell_s / self.period))
        self.settle_ticks = max(0, round(horizon_s / self.period) - self.dwell_ticks)
        self._record = Trajectory(CHUNK_TICKS, self.q_star.size)
        self.count = 0

    def distance(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return d of the module's definition for one state or for rows of states."""
        return np.maximum(np.max(np.abs(q - self.q_star), axis=-1),
                          np.max(np.abs(v), axis=-1))

    def __call__(self, open_ticks: int) -> Trial:
        """Hold the safe moment for ``open_ticks`` control periods, then run the law."""
        self.count += 1
        state, spt = self.start.copy(), self.steps_per_tick
        if self.stepper.hold(state, open_ticks, spt, self.safe_moment).diverged:
            return Trial(False, 'diverged in open loop')
        if self.stepper.advance(state, self.settle_ticks, spt, self.feedback).diverged:
            return Trial(False, 'diverged')
        record, left = self._record, self.dwell_ticks
        while left > 0:
            record.count = 0
            step = self.stepper.advance(state, min(left, CHUNK_TICKS), spt, self.feedback,
                                        record)
            left -= step.ticks
            if step.diverged:
                return Trial(False, 'diverged')
            if np.any(self.distance(record.q[:record.count], record.v[:record.count])
                      > self.tolerance):
                return Trial(False, 'not settled')
        if self.distance(state.q, state.v) > self.tolerance:
            return Trial(False, 'not settled')
        return Trial(True, 'back')


def actuator(preset: Preset) -> tuple[float, float]:
    """Return the simulator's tau_limit and its safe moment after that limit [N m]."""
    loop = LoopSettings.from_values(preset.values)
    limit = loop.tau_limit
    return limit, max(-limit, min(limit, loop.safe_moment))


def applicability(preset: Preset, certificate: Certificate | None = None,
                  sampled: SampledSpectrum | None = None) -> tuple[np.ndarray | None, str]:
    """Return (q*, '') where a stable rest point exists to return to, else (None, why)."""
    law, plant = preset.law, preset.plant_model
    spectrum = certificate.spectrum if certificate is not None \
        else closed_loop_spectrum(preset.model, law)
    if not (spectrum.unstable_modes == 0 and spectrum.abscissa < 0.0):
        return None, (f'the closed loop is not certified stable (spectral abscissa '
                      f'{spectrum.abscissa:+.4g} 1/s, {spectrum.unstable_modes} unstable '
                      'eigenvalues): there is no rest point to return to')
    if plant is not preset.model:
        own = closed_loop_spectrum(plant, law)
        if not (own.unstable_modes == 0 and own.abscissa < 0.0):
            return None, (f'the simulated arm (plant.*) is not stable under this law '
                          f'(spectral abscissa {own.abscissa:+.4g} 1/s)')
    q_star = rest_point(plant, law)
    if q_star is None:
        return None, 'the simulated arm has no rest point under this law'
    sampled = sampled_spectrum(preset) if sampled is None else sampled
    if not sampled.stable:
        return None, (f'the sampled-data loop (law held for {sampled.period:g} s) is not '
                      f'stable (spectral radius {sampled.spectral_radius:.6g})')
    tau_star = float(law.feedback.unclipped(q_star, np.zeros_like(q_star)))
    limit = min(law.gains.tau_limit, actuator(preset)[0])
    if abs(tau_star) >= limit:
        return None, (f'the rest point needs |tau*| = {abs(tau_star):.4g} N m, at or beyond '
                      f'tau_limit {limit:g} N m')
    return q_star, ''


def recovery_window(preset: Preset, certificate: Certificate | None = None,
                    sampled: SampledSpectrum | None = None, start: ArmState | None = None,
                    search_range_s: float = SEARCH_RANGE_S, resolution_s: float = RESOLUTION_S,
                    tolerance: float = TOLERANCE, horizon_s: float = HORIZON_S,
                    dwell_s: float = DWELL_S) -> RecoveryWindow:
    """
    Find ``preset``'s recovery window by bisection (see the module's definition).

    ``certificate`` and ``sampled`` may be passed when already computed (``hyperarm
    certify`` has them). ``start`` replaces the rest point as the state the open loop
    starts from (the arm is still to be brought back to x*), e.g. the preset's initial
    state, which the simulator holds the safe moment from before the first command with
    ``start: immediately``; T = 0 is then a trial too.
    """
    if not (search_range_s > 0.0 and resolution_s > 0.0 and math.isfinite(search_range_s)):
        raise ValueError('search_range_s and resolution_s must be finite and > 0')
    begin = time.perf_counter()
    period = preset.sim.control_period
    fixed = {'tolerance': tolerance, 'horizon_s': horizon_s, 'dwell_s': dwell_s,
             'resolution_s': resolution_s, 'search_range_s': search_range_s,
             'safe_moment': actuator(preset)[1], 'control_period': period}
    q_star, why = applicability(preset, certificate, sampled)
    if q_star is None:
        return RecoveryWindow(NOT_APPLICABLE, why, None, None, trials=0,
                              wall_s=time.perf_counter() - begin, **fixed)
    trial = RecoveryTrials(preset, q_star, start, tolerance, horizon_s, dwell_s)
    top = max(1, math.ceil(search_range_s / period - 1e-9))
    step = max(1, round(resolution_s / period))

    def seconds(ticks: int) -> float:
        return round(ticks * period, 9)

    def done(verdict: str, reason: str, window: float, bracket: tuple[float, float]
             ) -> RecoveryWindow:
        return RecoveryWindow(verdict, reason, window, bracket, trials=trial.count,
                              wall_s=time.perf_counter() - begin, **fixed)

    last = trial(top)
    if last.recovered:
        return done(EXCEEDS_RANGE, f'brought back after the longest open loop searched, '
                    f'{seconds(top):g} s: the window exceeds the range', math.inf,
                    (seconds(top), math.inf))
    if start is not None and not trial(0).recovered:
        return done(NO_WINDOW, 'not brought back from this start even without open loop',
                    0.0, (0.0, 0.0))
    lo, hi, failure = 0, top, last.why
    while hi - lo > step:
        mid = (lo + hi) // 2
        outcome = trial(mid)
        if outcome.recovered:
            lo = mid
        else:
            hi, failure = mid, outcome.why
    return done(RECOVERS, f'brought back after {seconds(lo):g} s of open loop, not after '
                f'{seconds(hi):g} s ({failure})', seconds(lo), (seconds(lo), seconds(hi)))
