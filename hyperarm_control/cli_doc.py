# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Generate docs/CLI.md from the ``hyperarm`` argument parser: every command, every option.

Run from the source tree: ``python3 -m hyperarm_control.cli_doc > docs/CLI.md``.
test/test_cli.py fails when the file differs from what this writes.
"""

import argparse
from functools import partial
import sys

from hyperarm_control.cli import build_parser

COMMAND = 'python3 -m hyperarm_control.cli_doc > docs/CLI.md'
"""How to regenerate the file, from the root of the source tree."""

WIDTH = 99
"""Columns of the help text: fixed, so that the page does not depend on the terminal."""


def commands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """Return the subcommand parsers of ``parser``, by name, in the order they were added."""
    # argparse has no public accessor for subparsers; its action is the documented return
    # value of add_subparsers(), and sphinx-argparse reads .choices the same way.
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def help_text(parser: argparse.ArgumentParser) -> str:
    """Return ``parser``'s --help at :data:`WIDTH` columns, whatever the terminal's."""
    kind = parser.formatter_class
    parser.formatter_class = partial(kind, width=WIDTH)
    try:
        return parser.format_help().rstrip()
    finally:
        parser.formatter_class = kind


def render() -> str:
    """Return the text of docs/CLI.md."""
    parser = build_parser()
    found = commands(parser)
    lines = [
        '# The `hyperarm` command line',
        '',
        f'Generated from the argument parser by `{COMMAND}`, run from the root of the source '
        'tree with the Python that runs hyperarm. Do not edit it by hand: test/test_cli.py '
        'fails when it is stale. Each section is the `--help` of one command.',
        '',
        'Exit status: 0 on success; 2 for a bad argument, parameter, params file or bag, with '
        'one line on stderr naming it; 1 when a run fails (a node that does not answer, a '
        'refused `param set`, `certify --strict` on a loop that is not certified stable); 130 '
        'after Ctrl-C.',
        '',
        'Commands: ' + ', '.join(f'[`{name}`](#hyperarm-{name})' for name in found) + '.',
        '',
        '## `hyperarm`',
        '',
        '```',
        help_text(parser),
        '```',
    ]
    for name, sub in found.items():
        lines += ['', f'## `hyperarm {name}`', '', '```', help_text(sub), '```']
    lines.append('')
    return '\n'.join(lines)


def main() -> int:
    """Print docs/CLI.md on stdout."""
    sys.stdout.write(render())
    return 0


if __name__ == '__main__':
    sys.exit(main())
