# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Presets: a validated parameter set, and the model, stepper and law it builds."""

from dataclasses import dataclass
from functools import cached_property
from typing import Any, Iterable, Mapping

from hyperarm_control.law.output import OutputFunctional
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_sim.config.params import (coerce, defaults, parse_override, plant_params,
                                        read_params_file, resolve_preset)
from hyperarm_sim.config.settings import DesiredShape, GridSettings, PDGains, SimSettings
from hyperarm_sim.physics.arm import ArmParams
from hyperarm_sim.physics.grid import Grid
from hyperarm_sim.physics.model import ArmModel
from hyperarm_sim.physics.stepper import ArmState, VerletStepper


def _changes(changes: Mapping[str, Any]) -> dict[str, Any]:
    """Return keyword changes as schema values: '__' stands for '.', values coerced."""
    names = {key: key.replace('__', '.') for key in changes}
    return {names[key]: coerce(names[key], value) for key, value in changes.items()}


@dataclass(frozen=True)
class Preset:
    """A validated parameter set; building it checks every rule."""

    values: Mapping[str, Any]
    source: str = '<defaults>'

    def __post_init__(self) -> None:
        self.stepper  # noqa: B018 - builds and validates everything, CFL limit included
        self.law  # noqa: B018

    @classmethod
    def load(cls, spec: str, overrides: Iterable[str] = ()) -> 'Preset':
        """Read a params file (path or preset name) and apply ``NAME=VALUE`` overrides."""
        path = resolve_preset(spec)
        values = defaults()
        values.update(read_params_file(path))
        values.update(parse_override(text) for text in overrides)
        return cls(values, str(path))

    @classmethod
    def defaults(cls, **changes: Any) -> 'Preset':
        """Build the schema defaults with ``changes`` (dotted names with '__' for '.')."""
        return cls(defaults() | _changes(changes))

    def replace(self, **changes: Any) -> 'Preset':
        """Return a copy with ``changes`` (as in :meth:`defaults`)."""
        return Preset(dict(self.values) | _changes(changes), self.source)

    @cached_property
    def arm(self) -> ArmParams:
        """Arm constants: the ones the controller's law and the certificate use."""
        return ArmParams.from_values(self.values)

    @cached_property
    def plant(self) -> ArmParams:
        """Constants of the simulated arm: :attr:`arm` with the plant.* overrides."""
        return plant_params(self.values)

    @cached_property
    def grid(self) -> Grid:
        """Grid of the semi-discretisation."""
        return GridSettings.from_values(self.values).grid(self.arm.length)

    @cached_property
    def model(self) -> ArmModel:
        """Semi-discrete arm model, as the controller's law believes it."""
        return ArmModel(self.arm, self.grid)

    @cached_property
    def plant_model(self) -> ArmModel:
        """Semi-discrete model of the simulated arm; :attr:`model` without plant.* overrides."""
        return self.model if self.plant == self.arm else ArmModel(self.plant, self.grid)

    @cached_property
    def sim(self) -> SimSettings:
        """Time stepping settings."""
        return SimSettings.from_values(self.values)

    @cached_property
    def stepper(self) -> VerletStepper:
        """Time stepper of the simulated arm; dt meets its CFL check before any other rule."""
        stepper = VerletStepper(self.plant_model, self.values['dt'])
        self.sim  # noqa: B018 - then control_period against dt
        return stepper

    @cached_property
    def output(self) -> OutputFunctional:
        """Weighted output on this grid."""
        return OutputFunctional(self.grid)

    @cached_property
    def desired(self) -> DesiredShape:
        """q_d."""
        return self.law.desired

    @cached_property
    def gains(self) -> PDGains:
        """PD settings."""
        return self.law.gains

    @cached_property
    def law(self) -> PDLaw:
        """PD law of equation 3.3 with these settings."""
        return PDLaw.from_values(self.arm, self.output, self.values)

    def initial_state(self) -> ArmState:
        """q(0, s) from the initial.* settings, q_t(0, s) = 0 (Section 4 starts at rest)."""
        return self.sim.initial_state(self.grid)
