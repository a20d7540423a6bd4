# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
Argument types of the hyperarm commands (argparse ``type=``): one-line errors, sane sizes.

A gain, a constant or a bound beyond MAGNITUDE belongs to no arm, and its products overflow
the spectra's arithmetic into nan; an axis or a sample count beyond its cap would exhaust
memory before a number came out. Both are refused here, where the user can be told why.
"""

import argparse
import math
from pathlib import Path
from typing import Callable

MAGNITUDE = 1.0e9
"""Largest |value| of a gain, a constant or a bound on one."""
MAX_AXIS = 4096
"""Most gains along one axis of a gain map."""
MAX_SAMPLES = 100_000
"""Most seeded samples of an uncertainty box."""
SETTLING_GRID = 16
"""Simulated points per axis of a gain map at most (every ceil(N / 16)-th gain)."""
GAIN_SPAN = (0.01, 10.0)
"""Default bounds of each gain in a search, as multiples of the preset's: (0, 10x] in effect."""
SEARCH_NODES = 51
"""Grid of a gain search; the result is verified on the preset's own grid."""
DEFAULT_SAMPLES = 32
"""Seeded uniform samples evaluated beside the corners."""

ALIASES: dict[str, str] = {
    'c': 'arm.elastic',
    'EI': 'arm.bending_stiffness',
    'b': 'arm.damping',
    'rho_g': 'arm.rho_g',
    'I_rho': 'arm.inertia_density',
}
"""Short names of the constants that may be uncertain, and their dotted parameter names."""


def number(text: str, what: str = 'a number') -> float:
    """Return ``text`` as a finite float of at most MAGNITUDE, or a one-line error."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'must be {what} (got {text!r})') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'must be {what}, finite (got {text})')
    if abs(value) > MAGNITUDE:
        raise argparse.ArgumentTypeError(f'must be {what} of magnitude at most '
                                         f'{MAGNITUDE:g} (got {text})')
    return value


def positive(what: str = 'a number') -> Callable[[str], float]:
    """Return an argparse type for a finite number > 0, named ``what`` in its errors."""
    def read(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'must be {what} (got {text!r})') from None
        if not (math.isfinite(value) and value > 0.0):
            raise argparse.ArgumentTypeError(f'must be {what}, finite and > 0 (got {text})')
        return value
    return read


def count(minimum: int, maximum: int) -> Callable[[str], int]:
    """Return an argparse type for a whole number in [minimum, maximum]."""
    def read(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'must be an integer (got {text!r})') from None
        if not minimum <= value <= maximum:
            raise argparse.ArgumentTypeError(f'must be in [{minimum}, {maximum}] (got {value})')
        return value
    return read


def figure_path(text: str) -> Path:
    """Return ``text`` as a path whose suffix names a format matplotlib writes."""
    from matplotlib.backend_bases import FigureCanvasBase
    formats = FigureCanvasBase.get_supported_filetypes()
    suffix = Path(text).suffix.lstrip('.').lower()
    if suffix not in formats:
        raise argparse.ArgumentTypeError(
            f'must end in a figure format ({", ".join(sorted(formats))}) (got {text!r})')
    return Path(text)
