# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The offline closed loop: a preset's arm under its PD law, as ``hyperarm simulate`` runs it."""

from dataclasses import dataclass

from hyperarm_control.law.lyapunov import error_acceleration, lyapunov
from hyperarm_control.law.metrics import series_limit_metrics
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import (Certificate, certify, closed_loop_spectrum,
                                            Spectrum)
from hyperarm_sim.physics.simulate import simulate, SimulationResult
import numpy as np


@dataclass
class ClosedLoopRun:
    """A run with its certificate and the output-side series derived from it."""

    preset: Preset
    result: SimulationResult
    certificate: Certificate
    e_dot: np.ndarray
    lyapunov: np.ndarray
    plant_spectrum: Spectrum | None = None
    """The closed loop on the simulated arm, when plant.* overrides make it differ from the
    arm the law and the certificate assume; None otherwise."""

    @property
    def predicted_final_e(self) -> float:
        """Return e at the rest point of the simulated arm under the law."""
        if self.plant_spectrum is None:
            return self.certificate.equilibrium.closed_loop_final_e
        return float(self.preset.law.error(self.plant_spectrum.equilibrium))

    def summary(self) -> dict:
        """Return the figures that ``hyperarm simulate --json`` prints."""
        r, sim = self.result, self.preset.sim
        duration = float(r.t[-1])
        return {
            'duration': duration,
            'nodes': self.preset.grid.nodes,
            'dt': sim.dt,
            'steps': r.steps,
            'final_e': float(r.e[-1]),
            'max_abs_q': float(np.max(np.abs(r.q))),
            'diverged': r.diverged,
            'wall_s': r.wall_s,
            'real_time_factor': duration / r.wall_s if r.wall_s > 0 else float('inf'),
            'predicted_final_e': self.predicted_final_e,
            'certified_stable': self.certificate.stable,
            'spectral_abscissa': self.certificate.spectrum.abscissa,
            'plant_overrides': plant_overrides(self.preset),
            'plant_spectral_abscissa': None if self.plant_spectrum is None
            else self.plant_spectrum.abscissa,
            **self._limit_metrics(),
        }

    def _limit_metrics(self) -> dict:
        """
        Judge the moment against the actuator limit, where every control period is recorded.

        A longer run records every n-th period, and a moment that swings from one limit to
        the other each period then looks constant: no figure is better than a wrong one.
        """
        r, period = self.result, self.preset.sim.control_period
        every_period = r.t.size < 2 or abs((r.t[1] - r.t[0]) - period) <= 1e-9 * period
        if not every_period:
            return {'at_limit_fraction': None, 'limit_switch_fraction': None}
        return series_limit_metrics(r.tau, self.preset.gains.tau_limit)


def plant_overrides(preset: Preset) -> dict:
    """Return the plant.* constants that differ from arm.*, by dotted arm name."""
    arm, plant = preset.arm, preset.plant
    return {f'arm.{name}': getattr(plant, name) for name in vars(arm)
            if getattr(plant, name) != getattr(arm, name)}


def closed_loop_series(preset: Preset, duration: float, progress: bool | None = None
                       ) -> SimulationResult:
    """Simulate ``preset`` under its PD law for ``duration`` seconds: the series alone."""
    law = preset.law
    return simulate(preset.stepper, preset.initial_state(), duration,
                    preset.sim.steps_per_tick, law.feedback, preset.output, law.y_desired,
                    progress=progress)


def run_closed_loop(preset: Preset, duration: float, progress: bool | None = None
                    ) -> ClosedLoopRun:
    """Simulate ``preset`` under its PD law for ``duration`` seconds, with its certificate."""
    law, model = preset.law, preset.model
    result = closed_loop_series(preset, duration, progress)
    certificate = certify(model, law)
    plant = None if preset.plant_model is model else closed_loop_spectrum(preset.plant_model, law)
    e_dot = preset.output(result.q_t)
    e_ddot = error_acceleration(model, law, result.q, result.q_t, result.tau)
    v = lyapunov(certificate.weights, preset.arm.inertia_density, result.e, e_dot, e_ddot)
    return ClosedLoopRun(preset, result, certificate, e_dot, v, plant)
