# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
``hyperarm play`` in a process of its own, started paused and resumed once its readers follow.

A DDS writer sees a new reader a little before that reader takes its samples, and a volatile
sample sent in between is lost: so the player starts with ``--start-paused``, the test waits
until every reader it needs is subscribed, gives discovery a second to finish, and resumes
it over ``~/pause`` with ``hyperarm call``, as a user without ros2cli would. The player then
ends by itself at the end of the bag.
"""

from contextlib import contextmanager
from pathlib import Path
import re
import subprocess
import sys
from typing import Callable, Iterator

from ros_harness import logged_process, Probe, ros_env

PLAYER = 'hyperarm_player'
PLAY = [sys.executable, '-m', 'hyperarm_control.ros.commands.play']
"""``hyperarm play``, before the CLI names it: the same parser and the same run."""
CLI = [sys.executable, '-m', 'hyperarm_control.cli']


@contextmanager
def player_process(domain: int, bag: Path, *args: str) -> Iterator[subprocess.Popen]:
    """Run ``hyperarm play BAG --start-paused ARGS``; its output is in ``proc.stdout``."""
    with logged_process(PLAY + [str(bag), '--start-paused', *args], 'hyperarm play',
                        env=ros_env(domain)) as proc:
        yield proc


def follows(p: Probe, node: str, topic: str) -> bool:
    """Whether ``node`` has subscribed to ``topic``."""
    return any(i.node_name == node for i in p.node.get_subscriptions_info_by_topic(topic))


def resume(p: Probe, proc: subprocess.Popen, ready: Callable[[], bool]) -> str:
    """Resume a paused player once ``ready()``; return the service's answer."""
    p.spin_until(lambda: ready() or proc.poll() is not None, 120, 'the readers to follow')
    assert proc.poll() is None, 'the player ended while paused'
    p.spin_for(1.0)  # the readers' discovery of the player, which the graph does not show
    domain = p.node.context.get_domain_id()
    call = subprocess.run(CLI + ['call', f'/{PLAYER}/pause', 'false', '--timeout', '60'],
                          env=ros_env(domain), capture_output=True, text=True, timeout=120)
    assert call.returncode == 0 and call.stderr == '', call.stderr
    return call.stdout


def replayed(proc: subprocess.Popen, timeout: float = 300) -> int:
    """Wait for the player to finish the bag (exit 0); return how many messages it sent."""
    assert proc.wait(timeout) == 0
    proc.stdout.seek(0)
    text = proc.stdout.read()
    found = re.search(r'replayed (\d+) messages', text)
    assert found, text[-2000:]
    return int(found.group(1))
