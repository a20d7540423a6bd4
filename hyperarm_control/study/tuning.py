# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Gains for an uncertain arm: the (k1, k2) whose worst closed loop over a box decays fastest.

The objective is the worst-case decay rate, -max over the box's points of the spectral abscissa
of that plant under the nominal law at (k1, k2). The search, in log-gain space, within bounds:

1. the preset's gains on every point, on a coarser search grid: their worst points (the
   corners, or the worst few when there are many) make the active set;
2. a coarse grid of gains on the active set, the preset's own gains among them;
3. Nelder-Mead from the best of them, on the active set; then every point is checked at the
   result, and a point worse than the active set's worst joins it and the search resumes;
4. a tie-break when the objective is flat (several gain pairs within TIE_TOLERANCE of the
   best): the loop's margin is then set by modes the gains cannot move (on the presets: the
   zero dynamics on Re s = -b / (2 I_rho), the structural damping), and among the gains that
   keep the margin within the tolerance, the search takes those with the largest worst-case
   decay rate of the output error e (the exact e-poles, closed form), and among gains with
   the same e rate (to GAIN_WEIGHT per unit of log gain) the smaller ones;
5. the result and the preset's gains are evaluated on every point on the preset's own grid.

The search grid is coarser than the preset's when that is larger (SEARCH_NODES): the searched
gains barely depend on it and each spectrum costs about a quarter as much; both figures are
reported.
"""

from dataclasses import dataclass
import itertools
import math
import time
from typing import Callable

from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.sampled_arm import SEARCH_LEVELS
from hyperarm_control.law.stability import error_dynamics
from hyperarm_control.study.arguments import (DEFAULT_SAMPLES, GAIN_SPAN, MAGNITUDE,
                                              SEARCH_NODES)
from hyperarm_control.study.uncertainty import PlantFamily, UncertaintyBox, worst_case, WorstCase
from hyperarm_sim.config.settings import PDGains
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.model import ArmModel
from hyperarm_sim.physics.stepper import VerletStepper
import numpy as np
from scipy import optimize


GRID_SIZE = 7
"""Gains per axis of the coarse grid (log-spaced over the bounds)."""

SEARCH_EVALUATIONS = 60
"""Objective evaluations per Nelder-Mead run (each takes one spectrum per active point)."""

MAX_ROUNDS = 4
"""Nelder-Mead runs at most, each after the active set has grown by a point."""

MAX_ACTIVE = 9
"""Active points at the start: all corners when they are fewer, else the worst ones."""

TIE_TOLERANCE = 0.005
"""Relative spread of the worst abscissa within which gain pairs count as equally robust."""

LINE_TOLERANCE = 0.02
"""
Relative distance from -b / (2 I_rho) within which a gain-insensitive margin counts as the
structural damping's. Exact on the line when EI and gravity are the law's; an EI or gravity
mismatch moves the zero dynamics off it by about the mismatch's coupling (0.6 % for EI +-10 %
on describing_function), and the tie-break may give up TIE_TOLERANCE more.
"""

GAIN_WEIGHT = 1e-4
"""
In the tie-break, the relative e rate a unit of log gain is worth: among gains whose e rates
differ by less, the smaller gains win, so a flat e rate (an underdamped e whose rate is
(b + k2) / 2 I_rho whatever k1) still gives one answer.
"""

SENSITIVITY_STEP = 0.2
"""Relative gain change of the flatness check at the result."""


@dataclass(frozen=True)
class GainBounds:
    """Closed intervals of k1 and k2, both > 0; an interval of no width fixes that gain."""

    k1: tuple[float, float]
    k2: tuple[float, float]

    def __post_init__(self) -> None:
        for name, (low, high) in (('k1', self.k1), ('k2', self.k2)):
            if not (math.isfinite(low) and math.isfinite(high) and 0.0 < low <= high):
                raise ParameterError(f'--{name}', 'must be LO:HI with 0 < LO <= HI, finite',
                                     f'{low:g}:{high:g}')

    @property
    def log_low(self) -> np.ndarray:
        """Return log(LO) of k1 and k2."""
        return np.log([self.k1[0], self.k2[0]])

    @property
    def log_high(self) -> np.ndarray:
        """Return log(HI) of k1 and k2."""
        return np.log([self.k1[1], self.k2[1]])

    def contains(self, k1: float, k2: float) -> bool:
        """Return whether (k1, k2) lies in the bounds."""
        return bool(self.k1[0] <= k1 <= self.k1[1] and self.k2[0] <= k2 <= self.k2[1])

    def to_dict(self) -> dict:
        """JSON form."""
        return {'k1': list(self.k1), 'k2': list(self.k2)}


def first_moment(preset: Preset, k1: float, k2: float) -> float:
    """
    Return the law's moment at the run's initial state, before the actuator limit [N m].

    The search is linear and knows no actuator: gains that beat the paper's on the worst
    abscissa can ask, at the first step from rest, for a moment far beyond tau_limit.
    """
    state = preset.initial_state()
    return float(preset.replace(k1=k1, k2=k2).law.feedback.unclipped(state.q, state.v))


def default_gain_bounds(gains: PDGains) -> GainBounds:
    """Return [0.01, 10] x the preset's gains (1 stands in for a preset gain of 0)."""
    def span(value: float) -> tuple[float, float]:
        base = value if value > 0.0 else 1.0
        return (GAIN_SPAN[0] * base, GAIN_SPAN[1] * base)
    return GainBounds(span(gains.k1), span(gains.k2))


def parse_gain_range(name: str, text: str) -> tuple[float, float]:
    """Read ``LO:HI`` for the gain ``name``: 0 < LO <= HI, finite; LO = HI fixes the gain."""
    low_text, colon, high_text = str(text).partition(':')
    try:
        low, high = float(low_text), float(high_text)
    except ValueError:
        raise ParameterError(f'--{name}', 'takes LO:HI, two numbers', text) from None
    if not colon or not (math.isfinite(low) and math.isfinite(high) and 0.0 < low <= high):
        raise ParameterError(f'--{name}', 'takes LO:HI with 0 < LO <= HI, finite', text)
    if not (1.0 / MAGNITUDE <= low and high <= MAGNITUDE):
        raise ParameterError(f'--{name}', f'takes LO:HI within [{1.0 / MAGNITUDE:g}, '
                             f'{MAGNITUDE:g}]', text)
    return low, high


def error_rate(family: PlantFamily, point: np.ndarray, law: PDLaw) -> float:
    """
    Return the decay rate of e at ``point``: the slower e-pole of (3.10) under ``law`` [1/s].

    I_rho s^2 + (b + k2) s + (k1 - c + lambda_h EI - eta) = 0 with the plant's constants:
    exact (two eigenvalues of the full loop) with no gravity and EI the law's, the
    coupling-free part of it otherwise.
    """
    return error_dynamics(family.model(point), law).rate


@dataclass(frozen=True)
class TuneResult:
    """The tuned gains, the preset's beside them, and how the search got there."""

    tuned: WorstCase
    """The tuned gains over every point, on the preset's grid."""
    preset: WorstCase
    """The preset's gains over every point, on the preset's grid."""
    bounds: GainBounds
    search_nodes: int
    search_worst_spectral_abscissa: float
    search_preset_worst_spectral_abscissa: float
    worst_e_rate: float
    preset_worst_e_rate: float
    sensitivity: float
    """Largest change of the worst abscissa when k1 or k2 moves by SENSITIVITY_STEP [1/s]."""
    tie_break: str | None
    before_tie_break: tuple[float, float, float]
    """(k1, k2, worst abscissa on the search grid) where the plain minimax search ended."""
    active_points: int
    rounds: int
    evaluations: int
    wall_s: float

    @property
    def k1(self) -> float:
        """Return the tuned k1."""
        return self.tuned.k1

    @property
    def k2(self) -> float:
        """Return the tuned k2."""
        return self.tuned.k2

    @property
    def tolerance(self) -> float:
        """Return the absolute tie tolerance at the tuned worst abscissa [1/s]."""
        return TIE_TOLERANCE * max(abs(self.tuned.worst_spectral_abscissa), 1e-9)

    @property
    def gain_insensitive(self) -> bool:
        """Whether the worst abscissa hardly moves with the gains at the result."""
        return bool(self.sensitivity <= self.tolerance)  # nan (both gains fixed): False

    @property
    def limited_by_structural_damping(self) -> bool:
        """
        Whether the margin is the structural damping's, not the gains'.

        True when the worst abscissa is gain-insensitive and sits, within the tie tolerance,
        on max -b / (2 I_rho) over the box: the line of the zero dynamics.
        """
        line = self.tuned.structural_damping_abscissa
        near = abs(self.tuned.worst_spectral_abscissa - line) <= LINE_TOLERANCE * abs(line)
        return bool(self.gain_insensitive and near)

    @property
    def limit(self) -> str:
        """Return what sets the margin: structural_damping, gain_independent_mode or gains."""
        if math.isnan(self.sensitivity):
            return 'fixed_gains'
        if self.limited_by_structural_damping:
            return 'structural_damping'
        return 'gain_independent_mode' if self.gain_insensitive else 'gains'

    def at_bound(self) -> dict[str, str | None]:
        """Return, per gain, 'lower' or 'upper' when the result sits on that bound."""
        found = {}
        for name, value, (low, high) in (('k1', self.k1, self.bounds.k1),
                                         ('k2', self.k2, self.bounds.k2)):
            edge = None
            if low < high:
                if value <= low * (1.0 + 1e-3):
                    edge = 'lower'
                elif value >= high * (1.0 - 1e-3):
                    edge = 'upper'
            found[name] = edge
        return found

    def to_dict(self) -> dict:
        """JSON form."""
        tuned, preset = self.tuned, self.preset
        return {
            'k1': self.k1,
            'k2': self.k2,
            'worst_spectral_abscissa': tuned.worst_spectral_abscissa,
            'worst_decay_rate': -tuned.worst_spectral_abscissa,
            'worst_point': tuned.worst_point,
            'stable_over_box': tuned.stable_over_box,
            'no_equilibrium': tuned.no_equilibrium,
            'worst_e_rate': self.worst_e_rate,
            'preset_k1': preset.k1,
            'preset_k2': preset.k2,
            'preset_worst_spectral_abscissa': preset.worst_spectral_abscissa,
            'preset_worst_point': preset.worst_point,
            'preset_stable_over_box': preset.stable_over_box,
            'preset_no_equilibrium': preset.no_equilibrium,
            'preset_worst_e_rate': self.preset_worst_e_rate,
            'improvement': preset.worst_spectral_abscissa - tuned.worst_spectral_abscissa,
            'nominal_spectral_abscissa': tuned.nominal_spectral_abscissa,
            'preset_nominal_spectral_abscissa': preset.nominal_spectral_abscissa,
            'limited_by_structural_damping': self.limited_by_structural_damping,
            'structural_damping_abscissa': tuned.structural_damping_abscissa,
            'limit': self.limit,
            'gain_insensitive': self.gain_insensitive,
            'sensitivity': None if math.isnan(self.sensitivity) else self.sensitivity,
            'tie_break': self.tie_break,
            'before_tie_break': {'k1': self.before_tie_break[0],
                                 'k2': self.before_tie_break[1],
                                 'search_worst_spectral_abscissa': self.before_tie_break[2]},
            'tie_tolerance': TIE_TOLERANCE,
            'line_tolerance': LINE_TOLERANCE,
            'at_bound': self.at_bound(),
            'bounds': self.bounds.to_dict(),
            'nodes': tuned.nodes,
            'search_nodes': self.search_nodes,
            'search_worst_spectral_abscissa': self.search_worst_spectral_abscissa,
            'search_preset_worst_spectral_abscissa': self.search_preset_worst_spectral_abscissa,
            'box': tuned.box.to_dict(),
            'points': int(tuned.points.shape[0]),
            'corners': tuned.corners,
            'samples': tuned.samples,
            'seed': tuned.seed,
            'active_points': self.active_points,
            'rounds': self.rounds,
            'evaluations': self.evaluations,
            'wall_s': self.wall_s,
            'refined': None if tuned.refined is None else tuned.refined.to_dict(),
            'notes': list(tuned.box.notes),
        }


class _Search:
    """The minimax search on one grid: objective, active set and its bookkeeping."""

    def __init__(self, family: PlantFamily, points: np.ndarray, bounds: GainBounds) -> None:
        self.family = family
        self.points = points
        self.low, self.high = bounds.log_low, bounds.log_high
        self.bounds_low = np.array([bounds.k1[0], bounds.k2[0]])
        self.bounds_high = np.array([bounds.k1[1], bounds.k2[1]])
        self.free = self.high > self.low
        self.active: list[int] = []
        self._seen: dict[tuple, float] = {}

    def gains(self, x: np.ndarray) -> tuple[float, float]:
        """Return (k1, k2) at the free log-gains ``x``, clipped to the bounds."""
        gains = self.bounds_low.copy()  # a fixed gain is its bound exactly, not exp(log(k))
        gains[self.free] = np.exp(x)
        for edge in (self.bounds_low, self.bounds_high):  # exp(log(HI)) may miss HI by an ulp
            gains = np.where(np.abs(gains - edge) <= 1e-12 * edge, edge, gains)
        k1, k2 = np.clip(gains, self.bounds_low, self.bounds_high)
        return float(k1), float(k2)

    def law(self, x: np.ndarray) -> PDLaw:
        """Return the nominal law at log-gains ``x``."""
        return self.family.law(*self.gains(x))

    def abscissa(self, x: np.ndarray, index: int) -> float:
        """Return the abscissa at point ``index`` and log-gains ``x`` (each pair solved once)."""
        key = (self.gains(x), index)
        if key not in self._seen:
            self._seen[key] = self.family.abscissa(self.points[index], self.law(x))
        return self._seen[key]

    def worst(self, x: np.ndarray) -> float:
        """Return the worst abscissa over the active points at ``x``."""
        return max(self.abscissa(x, i) for i in self.active)

    def everywhere(self, x: np.ndarray) -> np.ndarray:
        """Return the abscissa at every point at ``x``."""
        return np.array([self.abscissa(x, i) for i in range(self.points.shape[0])])

    def e_rate(self, x: np.ndarray) -> float:
        """Return the worst-case decay rate of e over every point at ``x`` (closed form)."""
        law = self.law(x)
        return min(error_rate(self.family, p, law) for p in self.points)

    def nelder_mead(self, objective: Callable[[np.ndarray], float], start: np.ndarray
                    ) -> np.ndarray:
        """Minimise ``objective`` from ``start`` within the log bounds; return the best x."""
        low, high = self.low[self.free], self.high[self.free]
        # A simplex stepping 0.3 in log gain (x1.35) towards the inside of the bounds.
        step = np.where(start + 0.3 <= high, 0.3, -0.3)
        simplex = np.vstack([start] + [start + step[k] * np.eye(start.size)[k]
                                       for k in range(start.size)])
        result = optimize.minimize(objective, start, method='Nelder-Mead',
                                   bounds=list(zip(low, high)),
                                   options={'maxfev': SEARCH_EVALUATIONS, 'xatol': 1e-3,
                                            'fatol': 1e-7, 'initial_simplex': simplex})
        best = np.clip(result.x, low, high)
        return best if objective(best) <= objective(start) else start

    def verified(self, x: np.ndarray, ceiling: float) -> bool:
        """
        Return whether every point at ``x`` is at most ``ceiling``.

        If not, the worst point joins the active set, so that the next search sees it.
        """
        values = self.everywhere(x)
        worst = int(np.argmax(values))
        if values[worst] <= ceiling:
            return True
        if worst not in self.active:
            self.active.append(worst)
        return False


def _initial_active(box: UncertaintyBox, abscissae: np.ndarray) -> list[int]:
    """Return the corners when few, else the MAX_ACTIVE worst points; plus the worst sample."""
    corners = box.corners().shape[0]
    if corners <= MAX_ACTIVE - 1:
        active = list(range(corners))
    else:
        active = [int(i) for i in np.argsort(-abscissae)[:MAX_ACTIVE - 1]]
    worst = int(np.argmax(abscissae))
    if worst not in active:
        active.append(worst)
    return active


def _check_steppable(preset: Preset, box: UncertaintyBox, points: np.ndarray) -> None:
    """Refuse a box whose plants the stepper cannot run at the preset's dt and grid."""
    refused = 0
    for point in points:
        try:
            VerletStepper(ArmModel(box.plant(point), preset.grid), preset.sim.dt)
        except ParameterError:
            refused += 1
    if refused:
        raise ParameterError('--sampled simulator (--as-simulated)',
                             f'the stepper refuses {refused} of '
                             f'{len(points)} plants of the box at dt = {preset.sim.dt:g} s '
                             f'on {preset.grid.nodes} nodes (CFL or damping limit): they '
                             'cannot be simulated; narrow the box or lower dt')


def tune(preset: Preset, box: UncertaintyBox, samples: int = DEFAULT_SAMPLES, seed: int = 0,
         bounds: GainBounds | None = None, search_nodes: int = SEARCH_NODES,
         refine: bool = False, on_evaluation: Callable[[int], object] | None = None,
         as_simulated: bool = False, loop: str | None = None) -> TuneResult:
    """
    Return the gains within ``bounds`` with the largest worst-case decay rate over ``box``.

    The points are the box's corners and ``samples`` seeded samples, as :func:`worst_case`
    takes them; see the module docstring for the search. ``loop`` says whose decay rate
    (hyperarm_control.study.uncertainty.LOOPS): the continuous loop's (the default), the
    arm's sampled-data loop ('arm', converged modal model) or the simulator's ('simulator',
    its stepper at its grid and dt; ``as_simulated`` is the older spelling of it).
    """
    loop = loop or ('simulator' if as_simulated else 'continuous')
    started = time.perf_counter()
    if samples < 0:
        raise ParameterError('--samples', 'must be >= 0', samples)
    bounds = bounds or default_gain_bounds(preset.gains)
    nodes = min(search_nodes, preset.grid.nodes)
    if loop == 'simulator':
        _check_steppable(preset, box, box.points(samples, seed))
    family = PlantFamily(preset, box, nodes, on_evaluation, loop=loop,
                         arm_levels=SEARCH_LEVELS)
    points = box.points(samples, seed)
    search = _Search(family, points, bounds)
    free = search.free
    preset_gains = (preset.gains.k1, preset.gains.k2)

    preset_values = family.abscissae(points, family.law(*preset_gains))
    search.active = _initial_active(box, preset_values)

    axes = [np.linspace(search.low[k], search.high[k], GRID_SIZE) for k in np.flatnonzero(free)]
    candidates = [np.array(x, dtype=float) for x in itertools.product(*axes)]
    if bounds.contains(*preset_gains):
        candidates.append(np.log(np.array(preset_gains))[free])
    scores = [search.worst(x) for x in candidates]
    x = candidates[int(np.argmin(scores))]

    rounds = 0
    while np.any(free) and rounds < MAX_ROUNDS:
        rounds += 1
        x = search.nelder_mead(search.worst, x)
        if search.verified(x, search.worst(x) + 1e-9 * max(1.0, abs(search.worst(x)))):
            break
    best = float(np.max(search.everywhere(x)))
    before = (*search.gains(x), best)

    tolerance = TIE_TOLERANCE * max(abs(best), 1e-9)
    ceiling = best + tolerance
    plateau = [c for c, score in zip(candidates, scores) if score <= ceiling]
    tie_break = None
    if np.any(free) and len(plateau) >= 2:
        # Flat: the margin is set by modes the gains do not move. Keep it (within the
        # tolerance) and make e decay as fast as possible in the worst case.
        tie_break = 'worst-case decay rate of e'

        start = max(plateau, key=search.e_rate)
        start = start if search.worst(start) <= ceiling else x
        weight = GAIN_WEIGHT * max(abs(search.e_rate(start)), 1e-9)

        def tied(z: np.ndarray) -> float:
            excess = search.worst(z) - ceiling
            if excess > 0.0:
                return 1e9 * (1.0 + excess)
            return -search.e_rate(z) + weight * float(np.sum(z))

        for _ in range(MAX_ROUNDS):
            rounds += 1
            candidate = search.nelder_mead(tied, start)
            if search.verified(candidate, ceiling):
                if tied(candidate) <= tied(x):
                    x = candidate
                break
            start = candidate if search.worst(candidate) <= ceiling else x

    k1, k2 = search.gains(x)
    sensitivity = _sensitivity(search, x)
    search_worst = float(np.max(search.everywhere(x)))
    full_grid = PlantFamily(preset, box, None, on_evaluation, loop=loop)
    tuned = worst_case(preset, box, samples, seed, k1=k1, k2=k2, refine=refine,
                       family=full_grid)
    paper = worst_case(preset, box, samples, seed, family=full_grid)
    tuned_law, paper_law = full_grid.law(k1, k2), full_grid.law()
    e_rate = min(error_rate(full_grid, p, tuned_law) for p in points)
    preset_e_rate = min(error_rate(full_grid, p, paper_law) for p in points)
    return TuneResult(tuned, paper, bounds, nodes, search_worst, float(np.max(preset_values)),
                      e_rate, preset_e_rate, sensitivity, tie_break, before,
                      len(search.active),
                      rounds, family.evaluations + full_grid.evaluations,
                      time.perf_counter() - started)


def _sensitivity(search: _Search, x: np.ndarray) -> float:
    """Return the largest change of the active worst abscissa as each free gain moves."""
    if x.size == 0:
        return math.nan  # both gains fixed: nothing to be sensitive to
    here = search.worst(x)
    change = 0.0
    for k in range(x.size):
        for sign in (-1.0, 1.0):
            moved = x.copy()
            moved[k] = np.clip(moved[k] + sign * math.log1p(SENSITIVITY_STEP),
                               search.low[search.free][k], search.high[search.free][k])
            if moved[k] != x[k]:
                change = max(change, abs(search.worst(moved) - here))
    return float(change)
