# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""Run metrics computed from time series, shared by the demo and the bag analysis."""

import math

import numpy as np

CHATTER_FRACTION = 0.1
"""Above this fraction of periods swinging between the limits, the loop is said to chatter."""
SWING_LEVEL = 0.9
"""Of the actuator limit: a change of sign between moments this large is a swing."""
SETTLING_BAND = 0.02
"""The band of the settling time: 2 % of the largest excursion from the final e."""
LAST_STRETCH = 0.1
"""Of the run's span: e must stay in its band over at least this last part of the run, and
its swing there must not be its largest, to count as settled. The band is drawn about the
last sample, so e that grows (or still swings) enters it in the last few samples anyway."""


def settling_time(t: np.ndarray, e: np.ndarray, band: float = SETTLING_BAND,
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


def unsettled(t: np.ndarray, e: np.ndarray, band: float = SETTLING_BAND) -> str:
    """
    Return why e(t) has not settled, or '' where it has.

    The settling time's band is centred on the last sample, so a growing e settles by that
    rule, in its last samples (e^(3t) at 1 kHz: at 2.99 s of 3 s). It is judged by growth
    instead: e is not finite, or its swing (max - min) over the last :data:`LAST_STRETCH` of
    the run is the largest of any such stretch, or e leaves its band within that last
    stretch (still swinging, or cut short).
    """
    t, e = np.asarray(t, dtype=float), np.asarray(e, dtype=float)
    if not np.all(np.isfinite(e)):
        return 'e is not finite'
    if t.size < 2:
        return 'a single sample'
    span = float(t[-1] - t[0])
    stretches = int(round(1.0 / LAST_STRETCH))
    which = np.minimum((stretches * (t - t[0]) / span).astype(int), stretches - 1)
    swings = np.array([np.ptp(e[which == k]) if np.any(which == k) else 0.0
                       for k in range(stretches)])
    if swings[-1] > 0.0 and swings[-1] >= swings[:-1].max():
        return f'e grows: its largest swing is in the last {LAST_STRETCH:.0%} of the run'
    if settling_time(t, e, band) > (1.0 - LAST_STRETCH) * span:
        return (f'e leaves its {band * 100:g} % band within the last {LAST_STRETCH:.0%} of '
                'the run')
    return ''


def limit_counts(tau: np.ndarray, before: float, limit: float) -> tuple[int, int, float]:
    """
    Count the moments at the actuator limit, and the swings from near one limit to the other.

    ``before`` is the moment just before ``tau`` (NaN if none). Return (at the limit,
    swings, the last moment). A swing is a change of sign between two periods each at
    ``SWING_LEVEL`` of the limit or beyond: a loop that does that from one period to the
    next chatters, as a sampled-data loop that is unstable but saturated does. (The law's
    moment on one side can stop just short of the limit, so a swing is not asked to reach it.)
    """
    tau = np.asarray(tau, dtype=float)
    if not tau.size:
        return 0, 0, before
    at = np.abs(tau) >= limit * (1.0 - 1e-12)
    previous = np.concatenate(([before], tau[:-1]))
    near = np.abs(tau) >= SWING_LEVEL * limit
    was_near = np.abs(previous) >= SWING_LEVEL * limit
    swings = near & was_near & (np.sign(tau) != np.sign(previous))
    return int(at.sum()), int(swings.sum()), float(tau[-1])


def limit_metrics(at_limit: int, swings: int, moments: int) -> dict[str, float]:
    """Return the fractions of the applied moments at the limit, and of swings between them."""
    return {'at_limit_fraction': at_limit / moments if moments else math.nan,
            'limit_switch_fraction': swings / (moments - 1) if moments > 1 else math.nan}


def series_limit_metrics(tau: np.ndarray, limit: float) -> dict[str, float]:
    """Return :func:`limit_metrics` of a whole series of applied moments."""
    tau = np.asarray(tau, dtype=float)
    at_limit, swings, _ = limit_counts(tau, math.nan, limit)
    return limit_metrics(at_limit, swings, tau.size)


def limit_warning(at_limit_fraction: float, limit_switch_fraction: float) -> str:
    """Return a warning when the moment was at the actuator limit ('' when it never was)."""
    if not at_limit_fraction or at_limit_fraction != at_limit_fraction:
        return ''
    text = (f'WARNING: the moment was at the actuator limit in {at_limit_fraction:.1%} of its '
            f'periods, and swung from near one limit to the other in '
            f'{limit_switch_fraction:.1%}')
    if limit_switch_fraction > CHATTER_FRACTION:
        text += (': the loop chatters, as a sampled-data loop that is unstable but saturated '
                 'does (hyperarm certify reports the sampled-data loops)')
    return text
