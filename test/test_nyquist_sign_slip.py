# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Figure 4 read with the sign slip of (3.28): the stiffness -(lambda EI + n h_G1)."""

from dataclasses import replace

from hyperarm_control.law.presets import Preset
from hyperarm_control.study import nyquist as ny
import numpy as np
import pytest

H_G1 = 0.85
"""The paper's (3.27)."""


def test_with_the_stiffness_negated_p_equals_n_equals_one_and_the_pole_grows_with_n():
    printed = ny.RemarkConstants.from_preset(Preset.load('describing_function'))
    assert printed.elastic == 0.0
    # -EI and -h_G1 turn lambda EI - c + n h_G1 into -(lambda EI + n h_G1) at c = 0.
    slip = replace(printed, bending_stiffness=-printed.bending_stiffness)
    poles = []
    for n in (1, 2, 3):
        result = ny.segment_result(slip, n, -H_G1)
        stiffness = printed.lam * printed.bending_stiffness + n * H_G1
        assert result.stiffness == pytest.approx(-stiffness, rel=1e-12)
        verdict = result.verdict
        assert (verdict.open_loop_unstable_poles, verdict.encirclements,
                verdict.closed_loop_unstable_roots) == (1, 1, 0)
        # The right-half-plane root of I_rho s^2 + b s - (lambda EI + n h_G1), in closed form.
        inertia, damping = printed.inertia, printed.damping
        root = (-damping + np.sqrt(damping**2 + 4.0 * inertia * stiffness)) / (2.0 * inertia)
        assert max(p.real for p in verdict.open_loop_poles) == pytest.approx(root, rel=1e-9)
        poles.append(root)
    assert poles[0] < poles[1] < poles[2]
    assert poles == pytest.approx([38.636, 44.571, 50.068], abs=1e-3)
