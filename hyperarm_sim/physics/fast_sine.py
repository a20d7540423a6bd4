# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""
A sine that LLVM can vectorise, within ``ERROR_ULP`` ulp of the true sine, for the stepper's load.

libm's ``sin`` is an opaque call per node, so the gravity load h = profile sin q was the one
loop of a step that ran scalar (numba vectorises ``math.sin`` only with Intel's SVML, which
is not a dependency). This sine is arithmetic only:

- range reduction x = k pi + r, |r| <= pi / 2, sin x = (-1)^k sin r, with pi split Cody–Waite
  style in four doubles. For |k| < 2^19, k PI_1, k PI_2 and k PI_3 are exact, whether or not
  the CPU fuses multiply-adds, and so are the first two subtractions; what the third loses to
  rounding is recovered exactly (Fast2Sum) and subtracted with k PI_4. r is x - k pi rounded,
  within 0.01 ulp of r beyond the half ulp of that rounding, also at the doubles nearest a
  multiple of pi, where x - k pi cancels down to |r| = 1.2e-18 (x = 91.106186954104);
- sin r = r + r^3 P(r^2), P of degree 7: Chebyshev interpolation of (sin r - r) / r^3 in
  s = r^2 at 8 nodes on [0, (pi / 2)^2], computed with 64-bit mantissas; with its
  coefficients rounded to doubles its relative error is 3.6e-17, a third of 2^-53.

Error bound: for |x| <= ``REDUCED_RANGE``, |fast sine(x) - sin x| <= ``ERROR_ULP`` ulp of the
true sin x, where ulp(y) = 2^(e - 53) for 2^(e - 1) <= |y| < 2^e. No double x but 0 has
sin x = 0 or |sin x| = 1, so ulp(sin x) <= 2^-53 and the bound is also ``ERROR_ULP`` 2^-53 in
absolute terms. (In ulp of np.sin(x) the unit doubles where np.sin(x) rounds to +-1.0.) The
error is largest near |sin x| = 1, where the roundings of s = r^2, of Horner's last steps, of
r s P and of the final sum, with the polynomial's third of an ulp, add up to about 2.1 ulp to
first order with fused multiply-adds and 2.6 without; where |sin x| is small, r's half ulp
and the final rounding's are about all. Beyond ``REDUCED_RANGE``, and for inf and NaN, the
result is libm's own. A zero keeps its sign. test/test_fast_sine.py holds the bound against
an extended-precision sine on every range the stepper uses and at the doubles nearest every
multiple of pi / 2 in the reduced range (compiled without FMA too, at those of pi), and holds a
real run of the gravity preset to the same run stepped with libm's sine.

Near q = 0, where the arm spends its time, the reduction is skipped: for |x| <= ``CORE_RANGE``
k is 0 and the reduced form computes exactly the core's operations, so which loop runs never
changes a bit of the result. The kernels of gravity.py, model.py and stepper.py compile this
one in; numba keys each cache to its own file only, so :mod:`hyperarm_sim.physics` keeps the
caches of all its kernels in a directory named by a hash of all its sources.
"""

import math

import numba
import numpy as np

INV_PI = 0.3183098861837907
PI_1 = 3.1415926534682512
PI_2 = 1.2154188766544394e-10
PI_3 = 1.224646799076922e-16
PI_4 = 7.0431197303664e-27
"""
pi = PI_1 + PI_2 + PI_3 + PI_4 to 4e-43. PI_1 and PI_2 are multiples of 2^-32 and 2^-52 (31 and
16 significant bits), PI_3 has 33: k PI_i is exact for |k| < 2^19, and every x - k PI_1 - k PI_2
is a multiple of 2^-52 below 2 in magnitude, a double.
"""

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
"""|k| <= 333 774 < 2^19 here, which the exactness of the reduction needs."""
ERROR_ULP = 3.0
"""The stated bound: distance from the true sin x in units in the last place of sin x."""

# contract only: FMA makes each Horner step more accurate and leaves the reduction's exact
# products as they are, but reassociation would reorder Horner's scheme and cancel the
# Fast2Sum of the reduction to 0, on which the bound rests.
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
    # r^3 P has the opposite sign to r, so at r = -0.0 the sum is +0.0; sin r has r's sign.
    return math.copysign(r + (r * s) * p, r)


@numba.njit(cache=True, fastmath=_EXACT_ORDER)
def _reduced(x):
    """Return sin x for |x| <= REDUCED_RANGE: sin r (-1)^k with x = k pi + r."""
    k = np.floor(x * INV_PI + 0.5)
    r = x - k * PI_1
    r = r - k * PI_2
    tail = k * PI_3
    high = r - tail
    lost = (r - high) - tail  # exact: r is a multiple of 2^-52 and tail of 2^-86
    # Subtracting, not adding, keeps x = -0.0 at -0.0 where k is 0.
    r = high - (k * PI_4 - lost)
    half = 0.5 * k
    sign = 1.0 - 4.0 * (half - np.floor(half))
    return _core(r) * sign


@numba.njit(cache=True, fastmath=_SUMS)
def core_excess(x):
    """Return how far |x| lies beyond CORE_RANGE (0 within it); their sum picks the loop."""
    return max(abs(x) - CORE_RANGE, 0.0)


@numba.njit(cache=True, fastmath=_SUMS)
def scaled_sine(q, scale, out):
    """Write scale_i sin(q_i) into out_i, each sine within ERROR_ULP ulp of the true one."""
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
