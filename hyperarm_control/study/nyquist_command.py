# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""``hyperarm nyquist``: Remark 3's describing function, (3.28)/(3.29), the Nyquist verdict."""

import argparse
import json
from pathlib import Path

from hyperarm_control.study import arguments
import numpy as np

K2_FACTORS = (0.25, 0.5, 1.0, 2.0, 4.0)
"""Figure 5's default k2 values: the preset's k2 times these."""
MIN_AMPLITUDE = 1e-9
"""Smallest --amplitude [rad m]."""
FALLBACK_AMPLITUDE = 0.1
"""A [rad m] when the preset's y_d is 0 and no --amplitude is given."""
PAPER_SOURCE = "paper's (3.27)"
PAPER_H_G1 = 0.85
"""describing_function.PAPER_H_G.real, restated so that building the CLI's parser imports no
scipy; a test checks that the two agree."""

DESCRIPTION = """\
Remark 3 of the paper, computed. The describing function (3.24)-(3.26) of the gravity term
Delta h* (3.11) for e = A sin(omega t), with the assumed shape q = q_d + e phi,
phi = w / int w^2 (int w phi = 1), on the preset's grid and quadrature; beside it the paper's
(3.27) h_G = 0.85 + j0. Then (3.28) G and (3.29) G_SA = (k1 + k2 s) / (I_rho s^2 + B s +
lambda EI - c + n h_G1), B = b, lambda = (pi / 2l)^2, for each segment count n, with the
Nyquist verdict computed from the curve: P (open-loop poles with Re > 0), N
(counter-clockwise encirclements of -1) and Z = P - N, checked against the closed-loop roots.
Figure 5 varies k2 for n = 2. Last, the interval of c where the paper's reading P = N = 1
holds."""


def _number(text: str, what: str) -> float:
    return arguments.number(text, what)


def _positive(text: str) -> float:
    value = _number(text, 'a number > 0')
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f'must be a number > 0 (got {text})')
    return value


def _amplitude(text: str) -> float:
    value = _positive(text)
    if value < MIN_AMPLITUDE:  # (3.25) divides by A: far below this only round-off is left
        raise argparse.ArgumentTypeError(f'must be at least {MIN_AMPLITUDE:g} (got {text})')
    return value


def _non_negative(text: str) -> float:
    value = _number(text, 'a number >= 0')
    if value < 0.0:
        raise argparse.ArgumentTypeError(f'must be a number >= 0 (got {text})')
    return value


def _real(text: str) -> float:
    return _number(text, 'a real number')


def _segments(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'must be a whole number >= 1 (got {text!r})') \
            from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be a whole number >= 1 (got {text})')
    return value


def _h_g1(text: str) -> float | str:
    if text == 'computed':
        return text
    return _number(text, "a number or 'computed'")


def add_parser(commands, add_params) -> None:
    """Add ``hyperarm nyquist`` to ``commands``; ``add_params`` adds PARAMS, --set, --json."""
    parser = commands.add_parser(
        'nyquist', help="Remark 3: describing function, (3.28)/(3.29), Nyquist's verdict",
        description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_params(parser)
    parser.add_argument('--segments', type=_segments, nargs='+', default=[1, 2, 3],
                        metavar='N', help='segment counts n of Figure 4 (default: 1 2 3)')
    parser.add_argument('--k2', type=_real, nargs='+', metavar='K',
                        help="Figure 5's k2 values, n = 2 (default: the preset's k2 times "
                        f'{", ".join(f"{f:g}" for f in K2_FACTORS)})')
    parser.add_argument('--amplitude', type=_amplitude, metavar='A',
                        help='amplitude A* of e = A* sin(omega* t) [rad m] (default: |y_d| of '
                        f'the preset, the size of e(0) from rest; {FALLBACK_AMPLITUDE} if 0)')
    parser.add_argument('--frequency', type=_positive, default=1.0, metavar='W',
                        help='omega* [rad/s] (default: 1); reported only: Delta h* is static, '
                        'so the describing function does not depend on it')
    parser.add_argument('--rho-g', dest='rho_g', type=_non_negative, metavar='RG',
                        help="rho g [N/m] of the 'sine' gravity h = rho_g (l - s) sin q for "
                        "the describing function (default: the preset's arm.rho_g and "
                        'arm.gravity_model)')
    parser.add_argument('--desired', choices=('zero', 'preset'), default='zero',
                        help="q_d of the describing function: 'zero' (Remark 3: y^d = 0, "
                        "default) or the preset's desired shape")
    parser.add_argument('--h-g1', dest='h_g1', type=_h_g1, default=PAPER_H_G1,
                        metavar='VALUE',
                        help=f'h_G1 that enters (3.28)/(3.29): a number (default '
                        f"{PAPER_H_G1:g}, the {PAPER_SOURCE}), or 'computed' for the "
                        'describing function computed here')
    parser.add_argument('--plot', type=arguments.figure_path, metavar='FILE',
                        help='write Figure 4 (n = 1, 2, 3) to FILE and Figure 5 (k2 varied) '
                        'beside it, as FILE with the stem suffix _k2 (nyq.png, nyq_k2.png)')
    parser.add_argument('--plot-df', dest='plot_df', type=arguments.figure_path,
                        metavar='FILE',
                        help='write h_G1(A) of the sine gravity for several rho g (and the '
                        "preset's), beside the paper's 0.85, to FILE")
    parser.add_argument('--plot-k2', dest='plot_k2', type=arguments.figure_path,
                        metavar='FILE',
                        help='write Figure 5 here instead of the _k2 name (needs --plot)')


def _figure5_path(path: Path) -> Path:
    return path.with_name(f'{path.stem}_k2{path.suffix}')


def _describing_function(preset, args) -> dict:
    from hyperarm_control.study import describing_function as df
    output = preset.output
    gravity = preset.model.gravity if args.rho_g is None else df.sine_gravity(args.rho_g,
                                                                              output)
    desired = preset.law.q_desired if args.desired == 'preset' else None
    amplitude = args.amplitude
    if amplitude is None:
        amplitude = abs(preset.law.y_desired) or FALLBACK_AMPLITUDE
    computed = df.gravity_describing_function(gravity, output, amplitude, args.frequency,
                                              desired)
    search = df.amplitude_for_gain(df.PAPER_H_G.real, gravity, output, desired)
    rho_g = args.rho_g if args.rho_g is not None else (
        preset.arm.rho_g if gravity.name != 'none' else 0.0)
    return {
        **computed.to_dict(),
        'paper_h_G1': df.PAPER_H_G.real,
        'paper_h_G2': df.PAPER_H_G.imag,
        'gravity_model': gravity.name,
        'rho_g': float(rho_g),
        'desired': args.desired,
        'shape': 'w / int w^2',
        'small_amplitude_h_G1': df.small_amplitude_gain(gravity, output, desired),
        'amplitude_for_paper_value': search.amplitude,
        'amplitude_search': search.to_dict(),
        'rho_g_for_paper_value': df.rho_g_for_small_amplitude_gain(df.PAPER_H_G.real, output,
                                                                   desired),
    }


DF_RHO_G = (1.0, 5.0, 9.81)
"""rho g [N/m] of the describing-function figure, beside the one that gives 0.85."""
DF_AMPLITUDES = np.linspace(0.01, 6.0, 120)
"""Amplitudes A* of that figure [rad m]."""


def _describing_function_figure(preset, args, describing: dict) -> str:
    from hyperarm_control.study import describing_function as df
    from hyperarm_control.study import nyquist_figures as figures
    output = preset.output
    desired = preset.law.q_desired if args.desired == 'preset' else None
    rho_values = sorted({*DF_RHO_G, describing['rho_g_for_paper_value'] or 1.0}
                        | ({describing['rho_g']} if describing['rho_g'] > 0.0 else set()))
    curves = [(f'rho g = {rho:.4g} N/m', np.array([
        df.gravity_describing_function(df.sine_gravity(rho, output), output, a,
                                       desired=desired).h_G1 for a in DF_AMPLITUDES]))
              for rho in rho_values]
    fig = figures.describing_function_figure(
        DF_AMPLITUDES, curves, df.PAPER_H_G.real,
        f'(3.25) for h = rho g (l - s) sin q, q = q_d + e w / int w^2, q_d {args.desired}')
    return str(figures.save(fig, args.plot_df))


def _write_figures(args, constants, segments, k2_results, h_label) -> list[str]:
    from hyperarm_control.study import nyquist_figures as figures
    stem = Path(args.params).stem
    first = figures.polar_figure(
        segments, [f'n = {r.segments}' for r in segments],
        f'Figure 4: G_SA(jω) of (3.29), {stem}, k1 = {constants.k1:g}, k2 = {constants.k2:g},'
        f' h_G1 = {h_label}')
    second = figures.polar_figure(
        k2_results, [f'k2 = {r.k2:g}' for r in k2_results],
        f'Figure 5: G_SA(jω), 2-segment arm, k2 varied, {stem}, k1 = {constants.k1:g}, '
        f'h_G1 = {h_label}')
    path5 = args.plot_k2 if args.plot_k2 is not None else _figure5_path(args.plot)
    return [str(figures.save(first, args.plot)), str(figures.save(second, path5))]


def run(args) -> int:
    """Run ``hyperarm nyquist``; print a short report, or one JSON object with --json."""
    from hyperarm_control.law.presets import Preset
    from hyperarm_control.study import nyquist as ny
    from hyperarm_sim.errors import ParameterError
    if args.plot_k2 is not None and args.plot is None:
        raise ParameterError('--plot-k2', 'needs --plot')
    preset = Preset.load(args.params, args.overrides)
    constants = ny.RemarkConstants.from_preset(preset)
    describing = _describing_function(preset, args)
    if args.h_g1 == 'computed':
        h_g1, source = describing['h_G1'], 'computed'
    else:
        h_g1 = float(args.h_g1)
        source = PAPER_SOURCE if h_g1 == PAPER_H_G1 else 'given'
    k2_values = args.k2 if args.k2 is not None else [f * constants.k2 for f in K2_FACTORS]
    segments = ny.segment_study(constants, args.segments, h_g1)
    k2_results = ny.k2_study(constants, k2_values, h_g1, segments=2)
    readings = [ny.paper_reading(constants, n, h_g1) for n in args.segments]
    written = []
    if args.plot is not None:
        written = _write_figures(args, constants, segments, k2_results,
                                 f'{h_g1:.4g} ({source})')
    if args.plot_df is not None:
        written.append(_describing_function_figure(preset, args, describing))
    data = {
        'params': preset.source,
        'describing_function': describing,
        'h_G1_used': h_g1,
        'h_G1_source': source,
        'constants': {'I_rho': constants.inertia, 'b': constants.damping,
                      'B': constants.damping, 'EI': constants.bending_stiffness,
                      'c': constants.elastic, 'lambda': constants.lam, 'k1': constants.k1,
                      'k2': constants.k2},
        'segments': [r.to_dict() for r in segments],
        'k2_study': [r.to_dict() for r in k2_results],
        'paper_reading': [r.to_dict() for r in readings],
        'figures': written,
    }
    if args.json:
        print(json.dumps(data))
    else:
        print('\n'.join(report_lines(data)))
    return 0


def _poly(coefficients: list[float]) -> str:
    degree = len(coefficients) - 1
    terms = []
    for power, c in zip(range(degree, -1, -1), coefficients):
        if c == 0.0:
            continue
        var = '' if power == 0 else ('s' if power == 1 else f's^{power}')
        size = f'{abs(c):.4g}'
        body = var if size == '1' and var else f'{size} {var}'.strip()
        terms.append(('- ' if c < 0 else '+ ') + body)
    text = ' '.join(terms) or '0'
    return text[2:] if text.startswith('+ ') else '-' + text[2:]


def _roots(pairs: list[list[float]]) -> str:
    shown, seen = [], set()
    for re, im in pairs:
        if im < 0.0 and (re, -im) in seen:
            continue
        seen.add((re, im))
        shown.append(f'{re:.4g}' if im == 0.0 else f'{re:.4g} ± {abs(im):.4g}j')
    return ', '.join(shown)


def _table(records: list[dict]) -> list[str]:
    lines = [f'  {"n":>2} {"k2":>6}  {"G_SA(s) = num / den":<46} {"P":>2} {"N":>2} {"Z":>2}  '
             f'{"closed loop":<11}  {"closed-loop roots":<22} min|1+L|']
    for r in records:
        tf = f'({_poly(r["numerator"])}) / ({_poly(r["denominator"])})'
        state = 'stable' if r['closed_loop_stable'] else (
            'marginal' if r['closed_loop_axis_roots'] else 'UNSTABLE')
        lines.append(f'  {r["n"]:>2} {r["k2"]:>6.3g}  {tf:<46} {r["open_loop_unstable_poles"]:>2}'
                     f' {r["encirclements"]:>2} {r["closed_loop_unstable_roots"]:>2}  '
                     f'{state:<11}  {_roots(r["closed_loop_roots"]):<22} '
                     f'{r["modulus_margin"]:.3g}')
    return lines


def report_lines(data: dict) -> list[str]:
    """Return the text report of ``hyperarm nyquist``'s JSON ``data``."""
    d, c = data['describing_function'], data['constants']
    found = d['amplitude_for_paper_value']
    low, high = d['amplitude_search']['range_h_G1']
    amplitude = (f'A = {found:.4g} rad m' if found is not None else
                 f'none (h_G1 spans [{low:.3g}, {high:.3g}] for A up to '
                 f'{d["amplitude_search"]["max_amplitude"]:.3g})')
    rho = d['rho_g_for_paper_value']
    lines = [
        f'params: {data["params"]}',
        f'I_rho {c["I_rho"]:g}, b = B {c["b"]:g}, EI {c["EI"]:g}, c {c["c"]:g}, lambda = '
        f'(pi/2l)^2 {c["lambda"]:.5g}, k1 {c["k1"]:g}, k2 {c["k2"]:g}',
        f'describing function of Delta h* (3.11), gravity {d["gravity_model"]} (rho g '
        f'{d["rho_g"]:g} N/m), q = q_d + e phi, q_d {d["desired"]}, phi = {d["shape"]}:',
        f'  computed        h_G = {d["h_G1"]:.6g} {"-" if d["h_G2"] < 0 else "+"} '
        f'{abs(d["h_G2"]):.2g}j at A = {d["amplitude"]:.4g}'
        f' rad m, omega = {d["frequency"]:g} rad/s (static: omega does not enter)',
        f'  paper\'s (3.27)  h_G = {d["paper_h_G1"]:g} + {d["paper_h_G2"]:g}j',
        f'  small-amplitude h_G1 (A -> 0) {d["small_amplitude_h_G1"]:.6g}; amplitude giving '
        f'{d["paper_h_G1"]:g}: {amplitude}',
        f'  rho g whose small-amplitude h_G1 is {d["paper_h_G1"]:g} (sine gravity): '
        + (f'{rho:.5g} N/m' if rho is not None else 'none'),
        f'Figure 4: (3.29) with h_G1 = {data["h_G1_used"]:.6g} ({data["h_G1_source"]})',
        *_table(data['segments']),
        'Figure 5: (3.29), n = 2, k2 varied',
        *_table(data['k2_study']),
        "the paper's reading P = 1 = N (Z = 0), c varied, the rest as above:",
    ]
    for r in data['paper_reading']:
        if r['elastic_max'] > r['elastic_min']:
            verdict = 'the Nyquist count agrees' if r['holds'] else 'the Nyquist count DISAGREES'
            lines.append(f'  n = {r["n"]}: P = N = 1 for {r["elastic_min"]:.5g} < c < '
                         f'{r["elastic_max"]:.5g} ({verdict} at {len(r["checks"])} points '
                         f'in and around it)')
        else:
            lines.append(f'  n = {r["n"]}: nowhere (no c makes the closed loop stable: k1 <= 0 '
                         'or b + k2 <= 0)')
    for path in data['figures']:
        lines.append(f'wrote {path}')
    return lines
