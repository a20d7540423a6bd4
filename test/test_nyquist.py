# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The Nyquist verdict against Routh and known roots, (3.28)/(3.29), and `hyperarm nyquist`."""

import json
import math

from hyperarm_control import cli
from hyperarm_control.law.presets import Preset
from hyperarm_control.study import describing_function as df
from hyperarm_control.study import nyquist as ny
from hyperarm_control.study import nyquist_command
from hyperarm_sim.errors import ParameterError
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

DF_KEYS = {'h_G1', 'h_G2', 'amplitude', 'frequency'}
SEGMENT_KEYS = {'n', 'numerator', 'denominator', 'open_loop_unstable_poles', 'encirclements',
                'closed_loop_stable', 'closed_loop_roots', 'h_G1_used', 'k2'}


@pytest.fixture(scope='module')
def remark3() -> Preset:
    """Load Remark 3's constants."""
    return Preset.load('describing_function')


def sign_changes(coefficients) -> int:
    """Routh for a quadratic with no zero coefficient: its right-half-plane roots."""
    signs = np.sign(coefficients)
    return int(np.sum(signs[:-1] != signs[1:]))


regular = st.floats(0.1, 10.0) | st.floats(-10.0, -0.1)
near_zero = st.floats(1e-6, 1e-3) | st.floats(-1e-3, -1e-6)
"""A coefficient within 1e-3 of the stability boundary, on either side."""
coefficient = regular | near_zero


@settings(derandomize=True, max_examples=200, deadline=None)
@given(a2=regular, a1=coefficient, a0=coefficient, d1=coefficient, d0=coefficient)
def test_second_order_verdict_agrees_with_routh(a2, a1, a0, d1, d0):
    # open loop den = a2 s^2 + a1 s + a0, closed loop a2 s^2 + d1 s + d0: num = den' - den
    den = [a2, a1, a0]
    num = [d1 - a1, d0 - a0]
    verdict = ny.nyquist_verdict(num, den)
    unstable, closed = sign_changes(den), sign_changes([a2, d1, d0])
    assert verdict.open_loop_unstable_poles == unstable
    assert verdict.closed_loop_unstable_roots == closed
    assert verdict.encirclements == unstable - closed
    assert verdict.closed_loop_stable == (closed == 0)
    assert verdict.open_loop_axis_poles == 0 and verdict.closed_loop_axis_roots == 0
    assert verdict.max_phase_step < ny.PHASE_STEP_BOUND


def conjugate_roots(rng, count: int, margin: float) -> list[complex]:
    """Return ``count`` roots, real or in conjugate pairs, with |Re| in [margin, 5]."""
    roots = []
    while len(roots) < count:
        re = rng.choice([-1.0, 1.0]) * 10 ** rng.uniform(math.log10(margin), math.log10(5.0))
        if count - len(roots) >= 2 and rng.random() < 0.6:
            im = rng.uniform(0.1, 20.0)
            roots += [complex(re, im), complex(re, -im)]
        else:
            roots.append(complex(re, 0.0))
    return roots


@pytest.mark.parametrize('seed', range(60))
def test_higher_order_verdict_against_known_roots(seed):
    rng = np.random.default_rng(seed)
    degree = int(rng.integers(3, 7))
    poles = conjugate_roots(rng, degree, 1e-3)
    closed = conjugate_roots(rng, degree, 1e-3)
    lead, closed_lead = rng.uniform(0.5, 2.0), rng.uniform(0.5, 2.0)
    den = lead * np.real(np.poly(poles))
    char = closed_lead * np.real(np.poly(closed))
    num = char - den  # proper; strictly proper when the leads agree
    verdict = ny.nyquist_verdict(num, den)
    unstable = sum(p.real > 0 for p in poles)
    closed_unstable = sum(z.real > 0 for z in closed)
    assert verdict.open_loop_unstable_poles == unstable
    assert verdict.closed_loop_unstable_roots == closed_unstable
    assert verdict.encirclements == unstable - closed_unstable


def test_strictly_proper_higher_order_examples():
    # 1 / (s + 1)^3 with gain k: the loop is stable iff k < 8 (Routh on s^3 + 3s^2 + 3s + 1 + k)
    for k, stable in ((2.0, True), (7.9, True), (8.1, False), (30.0, False)):
        verdict = ny.nyquist_verdict([k], [1.0, 3.0, 3.0, 1.0])
        assert verdict.closed_loop_stable == stable
        assert verdict.encirclements == (0 if stable else -2)


def test_an_unstable_pole_stabilised_by_feedback_encircles_once():
    # L = k / (s - 1): P = 1; the loop s - 1 + k is stable iff k > 1, then N = 1
    assert ny.nyquist_verdict([2.0], [1.0, -1.0]).encirclements == 1
    verdict = ny.nyquist_verdict([0.5], [1.0, -1.0])
    assert verdict.open_loop_unstable_poles == 1 and verdict.encirclements == 0
    assert not verdict.closed_loop_stable


def test_poles_on_the_axis_are_indented():
    # an integrator: k / (s (s + 1)), stable for every k > 0
    verdict = ny.nyquist_verdict([3.0], [1.0, 1.0, 0.0])
    assert verdict.open_loop_axis_poles == 1 and verdict.open_loop_unstable_poles == 0
    assert verdict.contour_shift > 0.0 and verdict.closed_loop_stable
    # an undamped pair, s^2 + 1, made unstable by negative feedback through s - 2
    verdict = ny.nyquist_verdict([1.0, -2.0], [1.0, 0.0, 1.0])
    assert verdict.open_loop_axis_poles == 2
    assert verdict.closed_loop_unstable_roots == sign_changes([1.0, 1.0, -1.0])


def test_closed_loop_roots_on_the_axis_are_marginal_not_stable():
    verdict = ny.nyquist_verdict([1.0], [1.0, 0.0, 1.0])  # closed loop s^2 + 2
    assert verdict.closed_loop_axis_roots == 2 and not verdict.closed_loop_stable
    verdict = ny.nyquist_verdict([1.0, 0.0], [1.0, -1.0, 3.0])  # closed loop s^2 + 3
    assert verdict.closed_loop_axis_roots == 2 and not verdict.closed_loop_stable


def test_the_count_is_checked_against_the_roots(monkeypatch):
    calls = []
    real_roots = np.roots

    def lying_roots(p):
        calls.append(p)
        roots = real_roots(p)
        return roots if len(calls) == 1 else -roots.conj()  # mirror the closed loop's
    monkeypatch.setattr(ny.np, 'roots', lying_roots)
    with pytest.raises(ny.NyquistMismatch):
        ny.nyquist_verdict([2.0], [1.0, 2.0, 1.0])


@pytest.mark.parametrize('num, den, match', [
    ([1.0, 0.0, 0.0], [1.0, 1.0], 'proper'),
    ([-1.0, 0.0], [1.0, 1.0], 'inf'),
    ([1.0], [0.0, 0.0], 'zero'),
    ([1.0], [1.0, math.nan], 'finite'),
])
def test_bad_loops_are_refused(num, den, match):
    with pytest.raises(ParameterError, match=match):
        ny.nyquist_verdict(num, den)


def test_transfer_functions_are_the_papers(remark3):
    constants = ny.RemarkConstants.from_preset(remark3)
    lam_ei = (math.pi / 2.0) ** 2 * 1.2  # l = 1, EI = 1.2, c = 0
    for n in (1, 2, 3):
        num, den = ny.arm_transfer_function(constants, n, 0.85)
        np.testing.assert_allclose(num, [1.0])
        np.testing.assert_allclose(den, [0.001, 0.06, lam_ei + 0.85 * n], rtol=1e-14)
        num, den_sa = ny.loop_transfer_function(constants, n, 0.85)
        np.testing.assert_allclose(num, [2.0, 18.0])
        np.testing.assert_array_equal(den_sa, den)
    with pytest.raises(ParameterError, match='segments'):
        ny.arm_transfer_function(constants, 0, 0.85)


def test_remark3_loop_is_stable_with_no_encirclement(remark3):
    # positive coefficients: P = 0, and so N = 0 (not the paper's 1)
    constants = ny.RemarkConstants.from_preset(remark3)
    for result in ny.segment_study(constants, (1, 2, 3), 0.85):
        assert result.verdict.open_loop_unstable_poles == 0
        assert result.verdict.encirclements == 0 and result.verdict.closed_loop_stable


def test_paper_reading_interval_is_where_the_constant_term_is_negative(remark3):
    constants = ny.RemarkConstants.from_preset(remark3)
    lam_ei = (math.pi / 2.0) ** 2 * 1.2
    for n in (1, 2, 3):
        reading = ny.paper_reading(constants, n, 0.85)
        assert reading.elastic_min == pytest.approx(lam_ei + 0.85 * n, rel=1e-14)
        assert reading.elastic_max == pytest.approx(lam_ei + 0.85 * n + 18.0, rel=1e-14)
        assert reading.holds
    # Section 4's c = 15 lies inside for n = 1, 2, 3: one RHP pole, one encirclement
    section4_c = ny.RemarkConstants(*[15.0 if f == 'elastic' else getattr(constants, f)
                                      for f in ny.RemarkConstants.__dataclass_fields__])
    for result in ny.segment_study(section4_c, (1, 2, 3), 0.85):
        den = result.verdict.denominator
        assert result.verdict.open_loop_unstable_poles == sign_changes(den) == 1
        assert result.verdict.encirclements == 1 and result.verdict.closed_loop_stable


def parse(*argv: str):
    parser = cli._Parser(prog='hyperarm')
    commands = parser.add_subparsers(dest='command', required=True, parser_class=cli._Parser)
    nyquist_command.add_parser(commands, cli._add_params)
    return parser.parse_args(list(argv))


def run_json(capsys, *argv: str) -> dict:
    assert nyquist_command.run(parse('nyquist', *argv, '--json')) == 0
    return json.loads(capsys.readouterr().out)


def test_command_json_has_the_keys(capsys, remark3):
    data = run_json(capsys, 'describing_function', '--rho-g', '5', '--k2', '1', '3')
    assert DF_KEYS <= data['describing_function'].keys()
    assert data['describing_function']['paper_h_G1'] == 0.85
    assert [r['n'] for r in data['segments']] == [1, 2, 3]
    for record in data['segments'] + data['k2_study']:
        assert SEGMENT_KEYS <= record.keys()
        assert record['h_G1_used'] == 0.85
    assert [r['k2'] for r in data['k2_study']] == [1.0, 3.0]
    assert {r['n'] for r in data['k2_study']} == {2}
    # (3.29)'s constant term, from the preset's constants directly
    lam_ei = remark3.output.lam_continuous * remark3.arm.bending_stiffness
    assert data['segments'][2]['denominator'][2] == pytest.approx(lam_ei + 3 * 0.85)
    found = data['describing_function']['amplitude_for_paper_value']
    assert found is not None and found > 0


def test_command_default_is_the_papers_value():
    assert parse('nyquist', 'describing_function').h_g1 == df.PAPER_H_G.real
    assert nyquist_command.PAPER_H_G1 == df.PAPER_H_G.real and df.PAPER_H_G.imag == 0.0


def test_command_computed_h_g1_enters_the_transfer_functions(capsys):
    data = run_json(capsys, 'describing_function', '--rho-g', '3', '--h-g1', 'computed',
                    '--segments', '2', '--amplitude', '0.4')
    h = data['describing_function']['h_G1']
    assert 0.0 < h < 0.3 * 3.0 and data['h_G1_source'] == 'computed'
    assert data['segments'][0]['h_G1_used'] == h


def test_command_text_and_figures(capsys, tmp_path):
    figure4 = tmp_path / 'nyq.png'
    assert nyquist_command.run(parse('nyquist', 'describing_function', '--plot',
                                     str(figure4), '--segments', '1', '--k2', '2')) == 0
    out = capsys.readouterr().out
    assert "paper's (3.27)" in out and 'Figure 4' in out and 'Figure 5' in out
    for path in (figure4, tmp_path / 'nyq_k2.png'):
        assert path.read_bytes().startswith(b'\x89PNG')
    figure5 = tmp_path / 'elsewhere' / 'figure5.png'
    assert nyquist_command.run(parse('nyquist', 'describing_function', '--plot',
                                     str(figure4), '--plot-k2', str(figure5), '--segments',
                                     '2', '--k2', '1', '--json')) == 0
    assert json.loads(capsys.readouterr().out)['figures'] == [str(figure4), str(figure5)]
    assert figure5.read_bytes().startswith(b'\x89PNG')


@pytest.mark.parametrize('argv', [
    ['--segments', '0'], ['--segments', 'two'], ['--k2', 'abc'], ['--k2', 'nan'],
    ['--amplitude', '-1'], ['--frequency', '0'], ['--rho-g', '-2'], ['--h-g1', 'paper'],
])
def test_command_bad_argument_exits_2_with_one_line(capsys, argv):
    with pytest.raises(SystemExit) as exit_:
        parse('nyquist', 'describing_function', *argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2
    assert err.count('\n') == 1 and err.startswith('hyperarm nyquist: error:')


def test_command_plot_k2_needs_plot():
    with pytest.raises(ParameterError, match='--plot'):
        nyquist_command.run(parse('nyquist', 'describing_function', '--plot-k2', 'x.png'))
