# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
An uncertain arm: a box of plant constants, and the worst closed loop the nominal law meets in it.

The PD law (3.3) is built from the nominal constants, arm.*. The real arm's constants are known
only to lie in a box: each uncertain one in an interval, ``NAME=P%`` (nominal +- P %) or
``NAME=LO:HI``. The box is sampled at all its corners plus seeded uniform samples, and at each
point the full closed-loop spectrum of that plant under the nominal law is taken. The worst
point is the one with the largest spectral abscissa.

Why the full spectrum: with EI or the gravity load of the plant different from the law's, the
base term -EI w_s(0) q(t, 0) of (3.3) no longer cancels the plant's own, and e couples to the
rest of the shape; the error dynamics (3.10) are then not closed, and only the spectrum speaks
for the loop. With only c, b or I_rho uncertain the split into the two e-poles and the
gain-independent zero dynamics stays exact (docs/ROBUSTNESS.md).

A sampled box is not a proof: between the points the loop may be worse than at any of them.
"""

from dataclasses import dataclass, field, replace
import itertools
import math
from typing import Callable, Sequence

from hyperarm_control.law.output import OutputFunctional
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import rest_point
from hyperarm_control.study.arguments import ALIASES, DEFAULT_SAMPLES, MAGNITUDE
from hyperarm_control.study.loop_spectrum import closed_loop_abscissa
from hyperarm_sim.config.typed import checked, parameters
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.arm import ArmParams
from hyperarm_sim.physics.grid import Grid
from hyperarm_sim.physics.model import ArmModel
import numpy as np
from scipy import optimize


ALIAS_OF: dict[str, str] = {dotted: alias for alias, dotted in ALIASES.items()}

FIXED_REASONS: dict[str, str] = {
    'arm.length': "cannot be uncertain: the law's weighting w(s) and the grid are built on "
                  'the nominal length',
    'arm.gravity_model': 'cannot be uncertain: it is a choice of model, not a constant',
}


REFINE_EVALUATIONS = 40
"""Spectra the optional local refinement of the worst point may take (Nelder-Mead)."""

_ARM_SPECS = {p.name: p for p in parameters(ArmParams)}


def plant_abscissa(plant_model: ArmModel, law: PDLaw) -> float:
    """
    Return the spectral abscissa of ``plant_model`` under ``law`` [1/s], exactly and fast.

    The one place this study evaluates a closed loop: the exact split or the certified secular
    solve of :mod:`hyperarm_control.study.loop_spectrum`, equal to
    ``closed_loop_spectrum(plant_model, law).abscissa`` (the tests check it against that).
    """
    return closed_loop_abscissa(plant_model, law)


def has_equilibrium(plant_model: ArmModel, law: PDLaw) -> bool:
    """
    Return whether the plant has a rest point under ``law`` (without the actuator limit).

    :func:`closed_loop_spectrum` linearises at q_d when there is none; that spectrum then
    describes no rest point, and the point is counted and reported.
    """
    return rest_point(plant_model, law) is not None


def _number(text: str, what: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ParameterError('--uncertainty', f'{what} must be a number', spec) from None
    if not math.isfinite(value):
        raise ParameterError('--uncertainty', f'{what} must be finite', spec)
    if abs(value) > MAGNITUDE:
        raise ParameterError('--uncertainty', f'{what} must be of magnitude at most '
                             f'{MAGNITUDE:g}', spec)
    return value


@dataclass(frozen=True)
class UncertainSpec:
    """One ``NAME=P%`` or ``NAME=LO:HI`` as typed, before the nominal value is known."""

    name: str
    """Dotted parameter name (arm.damping)."""
    text: str
    percent: float | None = None
    low: float | None = None
    high: float | None = None

    @property
    def alias(self) -> str:
        """Return the short name (b for arm.damping)."""
        return ALIAS_OF[self.name]

    def interval(self, nominal: float) -> tuple[float, float]:
        """Return (low, high) about ``nominal``."""
        if self.percent is None:
            return float(self.low), float(self.high)
        spread = abs(nominal) * self.percent / 100.0
        return nominal - spread, nominal + spread


def parse_uncertainty(text: str) -> UncertainSpec:
    """
    Read one ``NAME=P%`` (nominal +- P %) or ``NAME=LO:HI`` (absolute bounds).

    NAME is an alias (c, EI, b, rho_g, I_rho) or the dotted arm.* name. An absolute range is
    checked against the parameter's own rule here; a percentage needs the nominal value and
    is checked by :func:`build_box`.
    """
    name, sep, raw = str(text).partition('=')
    name, raw = name.strip(), raw.strip()
    if not sep or not name or not raw:
        raise ParameterError('--uncertainty', 'takes NAME=P% or NAME=LO:HI', text)
    dotted = ALIASES.get(name, name)
    if f'arm.{dotted}' in FIXED_REASONS:  # 'length' for 'arm.length'
        dotted = f'arm.{dotted}'
    if dotted in FIXED_REASONS:
        raise ParameterError(f'--uncertainty {name}', FIXED_REASONS[dotted])
    if dotted not in ALIAS_OF:
        known = ', '.join(f'{a} ({d})' for a, d in ALIASES.items())
        raise ParameterError(f'--uncertainty {name}', f'is not an uncertain constant; known: '
                             f'{known}')
    if raw.endswith('%'):
        percent = _number(raw[:-1], 'P in NAME=P%', text)
        if percent < 0.0:
            raise ParameterError('--uncertainty', 'P in NAME=P% must be >= 0', text)
        return UncertainSpec(dotted, text, percent=percent)
    low_text, colon, high_text = raw.partition(':')
    if not colon:
        raise ParameterError('--uncertainty', 'takes NAME=P% or NAME=LO:HI', text)
    low = _number(low_text, 'LO in NAME=LO:HI', text)
    high = _number(high_text, 'HI in NAME=LO:HI', text)
    if low > high:
        raise ParameterError('--uncertainty', 'LO must be <= HI in NAME=LO:HI', text)
    for value in (low, high):
        _check_arm_value(dotted, value, text)
    return UncertainSpec(dotted, text, low=low, high=high)


def _check_arm_value(dotted: str, value: float, text: str) -> None:
    spec = _ARM_SPECS[dotted]
    try:
        checked(dotted, spec.kind, spec.spec, value)
    except ParameterError as err:
        raise ParameterError('--uncertainty', f'{text} reaches {dotted} = {value:g}, but '
                             f'{dotted} {err.rule}') from None


@dataclass(frozen=True)
class Interval:
    """One uncertain constant: its nominal value and the interval it may take."""

    name: str
    nominal: float
    low: float
    high: float

    @property
    def alias(self) -> str:
        """Return the short name (EI for arm.bending_stiffness)."""
        return ALIAS_OF[self.name]

    @property
    def field(self) -> str:
        """Return the ArmParams field name (bending_stiffness)."""
        return self.name.removeprefix('arm.')

    @property
    def width(self) -> float:
        """Return high - low."""
        return self.high - self.low


@dataclass(frozen=True)
class UncertaintyBox:
    """The plant constants that are uncertain, each in its interval; the rest are nominal."""

    arm: ArmParams
    """The nominal constants: the law's, and the plant's where they are not uncertain."""
    intervals: tuple[Interval, ...]
    notes: tuple[str, ...] = ()
    """What the user should know about how the box was read (a % of a zero nominal, ...)."""

    @property
    def aliases(self) -> tuple[str, ...]:
        """Return the short names, in the order the points' columns have them."""
        return tuple(i.alias for i in self.intervals)

    @property
    def low(self) -> np.ndarray:
        """Return the lower bounds, one per interval."""
        return np.array([i.low for i in self.intervals])

    @property
    def high(self) -> np.ndarray:
        """Return the upper bounds, one per interval."""
        return np.array([i.high for i in self.intervals])

    @property
    def nominal(self) -> np.ndarray:
        """Return the nominal point."""
        return np.array([i.nominal for i in self.intervals])

    @property
    def free(self) -> np.ndarray:
        """Return which intervals have a width (the box's own dimensions)."""
        return self.high > self.low

    def corners(self) -> np.ndarray:
        """Return the 2^d corners, one row each; d counts the intervals of nonzero width."""
        choices = [(i.low, i.high) if i.width > 0.0 else (i.low,) for i in self.intervals]
        return np.array(list(itertools.product(*choices)), dtype=float).reshape(
            -1, len(self.intervals))

    def samples(self, count: int, seed: int) -> np.ndarray:
        """Return ``count`` uniform samples in the box from numpy's default_rng(``seed``)."""
        rng = np.random.default_rng(seed)
        return rng.uniform(self.low, self.high, size=(count, len(self.intervals)))

    def points(self, samples: int, seed: int) -> np.ndarray:
        """
        Return the corners, then ``samples`` seeded uniform samples: the points evaluated.

        A box of no width is one point: its samples would all repeat it.
        """
        if not np.any(self.free):
            return self.corners()
        return np.vstack([self.corners(), self.samples(samples, seed)])

    def plant(self, point: Sequence[float]) -> ArmParams:
        """Return the plant's constants at ``point``; ArmParams checks them."""
        return replace(self.arm, **{i.field: float(v) for i, v in zip(self.intervals, point)})

    def describe(self, point: Sequence[float]) -> dict[str, float]:
        """Return ``point`` by alias (EI -> value)."""
        return {i.alias: float(v) for i, v in zip(self.intervals, point)}

    def describe_dotted(self, point: Sequence[float]) -> dict[str, float]:
        """Return ``point`` by dotted name (arm.bending_stiffness -> value)."""
        return {i.name: float(v) for i, v in zip(self.intervals, point)}

    def to_dict(self) -> dict[str, list[float]]:
        """Return the box, alias -> [low, high]."""
        return {i.alias: [i.low, i.high] for i in self.intervals}


def build_box(arm: ArmParams, specs: Sequence[UncertainSpec]) -> UncertaintyBox:
    """
    Return the box of ``specs`` about the nominal ``arm``, or raise ParameterError.

    Refused: no specs, a constant given twice, rho_g uncertain while the gravity model is
    'none' (it would change nothing), and a range whose end makes the arm invalid.
    """
    if not specs:
        raise ParameterError('--uncertainty', 'needs at least one NAME=P% or NAME=LO:HI')
    seen: dict[str, str] = {}
    intervals, notes = [], []
    for spec in specs:
        if spec.name in seen:
            raise ParameterError('--uncertainty', f'{spec.alias} is given twice '
                                 f'({seen[spec.name]} and {spec.text})')
        seen[spec.name] = spec.text
        if spec.name == 'arm.rho_g' and arm.gravity_model == 'none':
            raise ParameterError('--uncertainty', f'{spec.text}: rho_g acts only through a '
                                 "gravity model, and arm.gravity_model is 'none' (set it, "
                                 'e.g. --set arm.gravity_model=sine)')
        nominal = float(getattr(arm, spec.name.removeprefix('arm.')))
        low, high = spec.interval(nominal)
        for value in (low, high):
            _check_arm_value(spec.name, value, spec.text)
        if spec.percent is not None and nominal == 0.0 and spec.percent > 0.0:
            notes.append(f'{spec.text}: the nominal {spec.alias} is 0, so +-{spec.percent:g} % '
                         f'of it is no range; give {spec.alias}=LO:HI for one')
        if not low <= nominal <= high:
            notes.append(f'{spec.text}: the nominal {spec.alias} = {nominal:g} lies outside '
                         f'[{low:g}, {high:g}]')
        intervals.append(Interval(spec.name, nominal, low, high))
    return UncertaintyBox(arm, tuple(intervals), tuple(notes))


LOOPS = ('continuous', 'arm', 'simulator')
"""Which loop a family evaluates: the continuous one (the certificate's spectrum), the arm's
sampled-data loop (the law held for a control period, converged modal model,
hyperarm_control/law/sampled_arm.py), or the simulator's (one control period of its stepper on
its grid and dt, hyperarm_control/law/sampled_data.py)."""


class PlantFamily:
    """
    The plants of one box on one grid, and the nominal law at any gains.

    Counts every closed loop it evaluates, and reports each one to ``on_evaluation`` (a
    progress bar's update) when given. ``loop`` (one of LOOPS) says which loop a point's
    abscissa is that of. For 'simulator' it is +inf where the preset's dt breaks the plant's
    CFL or damping limit (the stepper refuses it). For 'arm' it is the finest refinement
    level's (of ``arm_levels``, by default every level of the refinement); whether that has
    converged is for the final check (:func:`arm_worst_case`) to say. ``as_simulated`` is
    the older spelling of loop='simulator'.
    """

    def __init__(self, preset: Preset, box: UncertaintyBox, nodes: int | None = None,
                 on_evaluation: Callable[[int], object] | None = None,
                 as_simulated: bool = False, loop: str | None = None,
                 arm_levels: Sequence[int] | None = None) -> None:
        loop = loop or ('simulator' if as_simulated else 'continuous')
        if loop not in LOOPS:
            raise ValueError(f'loop must be one of {LOOPS}')
        self.preset = preset
        self.box = box
        self.loop = loop
        self.as_simulated = loop == 'simulator'
        own = nodes is None or nodes == preset.grid.nodes
        self.grid = preset.grid if own else Grid(preset.arm.length, nodes)
        self.output = preset.output if own else OutputFunctional(self.grid)
        self.on_evaluation = on_evaluation
        self.evaluations = 0
        self._models: dict[tuple[float, ...], ArmModel] = {}
        self._laws: dict[tuple[float, float], PDLaw] = {}
        self._arms: dict[int, object] = {}
        self.arm_levels = arm_levels

    @property
    def nodes(self) -> int:
        """Return the grid's node count."""
        return self.grid.nodes

    def law(self, k1: float | None = None, k2: float | None = None) -> PDLaw:
        """Return the nominal law of (3.3) on this grid at k1, k2 (the preset's if None)."""
        gains = self.preset.gains
        k1 = gains.k1 if k1 is None else float(k1)
        k2 = gains.k2 if k2 is None else float(k2)
        if self.grid is self.preset.grid and (k1, k2) == (gains.k1, gains.k2):
            return self.preset.law
        key = (k1, k2)
        if key not in self._laws:
            if len(self._laws) > 256:  # a search visits each gain pair only a few times
                self._laws.clear()
            self._laws[key] = PDLaw(self.preset.arm, self.output, self.preset.desired,
                                    replace(gains, k1=k1, k2=k2))
        return self._laws[key]

    def model(self, point: Sequence[float]) -> ArmModel:
        """Return the plant at ``point`` on this grid (built once per point)."""
        key = tuple(float(v) for v in point)
        if key not in self._models:
            self._models[key] = ArmModel(self.box.plant(key), self.grid)
        return self._models[key]

    def abscissa(self, point: Sequence[float], law: PDLaw) -> float:
        """Return the spectral abscissa of the plant at ``point`` under ``law`` [1/s]."""
        return self._count(self._loop_abscissa(self.model(point), law))

    def arm_spectrum(self, model: ArmModel, law: PDLaw):
        """Return the arm's converged sampled-data loop of ``model`` under ``law``."""
        from hyperarm_control.law.sampled_arm import SampledArm
        key = id(model)
        if key not in self._arms:
            if len(self._arms) > 256:
                self._arms.clear()
            self._arms[key] = SampledArm(model, self.preset.sim.control_period,
                                         self.arm_levels)
        return self._arms[key].spectrum(law)

    def _loop_abscissa(self, model: ArmModel, law: PDLaw) -> float:
        if self.loop == 'continuous':
            return plant_abscissa(model, law)
        if self.loop == 'arm':
            return self.arm_spectrum(model, law).abscissa
        from hyperarm_control.law.sampled_data import one_period_spectrum
        from hyperarm_sim.physics.stepper import VerletStepper
        sim = self.preset.sim
        try:
            stepper = VerletStepper(model, sim.dt)
        except ParameterError:  # dt past this plant's CFL or damping limit: it cannot be run
            return math.inf
        return one_period_spectrum(stepper, law, sim.steps_per_tick, sim.control_period).abscissa

    def abscissae(self, points: np.ndarray, law: PDLaw) -> np.ndarray:
        """Return the spectral abscissa at each row of ``points``."""
        return np.array([self.abscissa(p, law) for p in points])

    def nominal_abscissa(self, law: PDLaw) -> float:
        """Return the spectral abscissa of the nominal arm (the law's own) under ``law``."""
        return self._count(self._loop_abscissa(self.nominal_model(), law))

    def nominal_model(self) -> ArmModel:
        """Return the nominal arm on this grid (the preset's own model on its own grid)."""
        if self.grid is self.preset.grid:
            return self.preset.model
        return ArmModel(self.preset.arm, self.grid)

    def _count(self, value: float) -> float:
        self.evaluations += 1
        if self.on_evaluation is not None:
            self.on_evaluation(1)
        return value


@dataclass(frozen=True)
class Refinement:
    """The worst point after a few Nelder-Mead steps inside the box, from the sampled worst."""

    spectral_abscissa: float
    point: dict[str, float]
    evaluations: int

    def to_dict(self) -> dict:
        """JSON form."""
        return {'spectral_abscissa': self.spectral_abscissa, 'point': self.point,
                'evaluations': self.evaluations}


@dataclass(frozen=True)
class WorstCase:
    """The worst closed loop over the evaluated points of a box, under one law."""

    box: UncertaintyBox
    k1: float
    k2: float
    nodes: int
    samples: int
    seed: int
    points: np.ndarray = field(repr=False)
    """The evaluated points, corners first, one row each (columns as box.aliases)."""
    abscissae: np.ndarray = field(repr=False)
    """The spectral abscissa at each point [1/s]."""
    corners: int
    nominal_spectral_abscissa: float
    no_equilibrium: int
    """Points where the plant has no rest point under the law (linearised at q_d there)."""
    refined: Refinement | None = None

    @property
    def worst_index(self) -> int:
        """Return the row of the worst point."""
        return int(np.argmax(self.abscissae))

    @property
    def worst_spectral_abscissa(self) -> float:
        """Return the largest spectral abscissa over the evaluated points [1/s]."""
        return float(self.abscissae[self.worst_index])

    @property
    def worst_point(self) -> dict[str, float]:
        """Return the plant's uncertain constants at the worst point, by alias."""
        return self.box.describe(self.points[self.worst_index])

    @property
    def structural_damping_abscissa(self) -> float:
        """
        Return max over the points of -b / (2 I_rho) [1/s].

        With no gravity and EI as the law assumes, the zero dynamics have pairs on
        Re s = -b / (2 I_rho) whatever the gains, so no gains make the worst abscissa smaller;
        otherwise it is a reference line, not a bound.
        """
        rates = [-(a.damping / (2.0 * a.inertia_density))
                 for a in map(self.box.plant, self.points)]
        return float(max(rates))

    @property
    def stable_over_box(self) -> bool:
        """Whether every evaluated point (and the refined one) is exponentially stable."""
        worst = self.worst_spectral_abscissa
        if self.refined is not None:
            worst = max(worst, self.refined.spectral_abscissa)
        return bool(worst < 0.0 and self.no_equilibrium == 0)

    def to_dict(self) -> dict:
        """JSON form."""
        return {
            'worst_spectral_abscissa': self.worst_spectral_abscissa,
            'worst_point': self.worst_point,
            'worst_point_parameters': self.box.describe_dotted(self.points[self.worst_index]),
            'nominal_spectral_abscissa': self.nominal_spectral_abscissa,
            'best_spectral_abscissa': float(np.min(self.abscissae)),
            'stable_over_box': self.stable_over_box,
            'unstable_points': int(np.sum(~(self.abscissae < 0.0))),
            'structural_damping_abscissa': self.structural_damping_abscissa,
            'points': int(self.points.shape[0]),
            'corners': self.corners,
            'samples': self.samples,
            'seed': self.seed,
            'no_equilibrium': self.no_equilibrium,
            'box': self.box.to_dict(),
            'nominal': self.box.describe(self.box.nominal),
            'k1': self.k1,
            'k2': self.k2,
            'nodes': self.nodes,
            'refined': None if self.refined is None else self.refined.to_dict(),
            'notes': list(self.box.notes),
        }


def refine_worst(family: PlantFamily, law: PDLaw, start: np.ndarray,
                 evaluations: int = REFINE_EVALUATIONS) -> tuple[float, np.ndarray, int]:
    """
    Climb from ``start`` to a worse point inside the box by Nelder-Mead; return (abscissa, point).

    The search runs on the box's free dimensions scaled to [0, 1], clipped to the box, and
    keeps the start if it finds nothing worse. Also returns the spectra it took.
    """
    box = family.box
    free = box.free
    if not np.any(free):
        return family.abscissa(start, law), start, 1
    low, width = box.low[free], (box.high - box.low)[free]
    start_u = (start[free] - low) / width

    def point(u: np.ndarray) -> np.ndarray:
        full = start.copy()
        full[free] = low + np.clip(u, 0.0, 1.0) * width
        return full

    before = family.evaluations
    # A simplex that steps into the box: the sampled worst is often a corner.
    step = np.where(start_u > 0.5, -0.1, 0.1)
    simplex = np.vstack([start_u] + [start_u + step[k] * np.eye(free.sum())[k]
                                     for k in range(free.sum())])
    result = optimize.minimize(lambda u: -family.abscissa(point(u), law), start_u,
                               method='Nelder-Mead', bounds=[(0.0, 1.0)] * int(free.sum()),
                               options={'maxfev': evaluations, 'initial_simplex': simplex,
                                        'xatol': 1e-4, 'fatol': 1e-9})
    best = point(result.x)
    return float(-result.fun), best, family.evaluations - before


def worst_case(preset: Preset, box: UncertaintyBox, samples: int = DEFAULT_SAMPLES,
               seed: int = 0, *, k1: float | None = None, k2: float | None = None,
               refine: bool = False, nodes: int | None = None,
               family: PlantFamily | None = None,
               on_evaluation: Callable[[int], object] | None = None) -> WorstCase:
    """
    Return the worst closed loop over the corners and ``samples`` seeded samples of ``box``.

    The law is the preset's (3.3), nominal constants, at gains k1, k2 (the preset's if None),
    on the preset's grid or on ``nodes`` nodes. With ``refine``, a few Nelder-Mead steps look
    for a worse point near the sampled worst; the sampled worst stays the reported baseline.
    """
    if samples < 0:
        raise ParameterError('--samples', 'must be >= 0', samples)
    family = family or PlantFamily(preset, box, nodes, on_evaluation)
    law = family.law(k1, k2)
    points = box.points(samples, seed)
    abscissae = family.abscissae(points, law)
    nominal = family.nominal_abscissa(law)
    missing = sum(not has_equilibrium(family.model(p), law) for p in points)
    refined = None
    if refine:
        worst = points[int(np.argmax(abscissae))]
        value, point, used = refine_worst(family, law, worst)
        refined = Refinement(max(value, float(np.max(abscissae))), box.describe(point), used)
    return WorstCase(box, law.gains.k1, law.gains.k2, family.nodes, samples, seed, points,
                     abscissae, int(box.corners().shape[0]), nominal, int(missing), refined)


def sampled_worst_case(preset: Preset, worst: WorstCase) -> dict:
    """
    Return the loop as simulated at every point of ``worst``, at its gains, as JSON.

    The worst case and the search use the continuous spectrum; the simulator and the nodes
    hold the law for a control period, which can destabilise a loop the continuous spectrum
    calls stable (hyperarm_control/law/sampled_data.py). This checks the result the way the
    simulator will run it: one control period of its stepper, on its grid and dt, on each
    plant of the box, the same plants (box.plant) as the search's. It speaks for the
    simulator, not for the arm: :func:`arm_worst_case` does.
    """
    family = PlantFamily(preset, worst.box, None, loop='simulator')
    law = family.law(worst.k1, worst.k2)
    values = np.array([family.abscissa(point, law) for point in worst.points])
    ran = np.isfinite(values)
    index = int(np.argmax(np.where(ran, values, -np.inf))) if ran.any() else 0
    return {'loop': 'simulator', 'nodes': preset.grid.nodes, 'dt': preset.sim.dt,
            'control_period': preset.sim.control_period,
            'worst_abscissa': float(values[index]) if ran.any() else None,
            'worst_point': worst.box.describe(worst.points[index]) if ran.any() else None,
            'unstable_points': int(np.sum(values[ran] >= 0.0)),
            'points': int(ran.sum()), 'refused': int((~ran).sum())}


def arm_worst_case(preset: Preset, worst: WorstCase,
                   family: PlantFamily | None = None) -> dict:
    """
    Return the arm's sampled-data loop at every point of ``worst``, at its gains, as JSON.

    The law held for the preset's control period on each plant of the box, on the converged
    modal model (hyperarm_control/law/sampled_arm.py). A point counts as stable or unstable
    only when its refinement has converged clear of 0; the others are counted as
    unconverged (marginal ones among them), and the box gets no verdict while any is.
    """
    family = family or PlantFamily(preset, worst.box, None, loop='arm')
    law = family.law(worst.k1, worst.k2)
    found = [family.arm_spectrum(family.model(point), law) for point in worst.points]
    values = np.array([f.abscissa for f in found])
    verdicts = [f.verdict for f in found]
    index = int(np.nanargmax(values)) if np.isfinite(values).any() else 0
    unstable = verdicts.count('unstable')
    undecided = len(verdicts) - unstable - verdicts.count('stable')
    verdict = 'unconverged' if undecided else ('unstable' if unstable else 'stable')
    return {'loop': 'arm', 'model': 'modal Galerkin, exact hold',
            'control_period': preset.sim.control_period,
            'worst_abscissa': float(values[index]) if np.isfinite(values[index]) else None,
            'worst_point': worst.box.describe(worst.points[index]),
            'worst_converged': found[index].converged,
            'verdict': verdict, 'unstable_points': unstable,
            'stable_points': verdicts.count('stable'), 'unconverged_points': undecided,
            'points': len(found),
            'modes': found[index].levels[-1].modes,
            'largest_change': _finite_or_none(max(
                (f.change for f in found if not math.isnan(f.change)), default=math.nan)),
            'tolerance_rule': found[index].to_dict()['tolerance_rule']}


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
