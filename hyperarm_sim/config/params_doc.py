# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Generate docs/PARAMETERS.md from the parameter schema, which comes from the config dataclasses.

Run from the source tree: ``python3 -m hyperarm_sim.config.params_doc > docs/PARAMETERS.md``.
test/test_params.py fails when the file differs from what this writes.
"""

import math
import sys
from typing import Any

from hyperarm_sim.config.params import (defaults, Field, FIELDS, NODE_SECTIONS, params_text,
                                        SCHEMA, section_key, SHARED, SOURCES)
from hyperarm_sim.config.typed import parameters
from hyperarm_sim.interface import CONTROLLER_NODE, SIM_NODE

COMMAND = 'python3 -m hyperarm_sim.config.params_doc > docs/PARAMETERS.md'
"""How to regenerate the file, from the root of the source tree."""

READERS = {SHARED: 'every node', SIM_NODE: 'the simulator', CONTROLLER_NODE: 'the controller'}

ROS_TYPES = {float: 'double', int: 'integer', bool: 'bool', str: 'string'}
"""A schema type's name as ``ros2 param describe`` states it."""


def yaml_value(value: Any) -> str:
    """Return ``value`` as a params file writes it: 1.0, .inf, true, none."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float) and math.isinf(value):
        return '.inf' if value > 0 else '-.inf'
    return str(value)


def value_range(field: Field) -> str:
    """Return what a field's value must be: descriptor limits, else its dataclass's rule."""
    if field.low is not None:
        return f'[{field.low:g}, {field.high:g}]'
    if field.rule:
        return field.rule
    return 'finite' if field.kind is float else '—'


def _cell(text: str) -> str:
    return text.replace('|', '\\|')


def _row(field: Field, section: str) -> str:
    others = [section_key(s) for s in field.sections if s != section]
    meaning = field.doc + (f'. Also read from `{"`, `".join(others)}`: set it in every '
                           'section or in none' if others else '')
    cells = (f'`{field.name}`', ROS_TYPES[field.kind], f'`{yaml_value(field.default)}`',
             field.unit or '—', value_range(field), 'live' if field.live else 'read-only',
             meaning, f'`{field.source}`')
    return '| ' + ' | '.join(_cell(c) for c in cells) + ' |'


def render() -> str:
    """Return the text of docs/PARAMETERS.md."""
    lines = [
        '# Parameters',
        '',
        f'Generated from the config dataclasses by `{COMMAND}`, run from the root of the '
        'source tree with the Python that runs hyperarm. Do not edit it by hand: '
        'test/test_params.py fails when it is stale.',
        '',
        'Every hyperarm parameter is a field of a frozen dataclass, which holds its default, '
        'its meaning and unit, its limits and whether it is live. The ROS parameter schema '
        "(`config.params.SCHEMA`), the nodes' parameter descriptors and this page are "
        'generated from those fields.',
        '',
        'A params file has up to three sections. `/**` holds the arm constants that every node '
        "reads; `/**/hyperarm_sim` and `/**/hyperarm_controller` hold each node's own "
        'settings, and match that node in any namespace. Nested keys are the dotted names '
        '(`arm:` / `length:` is `arm.length`). A parameter that two nodes read must be set in '
        'both sections or in neither.',
        '',
        '- **live**: `ros2 param set` changes it on the running node; **read-only** '
        'parameters are fixed at start-up.',
        '- **range**: `[low, high]` is a hard limit of the parameter descriptor, checked by '
        'rclpy before the node sees the value. Other rules (`> 0`, `>= 5`, a list of names) '
        'are checked when the node, or the CLI, builds the settings from the values; '
        '`finite` excludes NaN and infinities.',
        '- **defined in**: the dataclass field that declares the parameter.',
    ]
    for section in NODE_SECTIONS:
        lines += ['', f'## `{section_key(section)}`: {READERS[section]}', '',
                  '| name | type | default | unit | range | live | meaning | defined in |',
                  '|---|---|---|---|---|---|---|---|']
        lines += [_row(f, section) for f in SCHEMA if section in f.sections]
    lines += ['', '## Where they are defined', '',
              '| dataclass | module | name prefix | sections |', '|---|---|---|---|']
    owners: dict[type, dict[str, None]] = {}
    for cls, _ in SOURCES:
        for p in parameters(cls):
            owners.setdefault(p.owner, {}).update(dict.fromkeys(FIELDS[p.name].sections))
    for owner, sections in owners.items():
        lines.append(f'| `{owner.__name__}` | `{owner.__module__}` | '
                     f'{f"`{owner.PREFIX}`" if owner.PREFIX else "—"} | '
                     f'{", ".join(f"`{section_key(s)}`" for s in sections)} |')
    lines += ['', '## Every default, as a params file', '', '```yaml',
              params_text(defaults()).rstrip(), '```', '']
    return '\n'.join(lines)


def main() -> int:
    """Print docs/PARAMETERS.md on stdout."""
    sys.stdout.write(render())
    return 0


if __name__ == '__main__':
    sys.exit(main())
