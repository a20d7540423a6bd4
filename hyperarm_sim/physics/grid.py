# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Node-centred grid on [0, l] and the one quadrature every part of hyperarm integrates with."""

from dataclasses import dataclass
from functools import cached_property

from hyperarm_sim.errors import ParameterError, require_positive
import numpy as np

MIN_NODES = 5
"""Fewer nodes cannot resolve even the first bending mode with ghost-node boundaries."""


@dataclass(frozen=True)
class Grid:
    """Nodes s_i = i ds, i = 0..nodes-1, with both ends on the grid."""

    length: float
    nodes: int

    def __post_init__(self) -> None:
        object.__setattr__(self, 'length', require_positive('arm.length', self.length))
        if isinstance(self.nodes, bool) or not isinstance(self.nodes, (int, np.integer)):
            raise ParameterError('grid.nodes', 'must be an integer', self.nodes)
        if self.nodes < MIN_NODES:
            raise ParameterError('grid.nodes', f'must be >= {MIN_NODES}', self.nodes)
        object.__setattr__(self, 'nodes', int(self.nodes))

    @cached_property
    def spacing(self) -> float:
        """Node spacing ds [m]."""
        return self.length / (self.nodes - 1)

    @cached_property
    def s(self) -> np.ndarray:
        """Arc length of each node [m]."""
        return np.linspace(0.0, self.length, self.nodes)

    @cached_property
    def weights(self) -> np.ndarray:
        """Trapezoid weights: the inner product in which the discrete Laplacian is symmetric."""
        weights = np.full(self.nodes, self.spacing)
        weights[[0, -1]] *= 0.5
        weights.flags.writeable = False
        return weights

    def integrate(self, values: np.ndarray) -> np.ndarray:
        """Integral over [0, l] along the last axis."""
        return np.asarray(values) @ self.weights

    def norm(self, values: np.ndarray) -> np.ndarray:
        """L2(0, l) norm along the last axis."""
        return np.sqrt(self.integrate(np.square(values)))
