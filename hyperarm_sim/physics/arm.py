# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Physical constants of the arm, equation (2.1): I_rho q_tt = EI q_ss - b q_t + c q - h(q)."""

from dataclasses import dataclass
import math

from hyperarm_sim.errors import ParameterError, require_finite, require_positive
from hyperarm_sim.physics.gravity import GRAVITY_MODELS


@dataclass(frozen=True)
class ArmParams:
    """Constants of the planar continuum arm (SI units, per unit arc length where noted)."""

    length: float = 1.0
    """l, arm length [m]."""
    inertia_density: float = 1.0
    """I_rho, rotational inertia density [kg m]."""
    bending_stiffness: float = 1.5
    """EI, bending stiffness [N m^2]."""
    damping: float = 0.5
    """b, equivalent damping [N m s / rad per m]; the paper's Section 4 uses -0.5."""
    elastic: float = 15.0
    """c, elastic (destabilising when > 0) coefficient [N m / rad per m]."""
    rho_g: float = 0.0
    """rho g, gravity load density [N m per m^2]; eta = rho_g * length bounds h, (2.4)."""
    gravity_model: str = 'none'
    """Name of the gravity model h(q): 'none' or 'sine'."""

    def __post_init__(self) -> None:
        for name in ('length', 'inertia_density', 'bending_stiffness'):
            object.__setattr__(self, name, require_positive(f'arm.{name}', getattr(self, name)))
        for name in ('damping', 'elastic'):
            object.__setattr__(self, name, require_finite(f'arm.{name}', getattr(self, name)))
        rho_g = require_finite('arm.rho_g', self.rho_g)
        if rho_g < 0.0:
            raise ParameterError('arm.rho_g', 'must be >= 0', self.rho_g)
        object.__setattr__(self, 'rho_g', rho_g)
        if self.gravity_model not in GRAVITY_MODELS:
            known = ', '.join(sorted(GRAVITY_MODELS))
            raise ParameterError('arm.gravity_model', f'must be one of {known}',
                                 self.gravity_model)

    @property
    def eta(self) -> float:
        """Gravity bound eta = rho g L of (2.4)."""
        return self.rho_g * self.length

    @property
    def wave_speed(self) -> float:
        """sqrt(EI / I_rho) [m/s], the speed of bending waves; sets the CFL limit."""
        return math.sqrt(self.bending_stiffness / self.inertia_density)
