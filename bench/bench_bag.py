# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Recording and analysis speed: the recorder at 1 kHz for a minute, then reading that bag.

A free run of the stable preset (1 kHz state at 101 nodes, commands, tracking at 100 Hz,
diagnostics, backbone, /clock-less) is recorded by ``hyperarm_recorder`` as in ``hyperarm
demo``. Dropped messages are counted from the bag itself: every message keeps its writer's
publication sequence number, so a single-writer topic that lost nothing holds every number
from its first to its last. Then the bag is read by ``read_bag`` as ``hyperarm analyze``
reads it (state q and v, and every other topic it uses), with every field, and, in the same
run, by a plain loop that decodes each state message with mcap-ros2-support; all rates are
state messages per second of wall time.

    .venv/bin/python bench/bench_bag.py [--duration 60] [--keep DIR] [--json]
"""

import argparse
import json
import os
from pathlib import Path
import random
import shutil
import sys
import tempfile
import time

from hyperarm_control.law.presets import Preset
from hyperarm_control.records.analyze import analyze_bag
from hyperarm_control.records.bag_reader import read_bag, STATE_TOPIC
from hyperarm_control.records.run_analysis import ANALYSED_FIELDS
from hyperarm_control.ros.demo import DemoError, run_loop
from hyperarm_sim.interface import (BACKBONE, COMMAND, join_namespace, STATE, TENDON_MOMENT,
                                    TRACKING)
from machine import machine
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np

SINGLE_WRITER_TOPICS = tuple(join_namespace('/', t) for t in (STATE, TENDON_MOMENT, COMMAND,
                                                              TRACKING, BACKBONE))


def dropped_by_sequence(mcap: Path) -> dict[str, dict[str, int]]:
    """Per single-writer topic: messages kept, and numbers missing from its sequence."""
    sequences: dict[str, list[int]] = {}
    with mcap.open('rb') as stream:
        reader = make_reader(stream)
        for _, channel, message in reader.iter_messages(topics=list(SINGLE_WRITER_TOPICS)):
            sequences.setdefault(channel.topic, []).append(message.sequence)
    out = {}
    for topic, seq in sequences.items():
        seq = np.unique(seq)
        out[topic] = {'recorded': int(seq.size), 'first_sequence': int(seq[0]),
                      'dropped': int(seq[-1] - seq[0] + 1 - seq.size)}
    return out


def plain_decode_rate(mcap: Path, most: int) -> float:
    """Decode state messages one by one with mcap-ros2-support: state messages per second."""
    count = 0
    start = time.perf_counter()
    with mcap.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=[STATE_TOPIC]):
            np.asarray(msg.position)
            np.asarray(msg.velocity)
            count += 1
            if count >= most:
                break
    return count / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--preset', default='stable')
    parser.add_argument('--duration', type=float, default=60.0, help='free run [s, wall]')
    parser.add_argument('--keep', type=Path, metavar='DIR', help='keep the bag here')
    parser.add_argument('--plain-most', type=int, default=20000,
                        help='state messages the plain loop decodes (it is slow)')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(60, 100)))
    params = Path(Preset.load(args.preset).source)
    tmp = tempfile.mkdtemp(prefix='bench_bag_')
    bag = Path(tmp) / 'run'
    try:
        seen = run_loop(params, args.duration, False, bag, track=False, record=True)
        mcap = next(bag.glob('*.mcap'))
        bag_mb = mcap.stat().st_size / 1e6
        drops = dropped_by_sequence(mcap)
        states = drops[STATE_TOPIC]['recorded']
        read_bag(bag)  # compiles the record walk on a cold cache
        times, times_all = [], []
        for _ in range(3):
            start = time.perf_counter()
            read_bag(bag, fields=ANALYSED_FIELDS)
            times.append(time.perf_counter() - start)
            start = time.perf_counter()
            read_bag(bag)
            times_all.append(time.perf_counter() - start)
        plain = plain_decode_rate(mcap, args.plain_most)
        start = time.perf_counter()
        metrics, _ = analyze_bag(bag)
        analyze_s = time.perf_counter() - start
        if args.keep:
            shutil.copytree(bag, args.keep, dirs_exist_ok=True)
    except DemoError as err:
        sys.exit(f'bench_bag: {err}')
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    read_rate = states / min(times)
    report = {
        **machine(), 'preset': args.preset, 'duration_s': args.duration,
        'recorder': {'topics': drops, 'dropped': sum(d['dropped'] for d in drops.values()),
                     'bag_mb': bag_mb,
                     'loop_latency_p99_ms': float(seen.sim_diagnostics['latency_p99_ms']),
                     'loop_lost_commands': int(seen.sim_diagnostics['lost_commands'])},
        'read': {'state_messages': states, 'read_bag_best_s': min(times),
                 'read_bag_states_per_s': read_rate,
                 'read_bag_all_fields_states_per_s': states / min(times_all),
                 'plain_decode_states_per_s': plain,
                 'speedup': read_rate / plain, 'analyze_total_s': analyze_s,
                 'analyze_final_e': metrics['final_e']},
    }
    if args.json:
        print(json.dumps(report))
        return
    r, d = report['read'], report['recorder']
    print(f'{report["date"]}, {report["machine"]}, {report["cores"]} cores, {args.preset}, '
          f'{args.duration:g} s free run at 1 kHz, 101 nodes')
    for topic, info in drops.items():
        print(f'  {topic:<30} {info["recorded"]:>7} recorded, {info["dropped"]} dropped '
              f'(first sequence number {info["first_sequence"]})')
    print(f'recorder: {d["dropped"]} messages dropped in all; {states / args.duration:,.0f} '
          f'states/s recorded; the loop meanwhile: latency p99 {d["loop_latency_p99_ms"]:.3f} '
          f'ms, {d["loop_lost_commands"]} commands lost')
    print(f'read_bag as analyze reads (q, v): {r["read_bag_states_per_s"]:,.0f} state '
          f'messages/s (best of 3, {r["read_bag_best_s"]:.2f} s for {states}); every field: '
          f'{r["read_bag_all_fields_states_per_s"]:,.0f}/s; plain per-message decode '
          f'{r["plain_decode_states_per_s"]:,.0f}/s: {r["speedup"]:.1f}x')
    print(f'hyperarm analyze of the bag, all metrics: {r["analyze_total_s"]:.2f} s')


if __name__ == '__main__':
    main()
