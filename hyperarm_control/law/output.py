# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The weighted output (2.5) y = int_0^l w q ds with w = sin(pi s / 2l).

y is taken with the grid's trapezoid quadrature, the one the simulator, the controller and
the analysis share. On that grid w is an exact eigenvector of the discrete Laplacian away
from s = 0, so summation by parts gives, exactly for the semi-discrete arm,

    w^T W L q = w_s(0)_h q_0 - lambda_h y,
    lambda_h = 4 sin^2(k ds / 2) / ds^2,  w_s(0)_h = sin(k ds) / ds,  k = pi / 2l,

the discrete form of (3.9) with (2.6). lambda_h and w_s(0)_h converge to the paper's
lambda = k^2 and w_s(0) = k at O(ds^2); the PD law uses the discrete values so that its
cancellation of the q(t, 0) term is exact on the simulated arm.
"""

from dataclasses import dataclass
from functools import cached_property
import math

from hyperarm_sim.physics.grid import Grid
import numpy as np


@dataclass(frozen=True)
class OutputFunctional:
    """y(q) = int w q ds on ``grid``, and the constants of (2.6) that go with it."""

    grid: Grid

    @property
    def wavenumber(self) -> float:
        """Wavenumber k = pi / 2l of w = sin(k s) [1/m]."""
        return math.pi / (2.0 * self.grid.length)

    @cached_property
    def weight(self) -> np.ndarray:
        """w(s) at the nodes."""
        w = np.sin(self.wavenumber * self.grid.s)
        w[-1] = 1.0  # sin(pi/2) exactly: the tip moment enters y with weight w(l) = 1
        w.flags.writeable = False
        return w

    @cached_property
    def kernel(self) -> np.ndarray:
        """Quadrature weight times w: y = kernel . q."""
        kernel = self.grid.weights * self.weight
        kernel.flags.writeable = False
        return kernel

    @property
    def lam(self) -> float:
        """lambda_h, the discrete eigenvalue with w_ss = -lambda w (2.6a) [1/m^2]."""
        ds = self.grid.spacing
        return (2.0 * math.sin(0.5 * self.wavenumber * ds) / ds) ** 2

    @property
    def base_slope(self) -> float:
        """w_s(0)_h, the discrete slope of w at the base [1/m]."""
        ds = self.grid.spacing
        return math.sin(self.wavenumber * ds) / ds

    @property
    def lam_continuous(self) -> float:
        """Paper's lambda = (pi / 2l)^2, the limit of lam as ds -> 0."""
        return self.wavenumber ** 2

    def __call__(self, q: np.ndarray) -> np.ndarray:
        """Integrate w q along the last axis of q (also the rate: y_t = output(q_t))."""
        return np.asarray(q) @ self.kernel
