# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Where a run's simulated arm comes to rest under its law, q* and e*, if it does.

A figure or an animation that draws q*, e* or V about the rest point claims that the run
settles there. That holds only where the closed loop is exponentially stable about q*, q*
exists (the certificate's spectrum otherwise linearises at q_d, which is no rest point),
the law can hold q* within the actuator limit (|tau*| < tau_limit: at or past it the loop
rests at the limit instead, which no spectrum here describes), and the law stayed the one
the rest point was computed for (a live change of a gain or of q_d moves it). With plant.*
overrides the arm that runs is the plant, not the arm the law and its certificate assume:
the rest point and its stability are then the plant model's under the law.
"""

from dataclasses import dataclass
import math

from hyperarm_control.law.closed_loop import plant_overrides
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.stability import Certificate, closed_loop_spectrum, rest_point
import numpy as np


@dataclass(frozen=True)
class RestPoint:
    """The state a run settles at: its shape, output error and tip moment."""

    q: np.ndarray
    """q*(s) [rad]."""
    e: float
    """e* = int w (q* - q_d) ds [rad m]."""
    tau: float
    """tau*, the law's moment at q* at rest, inside the actuator limit [N m]."""
    of_plant: bool
    """Whether q* is the plant model's (plant.* overrides), not the certificate's arm's."""


def run_rest_point(preset, certificate: Certificate, changes) -> RestPoint | None:
    """
    Return where ``preset``'s simulated arm rests under its law, or None where it does not.

    ``certificate`` is ``certify(preset.model, preset.law)``, whose rest point is used when
    there are no plant.* overrides; ``changes`` are the run's live parameter changes
    (:class:`~hyperarm_control.records.run_analysis.ParameterChange`), empty for an offline
    run. None for a live change of the law, an unstable loop, no rest point, or a rest point
    the actuator limit cannot hold.
    """
    if any(change.name in PDLaw.PARAMETERS for change in changes):
        return None
    law = preset.law
    of_plant = bool(plant_overrides(preset))
    if of_plant:
        spectrum = closed_loop_spectrum(preset.plant_model, law)
        q_star = rest_point(preset.plant_model, law)
        stable = spectrum.unstable_modes == 0 and spectrum.abscissa < 0.0
    else:
        spectrum, stable = certificate.spectrum, certificate.stable
        # nan exactly where model.equilibrium found no rest point, and the spectrum fell
        # back to q_d
        found = math.isfinite(certificate.equilibrium.closed_loop_final_e)
        q_star = spectrum.equilibrium if found else None
    if q_star is None or not stable:
        return None
    e_star = float(law.error(q_star))
    tau_star = float(spectrum.equilibrium_tau)
    if not (math.isfinite(e_star) and abs(tau_star) < law.gains.tau_limit):
        return None
    return RestPoint(np.asarray(q_star, dtype=float), e_star, tau_star, of_plant)
