# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Run metrics computed from time series, shared by the demo and the bag analysis."""

import numpy as np


def settling_time(t: np.ndarray, e: np.ndarray, band: float = 0.02) -> float:
    """
    Return the time from t[0] after which e stays within ``band`` of its final value.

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
        return 0.0
    return float(t[min(outside[-1] + 1, t.size - 1)] - t[0])
