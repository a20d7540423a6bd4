# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""A short soak (bench/soak.py): every window reported, no node lost, memory measured."""

import json
import subprocess
import sys

import pytest
from ros_harness import new_domain, ROOT, ros_env

pytestmark = pytest.mark.ros


def test_a_short_soak_reports_every_window_with_all_three_processes():
    proc = subprocess.run([sys.executable, str(ROOT / 'bench' / 'soak.py'), '--duration', '4',
                           '--floor', '1', '--window', '2', '--json'],
                          env=ros_env(new_domain()), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout)
    windows = report['windows']
    assert len(windows) == 2 and [w['from_s'] < 4 for w in windows] == [True] * 2
    for w in windows:  # no timing assertion: only that each figure is there
        assert set(w['rss_mb']) == {'sim', 'controller', 'recorder'}
        assert all(mb > 0 for mb in w['rss_mb'].values())  # all three alive in every window
        assert w['answered'] > 0 and w['p99_ms'] is not None
    assert set(report['rss_growth_mb']) == {'sim', 'controller', 'recorder'}
    assert sum(w['lost'] for w in windows) <= report['lost_total']
