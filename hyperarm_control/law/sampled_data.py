# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
The loop as the simulator runs it: its stepper under a moment held for each control period.

The certificate's spectrum is that of the continuous-time closed loop. The simulator and the
nodes apply the law once per control period T and hold it (a zero-order hold), and step the
arm with the Störmer-Verlet scheme on the preset's grid in between. The one-period map of that
loop, linearised at its rest point, is what a lockstep run (offline or over DDS) iterates, so
its eigenvalues decide what the simulator node does.

That is a statement about the simulator at its grid and dt, not about the arm: when T is not
small against the loop's fast modes, the modes that decide lie near the Nyquist frequency,
where the grid and the stepper shift their frequencies, and the rate (even its sign) changes
with nodes and dt. The arm's own sampled-data loop, converged, is
:mod:`hyperarm_control.law.sampled_arm`; ``hyperarm certify`` reports both, as
``sampled_data.arm`` and ``sampled_data.simulator``.
"""

from dataclasses import dataclass, replace
import math

from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import linearisation_point
from hyperarm_sim.physics.stepper import ArmState, VerletStepper
import numpy as np

PERTURBATION = 1e-6
"""Central-difference step for the one-period map [rad, rad/s]; the map is affine without
gravity, and its second-order error with gravity is ~1e-12 of the entries."""


@dataclass(frozen=True)
class SampledSpectrum:
    """Eigenvalues of the simulated loop's one-period map at its rest point."""

    multipliers: np.ndarray
    """Eigenvalues mu of the map x_(k+1) - x* = Phi (x_k - x*)."""
    period: float
    """The control period T [s]."""

    @property
    def spectral_radius(self) -> float:
        """Return max |mu|; the sampled loop is exponentially stable iff it is < 1."""
        return float(np.max(np.abs(self.multipliers)))

    @property
    def abscissa(self) -> float:
        """Return ln(max |mu|) / T, comparable with the continuous spectral abscissa [1/s]."""
        radius = self.spectral_radius
        return -math.inf if radius == 0.0 else math.log(radius) / self.period

    @property
    def stable(self) -> bool:
        """Return whether every multiplier lies inside the unit circle."""
        return self.spectral_radius < 1.0

    def to_dict(self) -> dict:
        """JSON form."""
        return {'control_period': self.period, 'spectral_radius': self.spectral_radius,
                'abscissa': self.abscissa, 'stable': self.stable}


INTEGRATOR = 'Störmer-Verlet'
"""The simulator's time stepper, as reports name it."""


def simulator_loop(preset: Preset) -> dict:
    """Return which loop :func:`sampled_spectrum` describes: the simulator's grid and dt."""
    return {'loop': 'simulator', 'integrator': INTEGRATOR, 'nodes': preset.grid.nodes,
            'dt': preset.sim.dt}


def sampled_spectrum(preset: Preset) -> SampledSpectrum:
    """Return the spectrum of one control period of ``preset``'s simulated loop, at q*."""
    return one_period_spectrum(preset.stepper, preset.law, preset.sim.steps_per_tick,
                               preset.sim.control_period)


def one_period_spectrum(stepper: VerletStepper, law: PDLaw, steps_per_tick: int,
                        period: float) -> SampledSpectrum:
    """
    Return the spectrum of one control period of the simulated loop, linearised at q*.

    The map is built column by column from the compiled stepper itself (on the simulated
    arm, with the law's feedback and without the actuator limit, which the linearisation
    ignores as the continuous certificate does), by central differences about the rest point
    q* of the continuous loop (a fixed point of the scheme too: at rest every kick vanishes).
    """
    feedback = replace(law.feedback, limit=math.inf)
    q_star = linearisation_point(stepper.model, law)
    n = q_star.size
    rest = np.concatenate([q_star, np.zeros(n)])
    columns = np.empty((2 * n, 2 * n))
    for j in range(2 * n):
        ends = []
        for sign in (1.0, -1.0):
            x = rest.copy()
            x[j] += sign * PERTURBATION
            state = ArmState(x[:n].copy(), x[n:].copy())
            stepper.advance(state, 1, steps_per_tick, feedback)
            ends.append(np.concatenate([state.q, state.v]))
        columns[:, j] = (ends[0] - ends[1]) / (2.0 * PERTURBATION)
    return SampledSpectrum(np.linalg.eigvals(columns), period)
