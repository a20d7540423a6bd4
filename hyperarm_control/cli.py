# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""``hyperarm``: certify, simulate and demo the boundary-controlled continuum arm."""

import argparse
from datetime import datetime
import json
import math
import os
from pathlib import Path
import re
import signal
import sys
from typing import Sequence

from hyperarm_control.records.errors import AnalysisError, BagReadError, BagWriteError
# argparse only: their run() imports ROS
from hyperarm_control.ros.commands import call as call_command
from hyperarm_control.ros.commands import play as play_command
from hyperarm_control.study import arguments, nyquist_command, robust_command, sweep_command
from hyperarm_control.view import DEFAULT_HOST as VIEW_HOST, DEFAULT_PORT as VIEW_PORT
from hyperarm_sim.config.params import (DEFAULT_PRESET, FIELDS, parse_override,
                                        read_params_file, resolve_preset)
from hyperarm_sim.errors import ComputationError, ParameterError
import numpy as np

DEMO_PRESET = DEFAULT_PRESET
PARAM_VERBS = {'list': (), 'get': ('name',), 'describe': ('name',), 'set': ('name', 'value')}
"""The verbs of ``hyperarm param``, with the arguments after NODE that each needs."""

DESCRIPTION = """\
Simulate and control a planar hyper-redundant (continuum, tendon-driven) arm: the hyperbolic
PDE I_rho q_tt = EI q_ss - b q_t + c q - h(q) driven by the tendon moment tau at the tip, under
the boundary PD law (3.3) of the paper in docs/. PARAMS is a ROS 2 params file, or the name of
a preset in params/ (gravity, stable, paper_section4, describing_function).

examples:
  hyperarm certify paper_section4            is the paper's closed loop stable? (it is not)
  hyperarm certify stable --set k1=30 --json
  hyperarm simulate stable --duration 20 --out runs/stable
  hyperarm demo --json                       sim and controller over DDS, 10 s, recorded
  hyperarm view --namespace /arm1            the running arm live in Foxglove, gains too
  hyperarm nyquist describing_function --plot nyq.png   Remark 3: P, N, Z computed
  hyperarm sweep gravity --k1 0:60:64 --k2 0:10:64 --plot map.png   the gain map
  hyperarm tune gravity --uncertainty rho_g=1:3 EI=10% b=0.4:0.6    robust gains
  hyperarm analyze runs/<timestamp> --plots runs/<timestamp>/plots
"""


NEGATIVE = re.compile(r'-\.?(\d|inf$|Inf$|INF$)')
"""What argparse takes for a value, not an option: a negative number, range (-5:40:8) or -.inf."""


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line, and a negative range is a value."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        # argparse 3.12 takes only -5 and -.5 for numbers, so `--k1 -5:40:8` read the range
        # as an unknown option. Newer argparse matches any '-' and digit (gh-123945); no
        # hyperarm option looks like a number, which keeps the matcher in use.
        self._negative_number_matcher = NEGATIVE

    def error(self, message: str) -> None:
        """Print one line and exit 2."""
        self.exit(2, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


_duration = arguments.positive('a number of seconds')


def _add_params(parser: argparse.ArgumentParser, positional: bool = True) -> None:
    if positional:
        parser.add_argument('params', metavar='PARAMS',
                            help='ROS params file, or preset name (e.g. stable)')
    parser.add_argument('--set', dest='overrides', metavar='NAME=VALUE', action='append',
                        default=[], help='override a parameter by its dotted name, e.g. '
                        '--set grid.nodes=51 --set k1=20 (repeatable)')
    parser.add_argument('--json', action='store_true', help='print one JSON object instead')


def build_parser() -> argparse.ArgumentParser:
    """Build the CLI's argument parser."""
    parser = _Parser(prog='hyperarm', description=DESCRIPTION,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND',
                                     parser_class=_Parser)

    certify = commands.add_parser(
        'certify', help='check the gain conditions and the full closed-loop spectrum',
        description='Report stability three ways: Theorem 1 / Remark 2 as the paper states '
        'them, the exact conditions of the output-error dynamics, and the spectrum of the '
        'linearised, discretised closed loop (the only one that speaks for the shape q). '
        'Exit status 0 either way, unless --strict; "stable" says whether the full loop is.')
    _add_params(certify)
    certify.add_argument('--strict', action='store_true',
                         help='exit status 1, naming each reason, unless the full closed loop '
                         'is certified stable, the simulated plant (plant.*) too, and the '
                         "arm's sampled-data loop has the verdict stable (for CI; the JSON's "
                         '"strict_failures" lists the reasons either way)')
    robust_command.add_uncertainty_arguments(certify)

    simulate = commands.add_parser(
        'simulate', help='run the closed loop offline and summarise it',
        description='Step the discretised PDE under the PD law (3.3) for --duration seconds.')
    _add_params(simulate)
    simulate.add_argument('--duration', type=_duration, required=True, metavar='T',
                          help='simulated time [s]')
    simulate.add_argument('--out', type=Path, metavar='DIR',
                          help='write state_surface.png (Figure 6), error.png (Figure 7), '
                          'moment.png, lyapunov.png (V and Remark 1 bound), shape_error.png '
                          '(||q - q_d|| and ||q - q*||), backbone.png and series.npz here')

    demo = commands.add_parser(
        'demo', help='the main job: simulator and controller in closed loop over DDS',
        description='Start the simulator and the controller as separate ROS 2 processes on '
        'the certified-stable preset with gravity on (discovery limited to this host, domain from '
        'ROS_DOMAIN_ID, default 0), run the loop, stop everything and print a summary. '
        'Logs and figures go to runs/<timestamp>/: error.png, error_offline_vs_dds.png (e(t) '
        'beside the offline loop of the same preset) and, from the bag, shape_error.png, '
        'answer_latency.png and backbone.png. Ctrl-C stops everything cleanly.')
    demo.add_argument('--preset', default=DEMO_PRESET, metavar='P',
                      help=f'params file or preset name (default: {DEMO_PRESET})')
    demo.add_argument('--duration', type=_duration, default=10.0, metavar='T',
                      help='run time [s]: wall time in free run, simulated in lockstep '
                      '(default: 10)')
    mode = demo.add_mutually_exclusive_group()
    mode.add_argument('--lockstep', dest='free_run', action='store_false',
                      help='deterministic: the simulator waits for each command (default)')
    mode.add_argument('--free-run', dest='free_run', action='store_true',
                      help='real time at 1 kHz: the simulator steps on its clock under the '
                      'latest command, and a late command is lost')
    demo.set_defaults(free_run=False)
    demo.add_argument('--offline', action='store_true',
                      help='no ROS: the offline closed loop, as `hyperarm simulate`')
    demo.add_argument('--out', type=Path, metavar='DIR',
                      help='run directory, which is also the bag (default: runs/<timestamp>)')
    demo.add_argument('--no-record', action='store_true',
                      help='do not start the recorder (no bag)')
    demo.add_argument('--no-animation', action='store_true',
                      help='do not draw backbone.gif from the bag')
    demo.add_argument('--view', nargs='?', const=VIEW_PORT, type=int, metavar='PORT',
                      help=f'serve the run to Foxglove on ws://{VIEW_HOST}:PORT beside it '
                      f'(default port {VIEW_PORT}; docs/FOXGLOVE.md); best with --free-run, '
                      'which runs at the speed of the clock')
    demo.add_argument('--allow-set', action='store_true',
                      help="with --view, let Foxglove's Parameters panel set the nodes' live "
                      'parameters, k1 and k2 among them (read-only otherwise)')
    demo.add_argument('--json', action='store_true', help='print one JSON line instead')

    analyze = commands.add_parser(
        'analyze', help='metrics and figures of a recorded run (a bag)',
        description='Read a bag (a rosbag2 directory or its .mcap file) with the mcap '
        "libraries, recompute y and e from the recorded states with the bag's own parameters, "
        'and report settling time, overshoot, final e, IAE/ISE, max |tau|, control effort, '
        'the fitted decay rate beside the certified one, loop latency and lost commands '
        '(from the stamps), watchdog events, the observed gravity ratio and every live '
        'parameter change. A truncated bag is analysed as far as it reads, with a warning.')
    analyze.add_argument('bag', metavar='BAG', type=Path, help='bag directory or .mcap file')
    analyze.add_argument('--json', action='store_true', help='print one JSON object instead')
    analyze.add_argument('--plots', type=Path, metavar='DIR',
                         help='write state_surface.png (Figure 6), error.png (Figure 7), '
                         'moment.png, lyapunov.png, backbone.png (with q_d and q*), '
                         'shape_error.png (||q - q_d|| and ||q - q*||) and answer_latency.png '
                         '(histogram) here')
    analyze.add_argument('--compare', type=Path, metavar='BAG2',
                         help='a second run to set beside the first (compare_error.png with '
                         '--plots)')
    analyze.add_argument('--params', metavar='PARAMS',
                         help="params file or preset that overrides the bag's own "
                         '(for bags recorded without them)')
    analyze.add_argument('--animate', type=Path, metavar='FILE',
                         help='write the backbone over time, with q_d and the time, to FILE: '
                         '.gif (Pillow, no ffmpeg needed) or .mp4 (needs ffmpeg)')
    analyze.add_argument('--fps', type=float, metavar='N',
                         help='frames per second of --animate (default 20): one frame every '
                         '1/N s of the run; past 600 frames the playback speeds up')

    recover = commands.add_parser(
        'recover', help='make a bag whose recorder was killed complete again',
        description='Rewrite every readable record of a bag cut short (kill -9, power loss) '
        'into a complete MCAP file with its summary and metadata.yaml. The original file is '
        'kept as *.mcap.truncated. A complete bag is left alone.')
    recover.add_argument('bag', metavar='BAG', type=Path, help='bag directory')
    nyquist_command.add_parser(commands, _add_params)
    sweep_command.add_parser(commands, _add_params)
    robust_command.add_parser(commands, _add_params)

    param = commands.add_parser(
        'param', help="list, get, set or describe a running node's parameters",
        description="What `ros2 param` does, without ros2cli: through the node's own "
        'parameter services (rclpy), on the ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE '
        'of the environment, as ros2 param does. NODE is absolute '
        '(/arm2/hyperarm_controller) or relative to --namespace (default /). VALUE is YAML, '
        'as for `ros2 param set` (18, 18.0, true, pause, [1, 2]), typed against the '
        "parameter's type: a double parameter given 18 gets 18.0, where ros2 param set sends "
        "the integer 18. A refused set prints the node's reason; it, and a node that does not "
        'answer, exit with status 1.')
    param.add_argument('verb', choices=tuple(PARAM_VERBS), metavar='VERB',
                       help='list NODE | get NODE NAME | describe NODE NAME | '
                       'set NODE NAME VALUE')
    param.add_argument('node', metavar='NODE', help='node name, e.g. /hyperarm_controller')
    param.add_argument('name', metavar='NAME', nargs='?', help='parameter name, e.g. k1')
    param.add_argument('value', metavar='VALUE', nargs='?', help='new value (set), as YAML')
    param.add_argument('--namespace', default='/', metavar='NS',
                       help='namespace a relative NODE is in (default: /)')
    param.add_argument('--timeout', type=_duration, default=10.0, metavar='T',
                       help='seconds to wait for the node to answer (default: 10)')
    view = commands.add_parser(
        'view', help='a Foxglove WebSocket server on a running arm: its topics and live gains',
        description='Serve one arm to Foxglove (docs/FOXGLOVE.md): its topics, as the CDR '
        "they are sent in with their ros2msg schemas, and the controller's and the "
        "simulator's live parameters, set through the nodes' own parameter services. Runs "
        'the node hyperarm_view in --namespace, on ROS_DOMAIN_ID, until Ctrl-C. Every '
        'client can read every topic and set the gains: the server binds 127.0.0.1 unless '
        '--host says otherwise.')
    view.add_argument('--namespace', default='/', metavar='NS',
                      help="the arm's ROS namespace, e.g. /arm1 (default: /)")
    view.add_argument('--host', default=VIEW_HOST, metavar='ADDR',
                      help=f'address to bind (default: {VIEW_HOST}); 0.0.0.0 lets anyone on '
                      'the network read the topics and set the gains')
    view.add_argument('--port', type=int, default=VIEW_PORT, metavar='N',
                      help=f'WebSocket port (default: {VIEW_PORT}; 0: any free one)')
    view.add_argument('--allow-set', action='store_true',
                      help='let Foxglove clients set the live gains (off: any web page on this '
                      'machine can open a WebSocket to the server)')
    view.add_argument('--layout-out', type=Path, metavar='FILE',
                      help="write the Foxglove layout with --namespace's topic names to FILE "
                      'and exit')
    play_command.add_parser(commands)
    call_command.add_parser(commands)
    return parser


def _print_certificate(data: dict, preset) -> None:
    print(f'params: {preset.source}')
    print(f'full closed loop: {"STABLE" if data["stable"] else "UNSTABLE"}  '
          f'(spectral abscissa {data["spectral_abscissa"]:+.6g} 1/s, '
          f'{data["unstable_modes"]} unstable eigenvalues of {2 * preset.grid.nodes})')
    err = data['error_dynamics']
    print(f'error dynamics e: {"stable" if err["stable"] else "unstable"}  '
          f'(decay rate {err["rate"]:+.6g} 1/s)')
    print('conditions:')
    for c in data['conditions']:
        print(f'  {"ok  " if c["holds"] else "FAIL"} {c["name"]:<16} margin {c["margin"]:+11.5g}'
              f'   {c["equation"]}')
    w = data['lyapunov_weights']
    print(f'alpha, beta, gamma (searched): {w["alpha"]:.4g}, {w["beta"]:.4g}, {w["gamma"]:.4g}')
    bound, check = data['remark1'], data['lyapunov_check']
    established = check['v_positive_definite'] and check['v_dot_negative_definite']
    print(f'Remark 1 at these weights would give V(t) <= V(0) exp(-{bound["guaranteed_rate"]:.4g}'
          f' t) (m* {bound["m_star"]:.4g}, M* {bound["M_star"]:.4g}): '
          f'{"established" if established else "NOT established"}; along the exact '
          f'e-dynamics V is {"" if check["v_positive_definite"] else "NOT "}positive definite '
          f'and dV/dt is {"" if check["v_dot_negative_definite"] else "NOT "}negative definite '
          f'(largest eigenvalue {check["v_dot_max_eigenvalue"]:+.4g})')
    r = data['desired_equilibrium_residual']
    print(f'q_d under tau_d: interior residual {r["interior_l2"]:.4g} N m/m, tip mismatch '
          f'{r["tip_moment"]:+.4g} N m -> steady e {r["predicted_final_e"]:+.6g} by (3.10) '
          f'without Delta h*, {r["closed_loop_final_e"]:+.6g} at the rest point q*')


def _plant_certificate(preset) -> dict:
    """Return the closed loop on the simulated arm, when plant.* makes it differ from arm.*."""
    from hyperarm_control.law.closed_loop import plant_overrides
    from hyperarm_control.law.stability import closed_loop_spectrum
    overrides = plant_overrides(preset)
    if not overrides:
        return {'plant_overrides': {}, 'plant_spectral_abscissa': None, 'plant_stable': None}
    spectrum = closed_loop_spectrum(preset.plant_model, preset.law)
    return {'plant_overrides': overrides, 'plant_spectral_abscissa': spectrum.abscissa,
            'plant_stable': bool(spectrum.unstable_modes == 0 and spectrum.abscissa < 0.0)}


def _write_outputs(out: Path, run) -> list[Path]:
    from hyperarm_control.law.lyapunov import error_acceleration, lyapunov
    from hyperarm_control.law.proof_check import exponential_bound, lyapunov_check
    from hyperarm_control.records import figures
    from hyperarm_control.records.analyze import save_all, shape_figures
    from hyperarm_control.records.rest_point import run_rest_point
    out.mkdir(parents=True, exist_ok=True)
    r, preset = run.result, run.preset
    weights = run.certificate.weights
    check = lyapunov_check(preset.model, preset.law, weights)
    established = check.v_min_eigenvalue > 0.0 > check.v_dot_max_eigenvalue
    s = preset.grid.s
    np.savez_compressed(out / 'series.npz', t=r.t, s=s, q=r.q, q_t=r.q_t, tau=r.tau, y=r.y,
                        e=r.e, e_dot=run.e_dot, lyapunov=run.lyapunov,
                        q_desired=preset.law.q_desired)
    label = Path(preset.source).stem
    caption = figures.run_caption(preset)
    rest = run_rest_point(preset, run.certificate, ())
    about = {}
    if rest is not None:
        # e'' of the arm that ran: the plant's, where plant.* overrides make it differ
        e_ddot = error_acceleration(preset.plant_model, preset.law, r.q, r.q_t, r.tau)
        about = {'v_rest': lyapunov(weights, preset.arm.inertia_density, r.e - rest.e,
                                    run.e_dot, e_ddot),
                 'e_rest': rest.e, 'alpha': weights.alpha}
    slopes = [figures.remark1_slope(exponential_bound(preset.model, preset.law, weights).rate,
                                    established),
              figures.e_rate_slope('certified e rate', run.certificate.error.rate)]
    return [
        out / 'series.npz',
        figures.state_surface(out / 'state_surface.png', r.t, s, r.q, preset.law.q_desired,
                              f'q(t, s), {label}', q_rest=None if rest is None else rest.q,
                              caption=caption),
        figures.error_plot(out / 'error.png', r.t, r.e, None if rest is None else rest.e,
                           f'tracking weighted error e(t), {label}', caption=caption),
        figures.moment_plot(out / 'moment.png', r.t, r.tau, f'tendon moment, {label}',
                            preset=preset, first_state=(r.q[0], r.q_t[0]),
                            tau_rest=None if rest is None else rest.tau, caption=caption),
        figures.lyapunov_plot(out / 'lyapunov.png', r.t, run.lyapunov, slopes,
                              f'V(t) of (3.13), {label}', gravity=bool(preset.plant.rho_g),
                              abscissa=(run.plant_spectrum or run.certificate.spectrum).abscissa,
                              caption=caption, **about),
        *save_all(shape_figures(preset, r.t, r.q, preset.law.q_desired, rest, label), out),
    ]


def _print_summary(summary: dict) -> None:
    print(f'simulated {summary["duration"]:g} s on {summary["nodes"]} nodes, dt '
          f'{summary["dt"]:g} s, {summary["steps"]} steps in {summary["wall_s"]:.3g} s wall '
          f'({summary["real_time_factor"]:.0f}x real time)')
    state = 'DIVERGED' if summary['diverged'] else 'bounded'
    print(f'final e {summary["final_e"]:+.6g} (predicted {summary["predicted_final_e"]:+.6g}),'
          f' max |q| {summary["max_abs_q"]:.4g} rad, {state}; certificate says '
          f'{"stable" if summary["certified_stable"] else "unstable"} '
          f'(abscissa {summary["spectral_abscissa"]:+.4g} 1/s)')
    if summary['plant_overrides']:
        print(f'simulated plant differs from the arm of the law: {_overrides(summary)}; its '
              f'closed loop has abscissa {summary["plant_spectral_abscissa"]:+.4g} 1/s')
    from hyperarm_control.law.metrics import limit_warning
    if summary['at_limit_fraction'] is None:
        from hyperarm_sim.physics.simulate import MAX_SAMPLES
        print('the moment against the actuator limit: not judged, the run records only every '
              f'n-th control period (a run of at most {MAX_SAMPLES} periods records them all)')
    elif warning := limit_warning(summary['at_limit_fraction'],
                                  summary['limit_switch_fraction']):
        print(warning)


def _overrides(data: dict) -> str:
    return ', '.join(f'{k} {v:g}' if isinstance(v, float) else f'{k} {v}'
                     for k, v in data['plant_overrides'].items())


def _simulate(args, spec: str) -> int:
    from hyperarm_control.law.closed_loop import run_closed_loop
    from hyperarm_control.law.presets import Preset
    preset = Preset.load(spec, args.overrides)
    run = run_closed_loop(preset, args.duration)
    summary = run.summary()
    written = _write_outputs(args.out, run) if args.out is not None else []
    if args.json:
        print(json.dumps(summary))
    else:
        _print_summary(summary)
        for path in written:
            print(f'wrote {path}')
    return 0


def _interrupt(signum, frame) -> None:
    # Only the first stops the run: a second Ctrl-C must not cut short the stopping of the
    # processes the demo started (bounded: STOP_GRACE_S, then a kill). While it stops them
    # the demo holds any signal itself (demo.signals_held).
    for each in (signal.SIGINT, signal.SIGTERM):
        signal.signal(each, signal.SIG_IGN)
    raise KeyboardInterrupt


def _demo(args) -> int:
    if args.allow_set and args.view is None:
        raise ParameterError('--allow-set', 'needs --view')
    # Both are the demo's own, before anything that takes time: a non-interactive shell (a
    # script) starts `hyperarm demo &` with SIGINT ignored, and Python keeps that, so
    # `kill -INT` would leave the nodes running.
    for each in (signal.SIGINT, signal.SIGTERM):
        signal.signal(each, _interrupt)
    from hyperarm_control.ros.demo import DemoError, run_demo
    from hyperarm_control.law.presets import Preset
    preset = Preset.load(args.preset)
    if args.view is not None:
        if not 0 < args.view < 65536:
            raise ParameterError('--view', 'must be a port, 1 to 65535', args.view)
        print(f'hyperarm demo: Foxglove: open ws://{VIEW_HOST}:{args.view} (layout: '
              'foxglove/hyperarm_layout.json, docs/FOXGLOVE.md)', file=sys.stderr)
    try:
        summary = run_demo(Path(preset.source), args.duration, not args.free_run, args.out,
                           record=not args.no_record, animate=not args.no_animation,
                           view_port=args.view, view_allow_set=args.allow_set)
    except DemoError as err:
        print(f'hyperarm demo: error: {err} (logs in {args.out})', file=sys.stderr)
        return 1
    written = ['logs', 'tracking.npz', *summary['figures']]
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f'{summary["mode"]} loop over DDS for {summary["duration_s"]:.3g} s on '
          f'{preset.source}')
    print(f'final e {summary["final_e"]:+.6g} (certificate predicts '
          f'{preset_prediction(preset):+.6g}), settling time (2 %) '
          f'{summary["settling_time_s"]:.4g} s')
    print(f'loop latency p50 {summary["latency_p50_ms"]:.3f} ms, p99 '
          f'{summary["latency_p99_ms"]:.3f} ms, {summary["lost_commands"]} lost commands, '
          f'{summary["answered_commands"]} answered')
    print(f'gravity: ||h(q)|| / ||q|| reached {summary["gravity_ratio_max"]:.4g} against the '
          f'bound eta = {summary["eta"]:.4g} of (2.4)')
    if summary['animation']:
        written.append(Path(summary['animation']).name)
    print(f'{", ".join(written)} in {args.out}')
    if summary['bag']:
        print(f'bag (rosbag2, MCAP) in {summary["bag"]}: hyperarm analyze {summary["bag"]}')
    return 0


def preset_prediction(preset) -> float:
    """Return the steady e that the certificate predicts for ``preset``."""
    from hyperarm_control.law.stability import desired_equilibrium
    return desired_equilibrium(preset.model, preset.law).closed_loop_final_e


def _analyze(args) -> int:
    from hyperarm_control.records.analyze import (analyze_bag, compare_figure, COMPARED,
                                                  LATENCY_FIGURE, report_lines, write_plots)
    from hyperarm_control.records.run_analysis import public
    if args.fps is not None and args.animate is None:
        raise ParameterError('--fps', 'sets the frame rate of --animate FILE, which is not '
                             'given', args.fps)
    if args.animate is not None:
        from hyperarm_control.records.animation import check_target, DEFAULT_FPS
        args.fps = DEFAULT_FPS if args.fps is None else args.fps
        check_target(args.animate, args.fps)  # an .mp4 without ffmpeg: one line, no work
    metrics, warning = analyze_bag(args.bag, args.params)
    if warning:
        print(f'hyperarm analyze: warning: {warning}', file=sys.stderr)
    other = None
    if args.compare is not None:
        other, warning = analyze_bag(args.compare, args.params)
        if warning:
            print(f'hyperarm analyze: warning: {warning}', file=sys.stderr)
    written = []
    if args.plots is not None:
        written = write_plots(metrics, args.plots, args.bag.name)
        if LATENCY_FIGURE not in {path.name for path in written}:
            print(f'hyperarm analyze: warning: no command in {args.bag} answers a state: no '
                  f'{LATENCY_FIGURE}', file=sys.stderr)
        if other is not None:
            written.append(compare_figure(args.plots, [(args.bag.name, metrics),
                                                       (args.compare.name, other)]))
    if args.animate is not None:
        from hyperarm_control.records.animation import animate_run, AnimationError
        try:
            written.append(animate_run(args.animate, metrics, args.fps, args.bag.name))
        except AnimationError as err:  # ffmpeg failed: its last line, not a traceback
            print(f'hyperarm analyze: error: {err}', file=sys.stderr)
            return 1
    if args.json:
        data = public(metrics)
        if other is not None:
            data['compare'] = public(other)
        print(json.dumps(data))
        return 0
    print('\n'.join(report_lines(metrics)))
    if other is not None:
        print()
        print('\n'.join(report_lines(other)))
        print(f'\n{"metric":<24} {args.bag.name:>16} {args.compare.name:>16}')
        for key in COMPARED:
            a, b = public(metrics)[key], public(other)[key]
            print(f'{key:<24} {_cell(a):>16} {_cell(b):>16}')
    for path in written:
        print(f'wrote {path}')
    return 0


def _cell(value) -> str:
    return 'n/a' if value is None else f'{value:.5g}'


def _recover(args) -> int:
    from hyperarm_control.records.bag_writer import recover_bag
    from hyperarm_control.records.bag_reader import bag_files
    bag_files(args.bag)  # a missing path or an empty directory: BagReadError
    result = recover_bag(args.bag)
    if not result.error:
        print(f'{args.bag}: already complete ({result.messages} messages); left alone')
    else:
        print(f'{args.bag}: recovered {result.messages} messages on {result.topics} topics '
              f'(the original stopped with {result.error}); the original is kept as '
              f'{result.backup}')
    return 0


def _param(args) -> int:
    needed = PARAM_VERBS[args.verb]
    given = tuple(a for a in ('name', 'value') if getattr(args, a) is not None)
    if given != needed:
        usage = ' '.join(['NODE', *(a.upper() for a in needed)])
        print(f'hyperarm param: error: {args.verb} takes {usage} (see hyperarm param --help)',
              file=sys.stderr)
        return 2
    from hyperarm_control.ros.commands.param import run
    return run(args)


def _check_limits(args) -> None:
    """
    Refuse a value outside its descriptor's [low, high], as the nodes do (``k1 = -1``).

    The schema's rules do not include those limits: rclpy and the node's own check
    (``node_support.within_limits``) apply them, so without this the CLI certified, swept
    and simulated gains that the controller refuses. The message is the node's.
    """
    spec = args.preset if args.command == 'demo' else getattr(args, 'params', None)
    values = read_params_file(resolve_preset(spec)) if spec is not None else {}
    values.update(parse_override(text) for text in getattr(args, 'overrides', ()))
    for name, value in values.items():
        field = FIELDS[name]
        if field.low is not None and isinstance(value, float) \
                and not field.low <= value <= field.high:
            raise ParameterError(name, f'must be in [{field.low:g}, {field.high:g}]', value)


def _view(args) -> int:
    namespace = '/' + args.namespace.strip('/')
    if not re.fullmatch(r'(/[A-Za-z_][A-Za-z0-9_]*)*/?', namespace):
        raise ParameterError('--namespace', 'must be a ROS namespace: /-separated names of '
                             'letters, digits and _, none starting with a digit', args.namespace)
    from hyperarm_control.view import channels
    if args.layout_out is not None:
        layout = channels.namespaced_layout(channels.load_layout(), namespace)
        args.layout_out.write_text(json.dumps(layout, indent=2) + '\n')
        print(f'wrote {args.layout_out} (topics in {namespace})')
        return 0
    from hyperarm_control.ros.view_node import run_view
    return run_view(namespace, args.host, args.port, args.allow_set)


def strict_failures(data: dict) -> list[str]:
    """
    Say why ``certify --strict`` fails, from its JSON: nothing when every verdict holds.

    The loops that decide are the ones a digital controller meets: the law's arm in
    continuous time, the simulated plant when plant.* differs from it, and the arm's
    sampled-data loop, converged. The simulator's own sampled loop speaks for its grid and
    dt, not for the arm, so it is reported but does not decide.
    """
    failures = []
    if not data['stable']:
        failures.append('the full closed loop is not certified stable (spectral abscissa '
                        f'{data["spectral_abscissa"]:+.4g} 1/s)')
    if data['plant_overrides'] and not data['plant_stable']:
        failures.append('the simulated plant (plant.*) is unstable under this law (spectral '
                        f'abscissa {data["plant_spectral_abscissa"]:+.4g} 1/s)')
    arm = data['sampled_data']['arm']
    if arm['verdict'] != 'stable':
        value = 'n/a' if arm['abscissa'] is None else f'{arm["abscissa"]:+.4g} 1/s'
        failures.append(f"the arm's sampled-data loop is {arm['verdict']} (abscissa {value}, "
                        f'law held for {arm["control_period"]:g} s)')
    return failures


STUDIES = {'nyquist': nyquist_command, 'sweep': sweep_command, 'tune': robust_command}
"""The paper's analysis (hyperarm_control.study), by subcommand: each adds its parser."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hyperarm`` console script."""
    args = build_parser().parse_args(argv)
    try:
        if args.command == 'param':
            return _param(args)
        _check_limits(args)
        if args.command == 'certify':
            from hyperarm_control.law.presets import Preset
            from hyperarm_control.law.proof_check import proof_report
            from hyperarm_control.law.recovery import recovery_window
            from hyperarm_control.law.sampled_arm import preset_arm_spectrum
            from hyperarm_control.law.sampled_data import sampled_spectrum, simulator_loop
            from hyperarm_control.law.stability import certify
            preset = Preset.load(args.params, args.overrides)
            certificate = certify(preset.model, preset.law)
            data = certificate.to_dict()
            data.update(proof_report(preset.model, preset.law, certificate.weights))
            one_period = sampled_spectrum(preset)
            # Two questions, two names: what the arm does under a digital controller
            # (converged), and what the simulator node does at its own grid and dt.
            data['sampled_data'] = {
                'arm': {'loop': 'arm'} | preset_arm_spectrum(preset).to_dict(),
                'simulator': simulator_loop(preset) | one_period.to_dict()}
            data['rest_beyond_limit'] = abs(data['equilibrium_tau']) >= preset.gains.tau_limit
            data.update(_plant_certificate(preset))
            data['recovery_window'] = recovery_window(preset, certificate, one_period).to_dict()
            report = robust_command.uncertainty_report(preset, args)
            if report is not None:
                data['uncertainty'] = report
            data['strict_failures'] = strict_failures(data)
            if args.json:
                print(json.dumps(data))
            else:
                _print_certificate(data, preset)
                if data['plant_overrides']:
                    print(f'simulated plant (plant.*): {_overrides(data)}: '
                          f'{"STABLE" if data["plant_stable"] else "UNSTABLE"} under this law '
                          f'(spectral abscissa {data["plant_spectral_abscissa"]:+.6g} 1/s)')
                arm, sim = data['sampled_data']['arm'], data['sampled_data']['simulator']
                plant = 'plant.*' if data['plant_overrides'] else 'the arm of arm.*'
                table = ', '.join(f'{level["modes"]} lost' if level['abscissa'] is None
                                  else f'{level["modes"]} {level["abscissa"]:+.6g}'
                                  for level in arm['refinement'])
                verdict = {'stable': 'STABLE', 'unstable': 'UNSTABLE',
                           'marginal': 'MARGINAL (within the tolerance of 0): no verdict',
                           'unconverged': 'UNCONVERGED: no verdict'}[arm['verdict']]
                change = 'n/a' if arm['change'] is None else f'{arm["change"]:.2g}'
                value = 'n/a' if arm['abscissa'] is None else f'{arm["abscissa"]:+.6g}'
                print(f'sampled-data loop of the arm ({plant}, law (3.3) held for '
                      f'{arm["control_period"]:g} s, exact hold on the modal model): '
                      f'{verdict}  (abscissa {value} 1/s; last '
                      f'refinement changed it by {change}, tolerance {arm["tolerance"]:.3g})')
                print(f'  refinement [modes abscissa 1/s]: {table}')
                print(f'sampled-data loop as simulated (the simulator: {sim["integrator"]} on '
                      f'{sim["nodes"]} nodes, dt {sim["dt"]:g} s, law held for '
                      f'{sim["control_period"]:g} s, {plant}): '
                      f'{"STABLE" if sim["stable"] else "UNSTABLE"}  (one-period spectral '
                      f'radius {sim["spectral_radius"]:.6g}, {sim["abscissa"]:+.6g} 1/s)')
                if arm['stable'] is not None and arm['stable'] != sim['stable']:
                    print("NOTE: the simulator and the arm disagree: the simulator's verdict "
                          "belongs to its grid and dt, the arm's to the PDE")
                window = data['recovery_window']
                if window['window_s'] is None:
                    print(f'recovery window: not applicable: {window["reason"]}')
                else:
                    low, high = window['bracket']
                    length = f'{low:g} s (bisection bracket {low:g} to {high:g} s)' \
                        if math.isfinite(window['window_s']) else \
                        f'inf (more than the {low:g} s searched)'
                    print(f'recovery window: {length} of open loop under the safe moment '
                          f'{window["safe_moment"]:g} N m from the rest point q*, after which '
                          f'the law brings every node within {window["tolerance"]:g} rad '
                          f'and {window["tolerance"]:g} rad/s of q* for the last '
                          f'{window["dwell_s"]:g} s of {window["horizon_s"]:g} s')
                if data['rest_beyond_limit']:
                    rest = abs(data['equilibrium_tau'])
                    print(f'NOTE: the rest point needs |tau*| = {rest:.4g} N m, beyond '
                          f'tau_limit {preset.gains.tau_limit:g} N m: the loop rests at the '
                          'limit instead, which neither spectrum above describes')
                if report is not None:
                    print('\n'.join(robust_command.uncertainty_lines(report)))
            if args.strict and data['strict_failures']:
                for reason in data['strict_failures']:
                    print(f'hyperarm certify: --strict: {reason}', file=sys.stderr)
                return 1
            return 0
        if args.command == 'view':
            return _view(args)
        if args.command == 'play':
            return play_command.run(args)
        if args.command == 'call':
            return call_command.run(args)
        if args.command == 'simulate':
            return _simulate(args, args.params)
        if args.command == 'analyze':
            return _analyze(args)
        if args.command == 'recover':
            return _recover(args)
        if args.command in STUDIES:
            return STUDIES[args.command].run(args)
        if args.out is None:
            args.out = Path('runs') / datetime.now().strftime('%Y%m%d-%H%M%S')
        if args.offline:
            args.overrides = []
            return _simulate(args, args.preset)
        return _demo(args)
    except (ParameterError, BagReadError, AnalysisError, BagWriteError) as err:
        print(f'hyperarm {args.command}: error: {err}', file=sys.stderr)
        return 2
    except BrokenPipeError:  # `hyperarm ... | head`: the reader left, as a pipe's reader may
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as err:
        where = f'{err.filename}: ' if err.filename else ''
        print(f'hyperarm {args.command}: error: {where}{err.strerror or err}', file=sys.stderr)
        return 1
    except ComputationError as err:  # a numerical self-check failed: a bug, said in a line
        print(f'hyperarm {args.command}: internal error: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'hyperarm {args.command}: interrupted; every process it started is stopped',
              file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
