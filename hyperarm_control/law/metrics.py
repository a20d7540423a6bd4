# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Run metrics computed from time series, shared by the demo and the bag analysis."""

import numpy as np


def settling_time(t: np.ndarray, e: np.ndarray, band: float = 0.02,
                  start: float | None = None) -> float:
    """
    Return the time from ``start`` (default t[0]) after which e stays within ``band`` of its end.

    The band is relative to the largest excursion from the final value, |e - e_final|, so a
    run that starts at rest on its target settles at once. NaN for fewer than two samples.
    """
    t, e = np.asarray(t, dtype=float), np.asarray(e, dtype=float)
    if t.size < 2:
        return float('nan')
    deviation = np.abs(e - e[-1])
    limit = band * deviation.max()
    outside = np.nonzero(deviation > limit)[0]
    if outside.size == 0:
        return 0.0 if start is None else float(t[0] - start)
    origin = t[0] if start is None else start
    return float(t[min(outside[-1] + 1, t.size - 1)] - origin)
