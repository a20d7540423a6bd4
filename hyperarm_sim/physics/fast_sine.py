# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
A sine that LLVM can vectorise, within ``ERROR_ULP`` ulp of libm's, for the stepper's load.

libm's ``sin`` is an opaque call per node, so the gravity load h = profile sin q was the one
loop of a step that ran scalar (numba vectorises ``math.sin`` only with Intel's SVML, which
is not a dependency). This sine is arithmetic only:

- range reduction x = k pi + r, |r| <= pi / 2, with pi split Cody–Waite style in three
  doubles of which the first two have 32 significant bits, so k pi_1 and k pi_2 are exact
  for |k| < 2^21, and sin x = (-1)^k sin r;
- sin r = r + r^3 P(r^2), P of degree 7: Chebyshev interpolation of (sin r - r) / r^3 in
  s = r^2 at 8 nodes on [0, (pi / 2)^2], computed with 64-bit mantissas; with its
  coefficients rounded to doubles its relative error is 3.6e-17, below a third of an ulp.

Error bound: for every x, |fast sine(x) - np.sin(x)| <= ``ERROR_ULP`` ulp of np.sin(x),
hence also <= ``ERROR_ULP`` 2^-53 in absolute terms. The polynomial's share is below a third
of an ulp; the rest is the rounding of its evaluation (largest near |sin x| = 1) and of
np.sin itself. Beyond ``REDUCED_RANGE``, and for inf and NaN, the result is libm's own.
test/test_fast_sine.py holds the bound against np.sin on every range the stepper uses, and a
real run of the gravity preset against the same run stepped with libm's sine.

Near q = 0, where the arm spends its time, the reduction is skipped: for |x| <= ``CORE_RANGE``
k is 0 and the reduced form computes exactly the core's operations, so which loop runs never
changes a bit of the result. numba caches each kernel keyed to its own file only: the
kernels of gravity.py, model.py and stepper.py compile this one in, so after a change here
their caches must be rebuilt (a change to their files, or removing __pycache__).
"""

import math

import numba
import numpy as np

INV_PI = 0.3183098861837907
PI_1 = 3.1415926534682512
PI_2 = 1.2154201012607932e-10
PI_3 = 4.044532497591901e-21
"""pi = PI_1 + PI_2 + PI_3 to 2e-37; PI_1 and PI_2 have 32 significant bits."""

S1 = -0.16666666666666666
S2 = 0.008333333333333316
S3 = -0.00019841269841254942
S4 = 2.755731921915776e-06
S5 = -2.505210761674832e-08
S6 = 1.605897731845455e-10
S7 = -7.643970966568368e-13
S8 = 2.7314569716543937e-15

CORE_RANGE = 1.57
"""Below pi / 2 by enough that floor(x / pi + 1/2) is 0 whatever the rounding."""
REDUCED_RANGE = 2.0 ** 20
"""|k| stays below 2^21 here, so the reduction is exact to the last bit of r."""
ERROR_ULP = 3.0
"""The stated bound: distance from np.sin(x) in units in the last place of np.sin(x)."""

# contract only: FMA makes each step more accurate, but reassociation would reorder Horner's
# scheme and the Cody–Waite subtractions, on which the bound rests.
_EXACT_ORDER = {'contract'}
# The range checks are sums, which vectorise only when they may be reassociated.
_SUMS = {'reassoc', 'contract', 'nsz'}


@numba.njit(cache=True, fastmath=_EXACT_ORDER)
def _core(r):
    """Return sin r for |r| <= pi / 2."""
    s = r * r
    p = S7 + s * S8
    p = S6 + s * p
    p = S5 + s * p
    p = S4 + s * p
    p = S3 + s * p
    p = S2 + s * p
    p = S1 + s * p
    return r + (r * s) * p


@numba.njit(cache=True, fastmath=_EXACT_ORDER)
def _reduced(x):
    """Return sin x for |x| <= REDUCED_RANGE: sin r (-1)^k with x = k pi + r."""
    k = np.floor(x * INV_PI + 0.5)
    r = x - k * PI_1
    r = r - k * PI_2
    r = r - k * PI_3
    half = 0.5 * k
    sign = 1.0 - 4.0 * (half - np.floor(half))
    return _core(r) * sign


@numba.njit(cache=True, fastmath=_SUMS)
def core_excess(x):
    """Return how far |x| lies beyond CORE_RANGE (0 within it); their sum picks the loop."""
    return max(abs(x) - CORE_RANGE, 0.0)


@numba.njit(cache=True, fastmath=_SUMS)
def scaled_sine(q, scale, out):
    """Write scale_i sin(q_i) into out_i, each sine within ERROR_ULP ulp of libm's."""
    beyond = 0.0
    for i in range(q.shape[0]):
        beyond += core_excess(q[i])
    scaled_sine_checked(q, scale, out, beyond)


@numba.njit(cache=True, fastmath=_SUMS)
def scaled_sine_checked(q, scale, out, beyond):
    """
    Do what :func:`scaled_sine` does, given ``beyond``, the sum of core_excess(q_i).

    The stepper sums core_excess in a loop over q that it runs anyway. A NaN in q may or may
    not make ``beyond`` NaN; either loop then gives NaN at that node and the same elsewhere.
    """
    n = q.shape[0]
    if beyond == 0.0:
        for i in range(n):
            out[i] = scale[i] * _core(q[i])
        return
    beyond = 0.0
    for i in range(n):
        out[i] = scale[i] * _reduced(q[i])
        beyond += max(abs(q[i]) - REDUCED_RANGE, 0.0)
    if beyond != 0.0:  # rare: a run on its way to the divergence bound, or inf
        for i in range(n):
            if abs(q[i]) > REDUCED_RANGE:
                out[i] = scale[i] * math.sin(q[i])
