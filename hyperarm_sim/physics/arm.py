# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Physical constants of the arm, equation (2.1): I_rho q_tt = EI q_ss - b q_t + c q - h(q)."""

from dataclasses import asdict, dataclass, replace
import math
from typing import ClassVar

from hyperarm_sim.config.typed import param, Settings
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.gravity import GRAVITY_MODELS


@dataclass(frozen=True)
class ArmParams(Settings):
    """
    Constants of the planar continuum arm (SI units, per unit arc length where noted).

    The defaults are the arm of the default preset, params/gravity.yaml: a node started without
    a params file runs a closed loop that is certified stable (test_params.py checks that the
    two agree). Section 4 of the paper is params/paper_section4.yaml.
    """

    PREFIX: ClassVar[str] = 'arm.'

    length: float = param(1.0, 'arm length l [m]', above=0.0)
    inertia_density: float = param(1.0, 'rotational inertia density I_rho [kg m]', above=0.0)
    bending_stiffness: float = param(1.5, 'bending stiffness EI [N m^2]', above=0.0)
    damping: float = param(0.5, 'equivalent damping b [N m s/rad per m]; Section 4 of the '
                           'paper uses -0.5, which feeds energy in')
    elastic: float = param(3.375, 'elastic coefficient c [N m/rad per m]; destabilising when '
                           '> 0 (Section 4 of the paper uses 15)')
    rho_g: float = param(2.0, 'gravity load density rho g [N/m]; eta = rho_g l bounds h, '
                         '(2.4)', at_least=0.0)
    gravity_model: str = param('sine', "gravity model h(q): 'none', or 'sine' for "
                               'h = rho_g (l - s) sin q', choices=tuple(sorted(GRAVITY_MODELS)))

    @property
    def eta(self) -> float:
        """Gravity bound eta = rho g L of (2.4)."""
        return self.rho_g * self.length

    @property
    def wave_speed(self) -> float:
        """sqrt(EI / I_rho) [m/s], the speed of bending waves; sets the CFL limit."""
        return math.sqrt(self.bending_stiffness / self.inertia_density)

    def net_elastic(self, lam: float) -> float:
        """
        Return c - lam EI [N m/rad per m]: the elastic term left on a shape with q_ss = -lam q.

        The one place this difference is taken: the gain conditions use it with the output's
        lambda, the equilibrium check of q_d = A cos(k s) with lam = k^2.
        """
        return self.elastic - lam * self.bending_stiffness


@dataclass(frozen=True)
class PlantOverrides(Settings):
    """
    The simulated arm where it differs from arm.*, the constants the controller's law uses.

    Only the simulator reads these (they live in its own params-file section), so a run can
    put a law designed for one arm on another: the plant whose constants are known only
    roughly. Unset (nan, or '' for the gravity model) takes the arm.* value. The length stays
    the arm's: the law's weighted output is defined on the same grid as the plant.
    """

    PREFIX: ClassVar[str] = 'plant.'

    inertia_density: float = param(math.nan, "the plant's I_rho [kg m]; nan: arm.inertia_density",
                                   above=0.0, unset=True)
    bending_stiffness: float = param(math.nan, "the plant's EI [N m^2]; nan: "
                                     'arm.bending_stiffness', above=0.0, unset=True)
    damping: float = param(math.nan, "the plant's b [N m s/rad per m]; nan: arm.damping",
                           unset=True)
    elastic: float = param(math.nan, "the plant's c [N m/rad per m]; nan: arm.elastic",
                           unset=True)
    rho_g: float = param(math.nan, "the plant's rho g [N/m]; nan: arm.rho_g", at_least=0.0,
                         unset=True)
    gravity_model: str = param('', "the plant's gravity model; '': arm.gravity_model",
                               choices=('',) + tuple(sorted(GRAVITY_MODELS)), unset=True)

    def changes(self) -> dict[str, float | str]:
        """Return the overrides that are set, by ArmParams field name."""
        return {name: value for name, value in asdict(self).items()
                if value == value and value != ''}  # nan != nan: unset

    def apply(self, arm: ArmParams) -> ArmParams:
        """Return ``arm`` with the overrides that are set."""
        changes = self.changes()
        plant = replace(arm, **changes) if changes else arm
        if 'rho_g' in changes and plant.gravity_model == 'none':
            raise ParameterError('plant.rho_g', "changes nothing while the plant's gravity "
                                 "model is 'none' (set plant.gravity_model too)", self.rho_g)
        return plant
