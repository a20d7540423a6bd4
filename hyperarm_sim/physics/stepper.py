# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Fixed-dt time stepping of the semi-discrete arm.

The Störmer–Verlet (velocity form) step splits the damping between its two half kicks:
explicit in the first, implicit in the second. The step is then an explicit damping
half-step, an undamped Verlet step, and an implicit damping half-step. The Verlet part keeps
the modified energy 1/2|v|_M^2 + 1/2 q^T (K - dt^2/4 K M^-1 K) q exactly, and each damping
half-step only shrinks |v| when b >= 0, so the discrete energy cannot grow (see the tests).
With b = 0 the scheme is time-reversible and second order.

The moment is held for one control period ("tick") of ``steps_per_tick`` steps, as a
digital controller's zero-order hold would, and the law is evaluated in the compiled loop.

A sine load is stepped with the vectorised sine of :mod:`hyperarm_sim.physics.fast_sine`
(within its ERROR_ULP ulp of the true sine); ``exact_load=True`` steps libm's, the reference.
"""

from dataclasses import dataclass, field
import math
from typing import Protocol

from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.fast_sine import core_excess, scaled_sine_checked
from hyperarm_sim.physics.feedback import FASTMATH, feedback_moment, LinearFeedback
from hyperarm_sim.physics.gravity import FAST_SINE, gravity_load, stepping_kind
from hyperarm_sim.physics.model import ArmModel, free_acceleration
import numba
import numpy as np

DIVERGENCE_BOUND = 1.0e6
"""A state with sqrt(sum q_i^2 + q_t,i^2) above this is a blow-up; the run stops there."""


@dataclass
class ArmState:
    """Slope q [rad] and slope rate q_t [rad/s] at every node, and the time t [s]."""

    q: np.ndarray
    v: np.ndarray
    t: float = 0.0

    def __post_init__(self) -> None:
        self.q = np.array(self.q, dtype=float)
        self.v = np.array(self.v, dtype=float)
        if self.q.ndim != 1 or self.q.shape != self.v.shape:
            raise ValueError('q and v must be 1-D arrays of one length')
        if not (np.isfinite(self.q).all() and np.isfinite(self.v).all()):
            raise ValueError('initial state must be finite')

    def copy(self) -> 'ArmState':
        """Return an independent copy."""
        return ArmState(self.q.copy(), self.v.copy(), self.t)


@dataclass
class Trajectory:
    """Preallocated record of (t, q, q_t, tau) at every ``every``-th control tick."""

    capacity: int
    nodes: int
    every: int = 1
    t: np.ndarray = field(init=False)
    q: np.ndarray = field(init=False)
    v: np.ndarray = field(init=False)
    tau: np.ndarray = field(init=False)
    count: int = 0

    def __post_init__(self) -> None:
        self.t = np.empty(self.capacity)
        self.q = np.empty((self.capacity, self.nodes))
        self.v = np.empty((self.capacity, self.nodes))
        self.tau = np.empty(self.capacity)

    def append(self, t: float, q: np.ndarray, v: np.ndarray, tau: float) -> None:
        """Record one sample (copies q and v)."""
        self.t[self.count], self.tau[self.count] = t, tau
        self.q[self.count], self.v[self.count] = q, v
        self.count += 1

    def trimmed(self) -> 'Trajectory':
        """Cut the buffers to the filled part (views)."""
        self.t, self.q, self.v, self.tau = (a[:self.count] for a in
                                            (self.t, self.q, self.v, self.tau))
        self.capacity = self.count
        return self


@dataclass(frozen=True)
class Advance:
    """What one call to ``advance`` did."""

    ticks: int
    diverged: bool
    tau: float
    """The moment applied during the last tick [N m]."""


class Stepper(Protocol):
    """A fixed-step integrator of the arm."""

    model: ArmModel
    dt: float

    def advance(self, state: ArmState, ticks: int, steps_per_tick: int,
                feedback: LinearFeedback, record: Trajectory | None = None) -> Advance:
        """Advance ``state`` in place by ``ticks`` control periods."""


@numba.njit(cache=True, fastmath=FASTMATH, inline='always')
def _closing_kick(q, v, acc, h, loaded, half_lap, half_elastic, half_load, inv_half, implicit):
    """Set acc to free_acceleration(q), with the load h if ``loaded``; give v its second kick."""
    # half * acc[i], with acc = free_acceleration(q): the Laplacian written out
    last = q.shape[0] - 1
    for i in range(1, last):
        half_acc = half_lap * (q[i - 1] - 2.0 * q[i] + q[i + 1]) + half_elastic * q[i]
        if loaded:
            half_acc -= half_load * h[i]
        acc[i] = half_acc * inv_half
        v[i] = (v[i] + half_acc) * implicit
    for i in (0, last):
        other = 1 if i == 0 else last - 1
        half_acc = 2.0 * half_lap * (q[other] - q[i]) + half_elastic * q[i]
        if loaded:
            half_acc -= half_load * h[i]
        acc[i] = half_acc * inv_half
        v[i] = (v[i] + half_acc) * implicit


@numba.njit(cache=True, fastmath=FASTMATH)
def _run(q, v, acc, h, ticks, steps_per_tick, dt, laplacian, elastic, inv_inertia, kind,
         profile, tendon_gain, damping_rate, offset, gain_q, gain_v, limit, bound,
         record_every, rec_q, rec_v, rec_tau, rec_start):
    # Loops are fused so each step streams q, v and acc once: kick and drift, then the
    # new acceleration and the closing kick. acc holds free_acceleration(q) between steps.
    n = q.shape[0]
    last = n - 1
    half = 0.5 * dt
    explicit = 1.0 - half * damping_rate
    implicit = 1.0 / (1.0 + half * damping_rate)
    half_lap = half * laplacian * inv_inertia
    half_elastic = half * elastic * inv_inertia
    half_load = half * inv_inertia
    inv_half = 1.0 / half
    free_acceleration(q, laplacian, elastic, inv_inertia, kind, profile, h, acc)
    rec = rec_start
    tau = offset
    for tick in range(ticks):
        tau = feedback_moment(offset, gain_q, gain_v, limit, q, v)
        if record_every > 0 and tick % record_every == 0:
            for i in range(n):  # element loops: slice assignment allocates views
                rec_q[rec, i] = q[i]
                rec_v[rec, i] = v[i]
            rec_tau[rec] = tau
            rec += 1
        kick = half * tendon_gain * tau
        for _ in range(steps_per_tick):
            for i in range(n):
                v[i] = explicit * v[i] + half * acc[i]
            v[last] += kick
            if kind == FAST_SINE:
                # The sine's range check rides on the drift, which streams q anyway.
                beyond = 0.0
                for i in range(n):
                    q[i] += dt * v[i]
                    beyond += core_excess(q[i])
                scaled_sine_checked(q, profile, h, beyond)
            else:
                for i in range(n):
                    q[i] += dt * v[i]
                if kind != 0:
                    gravity_load(kind, q, profile, h)
            # Literal flags: each call inlines to a loop without the branch; a branch on kind
            # inside the loop would cost every node of every step.
            if kind == 0:
                _closing_kick(q, v, acc, h, False, half_lap, half_elastic, half_load, inv_half,
                              implicit)
            else:
                _closing_kick(q, v, acc, h, True, half_lap, half_elastic, half_load, inv_half,
                              implicit)
            v[last] += kick * implicit
        # A sum of squares vectorises (a running max does not) and still turns inf or NaN
        # into a failed comparison.
        size = 0.0
        for i in range(n):
            size += q[i] * q[i] + v[i] * v[i]
        if not size <= bound * bound:
            return tick + 1, rec, True, tau
    return ticks, rec, False, tau


def _check_nodes(name: str, shape: tuple[int, ...], nodes: int) -> None:
    """Raise ValueError unless ``shape`` is (nodes,): one value per node of the model."""
    if shape != (nodes,):
        raise ValueError(f'{name} must have shape ({nodes},), one value per node of the model,'
                         f' not {shape}')


def _cache_aligned(count: int, nodes: int) -> list[np.ndarray]:
    """Return ``count`` zeroed arrays of ``nodes`` floats, each starting a 64-byte line."""
    stride = -(-nodes // 8) * 8
    block = np.zeros(count * stride + 8)
    first = (-block.ctypes.data % 64) // 8
    return [block[first + k * stride:first + k * stride + nodes] for k in range(count)]


class VerletStepper:
    """Störmer–Verlet with semi-implicit damping; explicit, so dt must respect the CFL limit."""

    def __init__(self, model: ArmModel, dt: float, exact_load: bool = False) -> None:
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) \
                or dt <= 0.0:
            raise ParameterError('dt', 'must be a finite number > 0', dt)
        if dt >= model.cfl_limit:
            raise ParameterError(
                'dt', f'must be below the CFL limit ds/sqrt(EI/I_rho) = {model.cfl_limit:.6g} s'
                f' for {model.nodes} nodes', dt)
        if dt * model.damping_rate >= 2.0:
            raise ParameterError(
                'dt', f'must satisfy dt * b / I_rho < 2 (dt < {2.0 / model.damping_rate:.6g}'
                ' s) for the explicit damping half-kick', dt)
        self.model = model
        self.dt = float(dt)
        self.exact_load = bool(exact_load)
        """Step the gravity load with libm's sine rather than the vectorised one."""
        # The kernel streams these arrays every step, and where numpy happens to place a
        # state's arrays (their offsets within cache lines) changes the cost of a step from
        # one process to the next. Work copies, each starting a cache line, fix it.
        self._q, self._v, self._acc, self._load, self._profile, self._gain_q, self._gain_v = \
            _cache_aligned(7, model.nodes)
        self._no_record = np.empty((1, model.nodes))
        self._zero_gain = np.zeros(model.nodes)

    def _steps(self, state: ArmState, ticks: int, steps_per_tick: int, offset: float,
               gain_q: np.ndarray, gain_v: np.ndarray, limit: float, every: int,
               rec_q: np.ndarray, rec_v: np.ndarray, rec_tau: np.ndarray, start: int
               ) -> tuple[int, int, bool, float]:
        """Run the kernel on work copies of ``state`` and the gains; copy the state back."""
        model = self.model
        # The work copies would broadcast a length-1 array to every node, and a state of the
        # wrong size would run every tick before failing at the copy back.
        for name, array in (('state.q', state.q), ('state.v', state.v),
                            ('feedback.gain_q', gain_q), ('feedback.gain_v', gain_v)):
            _check_nodes(name, np.shape(array), model.nodes)
        laplacian, elastic, inv_inertia, kind, profile = model.kernel_args()
        if not self.exact_load:
            kind = stepping_kind(kind)
        q, v = self._q, self._v
        q[:], v[:] = state.q, state.v
        self._profile[:], self._gain_q[:], self._gain_v[:] = profile, gain_q, gain_v
        result = _run(
            q, v, self._acc, self._load, int(ticks), int(steps_per_tick), self.dt, laplacian,
            elastic, inv_inertia, kind, self._profile, model.tendon_gain, model.damping_rate,
            float(offset), self._gain_q, self._gain_v, float(limit), DIVERGENCE_BOUND, every,
            rec_q, rec_v, rec_tau, start)
        state.q[:], state.v[:] = q, v
        return result

    @property
    def cfl_number(self) -> float:
        """Courant number dt sqrt(EI / I_rho) / ds; the scheme is stable below 1."""
        return self.dt / self.model.cfl_limit

    def advance(self, state: ArmState, ticks: int, steps_per_tick: int = 1,
                feedback: LinearFeedback | None = None, record: Trajectory | None = None
                ) -> Advance:
        """
        Advance ``state`` in place by ``ticks`` control periods of ``steps_per_tick`` steps.

        The moment is evaluated from ``feedback`` at the start of each tick and held.
        ``record`` (if given) receives the state and moment at every ``record.every``-th
        tick, before the tick is taken. Stops early, with ``diverged``, on a blow-up.
        """
        model = self.model
        if feedback is None:
            feedback = LinearFeedback.constant(0.0, model.nodes)
        if record is None:
            rec_q = rec_v = self._no_record
            rec_tau, every, start = self._no_record[0], 0, 0
        else:
            needed = record.count + -(-ticks // record.every)
            if needed > record.capacity:
                raise ValueError('trajectory buffer too small for this advance')
            # The kernel writes a value for every node into a row, without bounds checks.
            for name, array in (('record.q', record.q), ('record.v', record.v)):
                _check_nodes(f'a row of {name}', np.shape(array)[1:], model.nodes)
            rec_q, rec_v, rec_tau = record.q, record.v, record.tau
            every, start = record.every, record.count
        done, rec_end, diverged, tau = self._steps(
            state, ticks, steps_per_tick, feedback.offset, feedback.gain_q, feedback.gain_v,
            feedback.limit, every, rec_q, rec_v, rec_tau, start)
        if record is not None:
            tick_period = steps_per_tick * self.dt
            record.t[start:rec_end] = state.t + tick_period * every * np.arange(rec_end - start)
            record.count = rec_end
        state.t += done * steps_per_tick * self.dt
        return Advance(int(done), bool(diverged), float(tau))

    def hold(self, state: ArmState, ticks: int, steps_per_tick: int, tau: float) -> Advance:
        """Advance ``state`` by ``ticks`` control periods under the constant moment ``tau``."""
        done, _, diverged, _ = self._steps(
            state, ticks, steps_per_tick, tau, self._zero_gain, self._zero_gain, math.inf, 0,
            self._no_record, self._no_record, self._no_record[0], 0)
        state.t += done * steps_per_tick * self.dt
        return Advance(int(done), bool(diverged), float(tau))
