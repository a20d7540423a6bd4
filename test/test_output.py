# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The weighted output, the PD law, and e against its predicted second-order dynamics."""

import math

from hyperarm_control.law.closed_loop import run_closed_loop
from hyperarm_control.law.output import OutputFunctional
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import desired_equilibrium, error_dynamics
from hyperarm_sim.physics.arm import ArmParams
from hyperarm_sim.physics.model import ArmModel
import numpy as np
from scipy.integrate import solve_ivp


def test_summation_by_parts_is_exact_on_the_grid():
    model = ArmModel.build(ArmParams(length=1.7), 37)
    output = OutputFunctional(model.grid)
    q = np.random.default_rng(2).normal(size=37)
    lhs = output(model.laplacian() @ q)
    rhs = output.base_slope * q[0] - output.lam * output(q)
    assert abs(lhs - rhs) < 1e-10 * np.abs(q).sum() / model.grid.spacing**2


def test_discrete_constants_converge_to_the_paper_at_second_order():
    errors = []
    for nodes in (11, 21, 41, 81):
        out = OutputFunctional(ArmModel.build(ArmParams(length=1.3), nodes).grid)
        errors.append((abs(out.lam - (math.pi / 2.6) ** 2),
                       abs(out.base_slope - math.pi / 2.6)))
    orders = np.log2(np.array(errors)[:-1] / np.array(errors)[1:])
    np.testing.assert_allclose(orders, 2.0, atol=0.05)


def test_pd_law_matches_equation_3_3(stable):
    law, out, arm = stable.law, stable.output, stable.arm
    rng = np.random.default_rng(4)
    q, v = rng.normal(size=stable.grid.nodes), rng.normal(size=stable.grid.nodes)
    e = out(q) - out(law.q_desired)
    by_hand = (law.gains.tau_d - arm.bending_stiffness * out.base_slope
               * (q[0] - law.q_desired[0]) - law.gains.k1 * e - law.gains.k2 * out(v))
    assert math.isclose(law(q, v), by_hand, rel_tol=1e-12, abs_tol=1e-12)


def test_actuator_limit_clips_the_command(stable):
    law = stable.replace(tau_limit=0.5).law
    q = np.full(stable.grid.nodes, 10.0)
    assert law(q, 0 * q) == -0.5 and law(-q, 0 * q) == 0.5


def predicted_error(preset: Preset, t: np.ndarray, e0: float, e_dot0: float) -> np.ndarray:
    """Solve I e'' + (b + k2) e' + (k1 - c + lambda_h EI) e = r, h = 0, for e."""
    dyn = error_dynamics(preset.model, preset.law)
    r = desired_equilibrium(preset.model, preset.law).output_projection
    inertia = preset.arm.inertia_density

    def rhs(_t, x):
        return [x[1], (r - dyn.damping * x[1] - dyn.stiffness * x[0]) / inertia]

    return solve_ivp(rhs, (t[0], t[-1]), [e0, e_dot0], t_eval=t, rtol=1e-11,
                     atol=1e-13).y[0]


def error_gap(name: str, dt: float, duration: float) -> tuple[float, float]:
    # The error dynamics of (3.3) assume no actuator limit: lift it far out of the way.
    preset = Preset.load(name, [f'dt={dt}', f'control_period={dt}', 'tau_limit=1e12'])
    run = run_closed_loop(preset, duration)
    e = run.result.e
    gap = np.max(np.abs(predicted_error(preset, run.result.t, e[0], run.e_dot[0]) - e))
    return gap, float(np.max(np.abs(run.result.q)))


def test_output_error_follows_its_predicted_dynamics():
    gaps = [error_gap('stable', dt, 6.0)[0] for dt in (2e-3, 1e-3, 5e-4)]
    assert gaps[-1] < 1e-3  # of an initial error of 0.62
    # The moment is held over each step (zero-order hold), so the gap is first order in dt.
    np.testing.assert_allclose(np.log2(np.array(gaps[:-1]) / gaps[1:]), 1.0, atol=0.1)


def test_output_error_converges_while_the_shape_blows_up(section4):
    """Section 4: e obeys its stable dynamics although q grows without bound."""
    gaps = []
    for dt in (1e-3, 5e-4, 2.5e-4):
        gap, peak = error_gap('paper_section4', dt, 3.0)
        gaps.append(gap)
        assert peak > 1e3  # the shape has blown up by t = 3 s ...
    # ... while e tracks the prediction ever better as the sampling gets faster
    np.testing.assert_allclose(np.log2(np.array(gaps[:-1]) / gaps[1:]), 1.0, atol=0.1)
