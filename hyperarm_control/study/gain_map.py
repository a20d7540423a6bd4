# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The gain map of ``hyperarm sweep``: stability over the (k1, k2) plane, three ways, and speed.

At every gain pair of a grid (k1-major arrays, ``[i, j]`` at k1[i], k2[j]):

- the spectral abscissa of the full linearised closed loop, exact
  (:func:`hyperarm_control.study.loop_spectrum.abscissa_grid`), of the law on the simulated
  arm (``preset.plant_model``: ``preset.model`` unless plant.* overrides are set);
- whether Theorem 1's hypotheses (3.4)-(3.7) hold. alpha enters (3.6a) and (3.7) only as a
  free positive term, and gamma / beta only through (3.5), so "some alpha, beta, gamma
  exist" is exactly k1 > 0, k2 > 0, (3.4) and k2 > -b (docs/GAIN_MAP.md): closed form, on
  every point, no search. Remark 2's (3.22) k1 > c + eta is kept apart;
- whether the exact error dynamics are stable: b + k2 > 0 and k1 - c + lambda_h EI - eta > 0;
  these and the paper's conditions use the arm the law is designed for (arm.*), as
  ``hyperarm certify`` does;
- the simulated 2 % settling time of e where the loop is stable, on a sub-grid of at most
  ``settling_grid`` points per axis (each run costs milliseconds; docs/GAIN_MAP.md);
- optionally the loop as simulated, the law held for each control period
  (:mod:`hyperarm_control.law.sampled_data`), on a sub-grid: its abscissa can be positive
  where the continuous one is negative.
"""

from dataclasses import dataclass
import math
import sys
import time
from typing import Sequence

from hyperarm_control.law.closed_loop import plant_overrides
from hyperarm_control.law.metrics import settling_time
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.sampled_data import one_period_spectrum
from hyperarm_control.law.stability import rest_point
from hyperarm_control.study.arguments import SETTLING_GRID
from hyperarm_control.study.loop_spectrum import (abscissa_grid, AbscissaGrid,
                                                  closed_loop_abscissa, finite_or_none, law_for)
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.simulate import simulate
import numpy as np
from tqdm import tqdm

SETTLING_BAND = 0.02
"""The settling band, relative to e's largest excursion from its final value (metrics)."""
SETTLING_SPANS = 2.0
"""A run lasts this many times ln(1 / band) / rate: e's slowest mode has then shrunk to
band^2 of its start, so e's last sample stands for its final value."""
SETTLING_MIN_S = 5.0
"""Shortest run [s]."""
SETTLING_MAX_S = 60.0
"""Longest run [s]; a stable point that would need more is left unsimulated (too slow)."""


def gain_axis(name: str, low: float, high: float, count: int) -> np.ndarray:
    """Return ``count`` equally spaced gains from ``low`` to ``high``; raise on a bad range."""
    for value in (low, high):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value):
            raise ParameterError(name, 'bounds must be finite numbers', value)
    if isinstance(count, bool) or not isinstance(count, int) or count < 2:
        raise ParameterError(name, 'needs N >= 2 points', count)
    if not low < high:
        raise ParameterError(name, f'needs LO < HI (got {low:g}:{high:g})')
    return np.linspace(float(low), float(high), count)


@dataclass(frozen=True)
class GainConditions:
    """The closed-form gain conditions on the grid, as margins (> 0 where they hold)."""

    theorem1: np.ndarray
    """min of k1, k2, (3.4) and k2 + b: Theorem 1's hypotheses (3.4)-(3.7)."""
    remark2: np.ndarray
    """min of k1, k2 and (3.22) k1 - c - eta; (3.23) at gamma / beta -> 0 is k2 > 0."""
    error: np.ndarray
    """min of b + k2 and k1 - c + lambda_h EI - eta: the exact error dynamics."""
    theorem1_k1: float
    """(3.4)'s bound c - lambda EI + eta [N m/(rad m)], lambda the paper's (pi / 2l)^2."""
    remark2_k1: float
    """(3.22)'s bound c + eta."""
    error_k1: float
    """The exact bound c - lambda_h EI + eta, lambda_h the grid's."""
    error_k2: float
    """The exact bound -b on k2 (also (3.5)'s weakest)."""


def gain_conditions(preset: Preset, k1s: np.ndarray, k2s: np.ndarray) -> GainConditions:
    """Return the paper's and the exact e conditions at every (k1, k2), vectorised."""
    arm, model, output = preset.arm, preset.model, preset.output
    eta = model.gravity.eta
    k1, k2 = np.meshgrid(np.asarray(k1s, dtype=float), np.asarray(k2s, dtype=float),
                         indexing='ij')
    theorem1_k1 = arm.net_elastic(output.lam_continuous) + eta
    remark2_k1 = arm.net_elastic(0.0) + eta
    error_k1 = arm.net_elastic(output.lam) + eta
    error_k2 = -arm.damping
    signs = np.minimum(k1, k2)
    return GainConditions(
        np.minimum(signs, np.minimum(k1 - theorem1_k1, k2 - error_k2)),
        np.minimum(signs, k1 - remark2_k1),
        np.minimum(k2 - error_k2, k1 - error_k1),
        float(theorem1_k1), float(remark2_k1), float(error_k1), float(error_k2))


@dataclass(frozen=True)
class SettlingMap:
    """Simulated settling times of e on a sub-grid of the gain grid."""

    times: np.ndarray
    """Settling time [s] at each gain pair; nan where unstable, diverged or not simulated."""
    simulated: np.ndarray
    """Where a run was made (the sub-grid's stable points)."""
    stride: tuple[int, int]
    """The sub-grid takes every stride[0]-th k1 and stride[1]-th k2, from the first."""
    too_slow: int
    """Stable sub-grid points whose decay would need a run longer than SETTLING_MAX_S."""
    diverged: int
    """Runs that the stepper's divergence guard stopped."""
    saturated: int
    """Runs that end at the actuator limit although their rest point's moment is inside it:
    chattering (the loop as simulated is unstable, held bounded by the limit), so no
    settling time there. A loop whose rest point needs the limit is not counted."""
    wall_s: float


SATURATED_SHARE = 0.5
"""A run whose moment sits at the actuator limit this share of its second half, while its
rest point's moment is inside the limit, is chattering."""


@dataclass(frozen=True)
class SampledMap:
    """The loop as simulated (the law held for a control period) on a sub-grid of the map."""

    abscissa: np.ndarray
    """ln(one-period spectral radius) / T at each gain pair [1/s]; nan off the sub-grid."""
    stride: tuple[int, int]
    period: float
    """The control period T [s]."""
    edges: tuple[tuple[float, float], ...]
    """(k1, k2) where the sampled abscissa crosses 0 along k2, bisected between sub-grid
    neighbours: the abscissa jumps there as a fast mode leaves the unit circle, so
    interpolating the sub-grid would misplace the edge."""
    wall_s: float


EDGE_TOL = 1e-3
"""Relative width in k2 to which each edge of the sampled map is bisected."""


def sampled_map(preset: Preset, k1s: np.ndarray, k2s: np.ndarray, grid: int = SETTLING_GRID,
                progress: bool | None = None) -> SampledMap:
    """Return the one-period abscissa of the simulated loop on a sub-grid of k1s x k2s."""
    if isinstance(grid, bool) or not isinstance(grid, int) or grid < 1:
        raise ParameterError('sampled_grid', 'must be an integer >= 1', grid)
    start = time.perf_counter()
    stride = (_stride(len(k1s), grid), _stride(len(k2s), grid))
    values = np.full((len(k1s), len(k2s)), math.nan)
    points = [(i, j) for i in range(0, len(k1s), stride[0])
              for j in range(0, len(k2s), stride[1])]
    show = sys.stderr.isatty() if progress is None else progress

    def abscissa(k1: float, k2: float) -> float:
        return one_period_spectrum(preset.stepper, law_for(preset.law, k1, k2),
                                   preset.sim.steps_per_tick, preset.sim.control_period).abscissa

    for i, j in tqdm(points, unit='pair', desc='as simulated', leave=False, disable=not show):
        values[i, j] = abscissa(k1s[i], k2s[j])
    edges = []
    for i in range(0, len(k1s), stride[0]):
        column = range(0, len(k2s), stride[1])
        for j, j_next in zip(column, list(column)[1:]):
            low, high = k2s[j], k2s[j_next]
            stable_low = values[i, j] < 0.0
            if stable_low == (values[i, j_next] < 0.0):
                continue
            while high - low > EDGE_TOL * max(abs(low), abs(high), 1e-12):
                mid = 0.5 * (low + high)
                if (abscissa(k1s[i], mid) < 0.0) == stable_low:
                    low = mid
                else:
                    high = mid
            edges.append((float(k1s[i]), 0.5 * (low + high)))
    return SampledMap(values, stride, preset.sim.control_period, tuple(edges),
                      time.perf_counter() - start)


def _stride(count: int, most: int) -> int:
    return max(1, -(-count // most))


def _rest_moment(preset: Preset, law) -> float:
    """Return the moment at the simulated arm's rest point under ``law``, before the limit."""
    rest = rest_point(preset.plant_model, law)
    if rest is None:
        return math.inf  # no rest point: a run at the limit is not told apart
    return float(law.feedback.unclipped(rest, np.zeros_like(rest)))


def settling_map(preset: Preset, k1s: np.ndarray, k2s: np.ndarray, abscissa: np.ndarray,
                 settling_grid: int = SETTLING_GRID, progress: bool | None = None
                 ) -> SettlingMap:
    """
    Simulate the preset's loop at the stable points of a sub-grid; return e's settling times.

    Each run is the offline closed loop (the preset's stepper, which steps the simulated arm,
    its initial state and actuator limit, the law at that gain pair), as ``hyperarm
    simulate`` runs it, for
    SETTLING_SPANS ln(1 / band) / rate seconds with rate = -abscissa (within
    [SETTLING_MIN_S, SETTLING_MAX_S]); the settling time is metrics.settling_time of its e.
    """
    if isinstance(settling_grid, bool) or not isinstance(settling_grid, int) or \
            settling_grid < 1:
        raise ParameterError('settling_grid', 'must be an integer >= 1', settling_grid)
    start = time.perf_counter()
    stride = (_stride(len(k1s), settling_grid), _stride(len(k2s), settling_grid))
    times = np.full(abscissa.shape, math.nan)
    simulated = np.zeros(abscissa.shape, dtype=bool)
    points = [(i, j) for i in range(0, len(k1s), stride[0])
              for j in range(0, len(k2s), stride[1]) if abscissa[i, j] < 0.0]
    show = sys.stderr.isatty() if progress is None else progress
    too_slow = diverged = saturated = 0
    limit = preset.gains.tau_limit
    law, stepper, initial = preset.law, preset.stepper, preset.initial_state()
    for i, j in tqdm(points, unit='run', desc='settling', leave=False, disable=not show):
        needed = SETTLING_SPANS * math.log(1.0 / SETTLING_BAND) / -abscissa[i, j]
        if needed > SETTLING_MAX_S:
            too_slow += 1
            continue
        point_law = law_for(law, k1s[i], k2s[j])
        run = simulate(stepper, initial, max(SETTLING_MIN_S, needed),
                       preset.sim.steps_per_tick, point_law.feedback, preset.output,
                       point_law.y_desired, progress=False)
        simulated[i, j] = True
        if run.diverged:
            diverged += 1
            continue
        late = run.tau[run.t >= 0.5 * run.t[-1]]
        if np.mean(np.abs(late) >= limit * (1.0 - 1e-12)) > SATURATED_SHARE \
                and abs(_rest_moment(preset, point_law)) < limit:
            saturated += 1  # at the limit although its rest point is not: chattering
            continue
        times[i, j] = settling_time(run.t, run.e, SETTLING_BAND)
    return SettlingMap(times, simulated, stride, too_slow, diverged, saturated,
                       time.perf_counter() - start)


@dataclass(frozen=True)
class GainMap:
    """Everything ``hyperarm sweep`` reports about one preset over one gain grid."""

    source: str
    nodes: int
    grid: AbscissaGrid
    conditions: GainConditions
    settling: SettlingMap | None
    """None with --no-settling."""
    preset_gains: tuple[float, float]
    """The preset's own (k1, k2)."""
    preset_abscissa: float
    """The full loop's abscissa at the preset's own gains [1/s]."""
    wall_s: float
    """Wall time of the abscissa map and the conditions (settling is timed apart) [s]."""
    plant: dict
    """The plant.* constants by which the simulated arm differs from the law's (arm.*)."""
    sampled: SampledMap | None = None
    """The loop as simulated on a sub-grid; None unless asked for."""

    @property
    def k1(self) -> np.ndarray:
        """Return the k1 axis [N m/(rad m)]."""
        return self.grid.k1

    @property
    def k2(self) -> np.ndarray:
        """Return the k2 axis [N m s/(rad m)]."""
        return self.grid.k2

    @property
    def stable(self) -> np.ndarray:
        """Where the full closed loop decays exponentially, abscissa < 0."""
        return self.grid.abscissa < 0.0

    def to_dict(self) -> dict:
        """JSON form: the keys docs/GAIN_MAP.md lists; 2-D lists are k1-major."""
        c, s, rest = self.conditions, self.settling, self.grid.equilibrium_max_abs_q
        data = {
            'params': self.source, 'nodes': self.nodes, 'plant_overrides': self.plant,
            'k1': self.k1.tolist(), 'k2': self.k2.tolist(),
            'spectral_abscissa': self.grid.abscissa.tolist(),
            'wall_s': self.wall_s,
            'method': self.grid.method, 'fallbacks': self.grid.fallbacks,
            'error_bound': finite_or_none(self.grid.error_bound),
            'equilibrium_max_abs_q': None if rest is None else rest.tolist(),
            'paper_conditions_hold': (c.theorem1 > 0.0).tolist(),
            'remark2_holds': (c.remark2 > 0.0).tolist(),
            'error_dynamics_stable': (c.error > 0.0).tolist(),
            'boundaries': {'theorem1_k1': c.theorem1_k1, 'remark2_k1': c.remark2_k1,
                           'error_k1': c.error_k1, 'error_k2': c.error_k2},
            'preset_gains': {'k1': self.preset_gains[0], 'k2': self.preset_gains[1]},
            'preset_abscissa': self.preset_abscissa,
            'settling_time_s': None, 'settling': None,
        }
        if s is not None:
            data['settling_time_s'] = [[finite_or_none(v) for v in row] for row in s.times]
            data['settling'] = {'stride': list(s.stride), 'runs': int(s.simulated.sum()),
                                'too_slow': s.too_slow, 'diverged': s.diverged,
                                'saturated': s.saturated,
                                'band': SETTLING_BAND, 'wall_s': s.wall_s}
        if self.sampled is not None:
            m = self.sampled
            data['sampled_abscissa'] = [[finite_or_none(v) for v in row] for row in m.abscissa]
            data['sampled'] = {'stride': list(m.stride), 'control_period': m.period,
                               'edges': [list(e) for e in m.edges], 'wall_s': m.wall_s}
        return data


def gain_map(preset: Preset, k1s: Sequence[float], k2s: Sequence[float],
             settling: bool = True, settling_grid: int = SETTLING_GRID,
             method: str = 'auto', progress: bool | None = None,
             sampled_grid: int | None = None) -> GainMap:
    """
    Map ``preset``'s closed loop over the gain grid k1s x k2s.

    The plant is the simulated arm (``preset.plant_model``), the law the preset's with the
    gains replaced; the conditions are those of the law's own arm.
    ``method`` is abscissa_grid's ('full' forces eigvals at every point, for comparison).
    With ``sampled_grid``, the loop as simulated is mapped too, on that many gains per axis.
    """
    start = time.perf_counter()
    grid = abscissa_grid(preset.plant_model, preset.law, k1s, k2s, method, progress)
    conditions = gain_conditions(preset, grid.k1, grid.k2)
    wall_s = time.perf_counter() - start
    gains = (preset.gains.k1, preset.gains.k2)
    own = closed_loop_abscissa(preset.plant_model, preset.law)
    settled = settling_map(preset, grid.k1, grid.k2, grid.abscissa, settling_grid,
                           progress) if settling else None
    sampled = None if sampled_grid is None else sampled_map(preset, grid.k1, grid.k2,
                                                            sampled_grid, progress)
    return GainMap(preset.source, preset.grid.nodes, grid, conditions, settled, gains, own,
                   wall_s, plant_overrides(preset), sampled)
