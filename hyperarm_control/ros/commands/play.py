# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
``hyperarm play BAG``: republish a recorded bag on its topics, for installs without rosbag2.

Building the parser imports nothing of ROS; ``run`` starts the player node
(:mod:`hyperarm_control.ros.player_node`) in this process. ``python -m`` this module is the
same command on its own.
"""

import argparse
import sys
from typing import Sequence

from hyperarm_control.study import arguments

DESCRIPTION = """\
Republish the messages of a bag (a directory with metadata.yaml, or an .mcap file) on their
topics, with the QoS their writers offered, in log-time order and at their recorded timing.
A bag that records /clock (a lockstep run) has its own clock replayed; otherwise a clock taken
from log time is published on /clock at 40 Hz. Pause and resume over the node's service:
  hyperarm call /hyperarm_player/pause false     (true pauses)
  ros2 service call /hyperarm_player/pause std_srvs/srv/SetBool "{data: false}"
A bag that cannot be replayed whole (not ros2 MCAP, not cdr, a type not installed here or of
another version) is refused with one line and exit status 2."""


_rate = arguments.positive('a speed factor')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``play``'s arguments to ``parser``."""
    parser.add_argument('bag', metavar='BAG', help='bag directory or .mcap file')
    parser.add_argument('--rate', type=_rate, default=1.0, metavar='R',
                        help='speed factor (default: 1; 2 plays twice as fast)')
    parser.add_argument('--loop', action='store_true',
                        help='play again from the first message at the end, until Ctrl-C')
    parser.add_argument('--start-paused', action='store_true',
                        help='publish nothing until ~/pause is called with data false '
                        '(hyperarm call /hyperarm_player/pause false)')
    parser.add_argument('--topic', dest='topics', action='append', metavar='TOPIC',
                        help='replay only this topic (repeatable; default: every topic)')


def add_parser(commands) -> argparse.ArgumentParser:
    """Add the ``play`` subcommand to the CLI's subparsers."""
    play = commands.add_parser('play', help='republish a bag on its topics, without rosbag2',
                               description=DESCRIPTION,
                               formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(play)
    return play


def run(args: argparse.Namespace) -> int:
    """Replay ``args.bag``; return the exit code (2, after one line, for a bag refused)."""
    from hyperarm_control.ros.player_node import play
    return play(args.bag, rate=args.rate, loop=args.loop, start_paused=args.start_paused,
                topics=args.topics)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line usage error, as the ``hyperarm`` CLI's."""

    def error(self, message: str) -> None:
        """Print one line and exit 2."""
        self.exit(2, f'{self.prog}: error: {message} (see {self.prog} --help)\n')


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``hyperarm play`` on its own."""
    parser = _Parser(prog='hyperarm play', description=DESCRIPTION,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
