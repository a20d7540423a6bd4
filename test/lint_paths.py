# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The project's own Python sources, for the linters (never .venv or build trees)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINTED = [str(ROOT / p) for p in ('hyperarm_sim', 'hyperarm_control', 'test', 'bench',
                                  'launch', 'setup.py') if (ROOT / p).exists()]


def python_files() -> list[Path]:
    """Every .py file under the linted paths."""
    files: list[Path] = []
    for entry in map(Path, LINTED):
        files.extend([entry] if entry.is_file() else sorted(entry.rglob('*.py')))
    return files
