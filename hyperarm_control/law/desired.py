# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The desired shape q_d(s) = amplitude cos(wavenumber s) of Section 4."""

from dataclasses import dataclass

from hyperarm_sim.errors import require_finite
from hyperarm_sim.physics.grid import Grid
import numpy as np


@dataclass(frozen=True)
class DesiredShape:
    """q_d(s) = amplitude cos(wavenumber s); q_d'(0) = 0 as (2.3) requires."""

    amplitude: float = 1.8
    """[rad]"""
    wavenumber: float = 1.5
    """[1/m]"""

    def __post_init__(self) -> None:
        object.__setattr__(self, 'amplitude',
                           require_finite('desired.amplitude', self.amplitude))
        object.__setattr__(self, 'wavenumber',
                           require_finite('desired.wavenumber', self.wavenumber))

    def sample(self, grid: Grid) -> np.ndarray:
        """q_d at the nodes."""
        return self.amplitude * np.cos(self.wavenumber * grid.s)

    def tip_moment(self, bending_stiffness: float, length: float) -> float:
        """EI q_d'(l): the tip moment (2.3) that q_d's own boundary slope demands [N m]."""
        return -bending_stiffness * self.amplitude * self.wavenumber \
            * np.sin(self.wavenumber * length)
