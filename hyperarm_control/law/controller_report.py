# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
What the controller checks and reports, without ROS: the live gain gate and its statuses.

A proposed parameter set becomes a law here and is refused, with the broken conditions and
their margins, if it breaks the live gain conditions (:func:`~hyperarm_control.law.stability.
live_gain_conditions`) while enforcement is on. The three reports are plain (level, message,
values) triples, with level 'OK', 'WARN' or 'ERROR', for the node to publish.
"""

from typing import Any, Mapping

from hyperarm_control.law.controller_step import ControllerStep
from hyperarm_control.law.output import OutputFunctional
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.stability import Certificate, live_gain_conditions
from hyperarm_sim.config.params import FIELDS
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.model import ArmModel

LAW_PARAMETERS = tuple(name for name in PDLaw.PARAMETERS if FIELDS[name].live)
"""The controller's parameters that make a new law when they change: the law's live ones."""

Report = tuple[str, str, dict[str, Any]]


def gate_failures(model: ArmModel, law: PDLaw) -> list[str]:
    """List each broken live gain condition, with its equation and margin."""
    # A margin of 0 breaks a strict inequality: say so, or "+0" reads as if it held.
    return [f'{c.name} {c.equation}: margin {c.margin:+.6g}'
            + (' (must be > 0)' if c.margin >= 0.0 else '')
            for c in live_gain_conditions(model, law) if not c.holds]


def proposed_law(model: ArmModel, output: OutputFunctional, values: Mapping[str, Any]
                 ) -> PDLaw:
    """
    Build the law of ``values``; ParameterError names the broken conditions if it is refused.

    It is refused when it breaks a live gain condition and ``enforce_gain_conditions`` is on.
    """
    law = PDLaw.from_values(model.arm, output, values)
    failures = gate_failures(model, law)
    if failures and values['enforce_gain_conditions']:
        raise ParameterError('k1, k2', 'break the gain conditions, the old gains stay: '
                             + '; '.join(failures))
    return law


def gain_report(model: ArmModel, law: PDLaw, cert: Certificate, enforce: bool) -> Report:
    """Report the gains, every condition's margin and the full closed loop's certificate."""
    broken = [c.name for c in live_gain_conditions(model, law) if not c.holds]
    spectrum = cert.spectrum
    if broken and not enforce:
        level, message = 'WARN', f'enforcement off and gain conditions broken: ' \
            f'{", ".join(broken)}'
    elif not cert.stable:
        level, message = 'WARN', f'full closed loop NOT certified stable (spectral ' \
            f'abscissa {spectrum.abscissa:+.4g} 1/s, {spectrum.unstable_modes} unstable)'
    else:
        level, message = 'OK', f'certified stable (spectral abscissa {spectrum.abscissa:+.4g} 1/s)'
    eq = cert.equilibrium
    values = {'k1': law.gains.k1, 'k2': law.gains.k2, 'tau_d': law.gains.tau_d,
              'enforce_gain_conditions': str(enforce).lower(),
              **{f'{c.name} [{c.equation}]': f'{c.margin:+.6g}' for c in cert.conditions},
              'spectral_abscissa': f'{spectrum.abscissa:+.6g}',
              'unstable_modes': spectrum.unstable_modes,
              'certified_stable': str(cert.stable).lower(),
              'error_decay_rate': f'{cert.error.rate:+.6g}',
              'q_d_interior_residual': f'{eq.interior_l2:.6g}',
              'q_d_tip_mismatch': f'{eq.tip_moment:+.6g}',
              'predicted_final_e': f'{eq.closed_loop_final_e:+.6g}'}
    return level, message, values


def gravity_report(model: ArmModel, step: ControllerStep) -> Report:
    """Report ||h(q)|| / ||q|| of the last answered state against eta of (2.4)."""
    ratio, eta = step.gravity_ratio(), model.gravity.eta
    level = 'WARN' if ratio > eta * (1 + 1e-9) else 'OK'
    return level, f'||h(q)|| / ||q|| = {ratio:.4g} against eta = {eta:.4g} (2.4)', {
        'observed_ratio': f'{ratio:.6g}', 'eta': f'{eta:.6g}', 'model': model.gravity.name}


def loop_report(step: ControllerStep, state_age_s: float | None = None,
                stale_after_s: float = 1.0) -> Report:
    """
    Report the states seen, answered and rejected, and the commands the limit cut back.

    A state older than ``stale_after_s`` [s], or none yet, is stale: the controller is
    sending nothing then, and says so.
    """
    values = {'states': step.states, 'rejected_states': step.rejected,
              'commands': step.commands, 'saturated_commands': step.saturated,
              'tau_limit': f'{step.law.gains.tau_limit:g}',
              'state_age_s': 'none' if state_age_s is None else f'{state_age_s:.3f}'}
    if state_age_s is None or state_age_s > stale_after_s:
        since = 'yet' if state_age_s is None else f'for {state_age_s:.3g} s'
        return 'WARN', f'stale state: no state {since}, no command sent', values
    return 'WARN' if step.rejected else 'OK', \
        f'{step.commands} commands ({step.saturated} saturated at the actuator limit), ' \
        f'{step.rejected} states rejected', values
