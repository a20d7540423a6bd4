# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Method-of-lines semi-discretisation of (2.1)-(2.3).

Second-order node-centred differences; the ghost node q_{-1} = q_1 carries q_s(0) = 0 and the
ghost q_{N} = q_{N-2} + 2 ds tau / EI carries EI q_s(l) = tau. With trapezoid weights W the
discrete Laplacian L is W-symmetric, so the discrete output y = w^T W q obeys the same
second-order dynamics as the continuous one (see hyperarm_control.law.output).

    I_rho q_tt = EI L q + c q - h(q) - b q_t + (2 / ds) e_N tau
"""

from hyperarm_sim.physics.arm import ArmParams
from hyperarm_sim.physics.feedback import LinearFeedback
from hyperarm_sim.physics.gravity import gravity_load, GRAVITY_MODELS, GravityModel
from hyperarm_sim.physics.grid import Grid
import numba
import numpy as np


@numba.njit(cache=True)
def free_acceleration(q, laplacian, elastic, inv_inertia, gravity_kind, profile, h, out):
    """
    (EI L q + c q - h(q)) / I_rho into ``out``: everything but damping and the tendon.

    h is the form ``gravity_kind`` names: the model's own, or gravity.FAST_SINE when the
    stepper calls this (compiled in; :mod:`hyperarm_sim.physics` caches every kernel by a
    hash of all its sources).
    """
    gravity_load(gravity_kind, q, profile, h)
    last = q.shape[0] - 1
    out[0] = (2.0 * laplacian * (q[1] - q[0]) + elastic * q[0] - h[0]) * inv_inertia
    for i in range(1, last):
        out[i] = (laplacian * (q[i - 1] - 2.0 * q[i] + q[i + 1]) + elastic * q[i] - h[i]) \
            * inv_inertia
    out[last] = (2.0 * laplacian * (q[last - 1] - q[last]) + elastic * q[last] - h[last]) \
        * inv_inertia


class ArmModel:
    """The semi-discrete arm: acceleration, its Jacobians and its equilibria."""

    def __init__(self, arm: ArmParams, grid: Grid) -> None:
        if abs(grid.length - arm.length) > 1e-12 * arm.length:
            raise ValueError('grid.length must equal arm.length')
        self.arm = arm
        self.grid = grid
        self.gravity: GravityModel = GRAVITY_MODELS[arm.gravity_model](
            arm.rho_g, arm.length, grid.s)
        ds = grid.spacing
        self.laplacian_coefficient = arm.bending_stiffness / ds**2
        self.inv_inertia = 1.0 / arm.inertia_density
        self.damping_rate = arm.damping / arm.inertia_density
        self.tendon_gain = 2.0 / (ds * arm.inertia_density)
        """Acceleration of the tip node per unit tip moment, from the ghost node."""

    @classmethod
    def build(cls, arm: ArmParams, nodes: int) -> 'ArmModel':
        """Model of ``arm`` on ``nodes`` equally spaced nodes."""
        return cls(arm, Grid(arm.length, nodes))

    @property
    def nodes(self) -> int:
        """Count of grid nodes."""
        return self.grid.nodes

    @property
    def cfl_limit(self) -> float:
        """Largest stable explicit step ds / sqrt(EI / I_rho) [s]."""
        return self.grid.spacing / self.arm.wave_speed

    def kernel_args(self) -> tuple:
        """Arguments of :func:`free_acceleration` after ``q``, minus the two buffers."""
        return (self.laplacian_coefficient, self.arm.elastic, self.inv_inertia,
                self.gravity.kind, self.gravity.profile)

    def free_acceleration(self, q: np.ndarray) -> np.ndarray:
        """(EI L q + c q - h(q)) / I_rho."""
        q = np.ascontiguousarray(q, dtype=float)
        out = np.empty_like(q)
        free_acceleration(q, *self.kernel_args(), np.empty_like(q), out)
        return out

    def tendon_input(self) -> np.ndarray:
        """d(q_tt)/d(tau): nonzero only at the tip node."""
        b = np.zeros(self.nodes)
        b[-1] = self.tendon_gain
        return b

    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: float) -> np.ndarray:
        """q_tt of the semi-discrete system."""
        acc = self.free_acceleration(q) - self.damping_rate * np.asarray(v, dtype=float)
        acc[-1] += self.tendon_gain * tau
        return acc

    def rhs(self, t: float, x: np.ndarray, feedback: LinearFeedback) -> np.ndarray:
        """First-order form x = [q, q_t] for generic ODE solvers (``scipy.integrate``)."""
        q, v = x[:self.nodes], x[self.nodes:]
        return np.concatenate([v, self.acceleration(q, v, float(feedback(q, v)))])

    def laplacian(self) -> np.ndarray:
        """Dense L with homogeneous ghost nodes (the tendon enters through tendon_input)."""
        n = self.nodes
        lap = (np.diag(np.full(n - 1, 1.0), -1) + np.diag(np.full(n, -2.0))
               + np.diag(np.full(n - 1, 1.0), 1))
        lap[0, 1] = lap[-1, -2] = 2.0
        return lap / self.grid.spacing**2

    def stiffness(self, q: np.ndarray | None = None) -> np.ndarray:
        """Jacobian of free_acceleration at q (at 0 when q is None)."""
        q = np.zeros(self.nodes) if q is None else q
        jac = self.arm.bending_stiffness * self.laplacian()
        jac[np.diag_indices(self.nodes)] += self.arm.elastic - self.gravity.slope(q)
        return jac * self.inv_inertia

    def closed_loop_matrix(self, feedback: LinearFeedback, q: np.ndarray) -> np.ndarray:
        """Jacobian of x = [q, q_t] -> x_t under ``feedback``, ignoring the actuator limit."""
        n = self.nodes
        b = self.tendon_input()
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n] = self.stiffness(q) + np.outer(b, feedback.gain_q)
        a[n:, n:] = np.outer(b, feedback.gain_v) - self.damping_rate * np.eye(n)
        return a

    def equilibrium(self, feedback: LinearFeedback, guess: np.ndarray | None = None
                    ) -> np.ndarray:
        """Shape q* at rest under ``feedback`` (without its limit); raises if none is found."""
        b = self.tendon_input()

        def residual(q: np.ndarray) -> np.ndarray:
            return self.free_acceleration(q) + b * float(feedback.unclipped(q, 0.0 * q))

        def jacobian(q: np.ndarray) -> np.ndarray:
            return self.stiffness(q) + np.outer(b, feedback.gain_q)

        q0 = np.zeros(self.nodes) if guess is None else np.asarray(guess, dtype=float)
        if self.gravity.name == 'none':  # affine: one linear solve
            return np.linalg.solve(jacobian(q0), -residual(np.zeros(self.nodes)))
        # Imported here: scipy.optimize costs every process a third of a second at start,
        # and the simulator never solves for a rest point.
        from scipy import optimize
        solution = optimize.root(residual, q0, jac=jacobian, method='hybr')
        # hybr reports 'not making good progress' once its steps reach round-off, as they do
        # at once when the load is nearly affine (rho_g -> 0): judge by the residual too.
        start = float(np.max(np.abs(residual(q0))))
        if not (solution.success
                or np.max(np.abs(residual(solution.x))) <= 1e-10 * max(start, 1.0)):
            raise RuntimeError(f'no equilibrium found: {solution.message}')
        return solution.x

    def energy(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """
        Kinetic plus bending energy, 1/2 I_rho |q_t|_W^2 + 1/2 EI |q_s|^2 [J].

        The bending part is -1/2 EI q^T W L q, the exact discrete counterpart of
        1/2 EI int q_s^2 ds. Elastic, gravity and tendon work are not included.
        """
        w = self.grid.weights
        stiff = -self.arm.bending_stiffness * (w[:, None] * self.laplacian())
        q, v = np.asarray(q), np.asarray(v)
        kinetic = 0.5 * self.arm.inertia_density * np.sum(w * v * v, axis=-1)
        bending = 0.5 * np.einsum('...i,ij,...j->...', q, stiff, q)
        return kinetic + bending
