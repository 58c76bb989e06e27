"""arctan2, sin, cos and hypot that round the same in NumPy and in the compiled kernels.

The Monte Carlo closed loops (:mod:`sdc_guidance.sim.tracking_run`,
:mod:`sdc_guidance.sim.wind_run`) have a NumPy reference path and a numba kernel that must
agree on the same noise.  NumPy's and libm's transcendental functions do not always round alike:
on AVX-512 machines NumPy's float64 ``arctan2`` is its own SIMD routine, 1 ulp away from libm's
in about 8 % of the cases, and a closed loop run for 200 s amplifies 1 ulp to 1e-9 m.  The
functions here are built from + - * / and sqrt (IEEE operations, correctly rounded in any SIMD
lane or scalar register) and comparisons, so the same formula gives the same bits under NumPy
(array operations) and inside a kernel (scalar), on any machine.

Each function is written once: NumPy runs it on arrays as it stands; the kernels compile the
same function with numba, where :func:`_select` becomes a scalar choice and the functions here
calling each other become compiled calls (registered by :mod:`sdc_guidance.sim.kernel_math`).
numba compiles them without fast-math, so no multiply-add is fused.

The approximations are those of the Cephes library (S. L. Moshier), as in Go's ``math``
package: a rational approximation of atan on [0, 0.66] and polynomials of sin and cos on
[-pi/4, pi/4] after a three-part Cody-Waite reduction.  Within 2 ulp of NumPy's functions
(3 for :func:`chord_ratio` beyond pi/4, 1 for :func:`hypot`), tested on the arguments a closed
loop produces and beyond (``test/test_elementary.py``); the reduction keeps that accuracy for
|x| < 2^20 rad.
"""
from __future__ import annotations

import numpy as np

PI = 3.141592653589793
PI_2 = 1.5707963267948966
PI_4 = 0.7853981633974483
#: pi / 2 - PI_2, the bits PI_2 lacks
PI_2_LOW = 6.123233995736765886130e-17
# Cody-Waite split of pi / 2 (Cephes' DP1..DP3 of pi / 4, doubled); the first two parts have
# 27 trailing zero bits, so n * part is exact for the quadrant numbers n of |x| < 2^20
PI_2_A = 2.0 * 7.85398125648498535156e-01
PI_2_B = 2.0 * 3.77489470793079817668e-08
PI_2_C = 2.0 * 2.69515142907905952645e-15
TWO_OVER_PI = 0.6366197723675814
# atan(t) = t + t z P(z) / Q(z), z = t^2, |t| <= 0.66 (Cephes atan.c)
ATAN_P = (-8.750608600031904122785e-01, -1.615753718733365076637e+01,
          -7.500855792314704667340e+01, -1.228866684490136173410e+02,
          -6.485021904942025371773e+01)
ATAN_Q = (2.485846490142306297962e+01, 1.650270098316988542046e+02,
          4.328810604912902668951e+02, 4.853903996359136964868e+02,
          1.945506571482613964425e+02)
# sin(z) = z + z^3 S(z^2), cos(z) = 1 - z^2 / 2 + z^4 C(z^2), |z| <= pi / 4 (Cephes sin.c)
SIN_S = (1.58962301576546568060e-10, -2.50507477628578072866e-08,
         2.75573136213857245213e-06, -1.98412698295895385996e-04,
         8.33333333332211858878e-03, -1.66666666666666307295e-01)
COS_C = (-1.13585365213876817300e-11, 2.08757008419747316778e-09,
         -2.75573141792967388112e-07, 2.48015872888517045348e-05,
         -1.38888888888730564116e-03, 4.16666666666665929218e-02)

P0, P1, P2, P3, P4 = ATAN_P
Q0, Q1, Q2, Q3, Q4 = ATAN_Q
S0, S1, S2, S3, S4, S5 = SIN_S
C0, C1, C2, C3, C4, C5 = COS_C


def _select(condition, a, b):
    """``a`` where ``condition`` holds, else ``b`` (``np.where``; in a kernel, the scalar
    ``a if condition else b``)."""
    return np.where(condition, a, b)


def arctan2(y, x):
    """The four-quadrant arctangent of y / x, rad in [-pi, pi].

    Parameters
    ----------
    y, x : float or ndarray
        Finite; broadcast together.

    Returns
    -------
    float or ndarray
        Within 2 ulp of ``np.arctan2(y, x)``, and bit for bit the same in NumPy and in a
        compiled kernel.  Differences from ``np.arctan2`` in signed zeros: -0.0 counts as +0.0
        (``arctan2(0.0, -0.0)`` is 0, ``arctan2(-0.0, 1.0)`` is +0.0).

    See Also
    --------
    sincos, numpy.arctan2
    """
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    num = _select(swap, ax, ay)
    den = _select(swap, ay, ax)
    # atan2(0, 0) = 0: any positive denominator
    den = _select(den > 0.0, den, 1.0)
    # t = num / den in [0, 1]; above 0.66, atan(t) = pi/4 + atan((t - 1) / (t + 1)), whose
    # argument (num - den) / (num + den) is in (-0.21, 0]: one division either way
    far = num > 0.66 * den
    s = _select(far, num - den, num) / _select(far, num + den, den)
    z = s * s
    p = (((P0 * z + P1) * z + P2) * z + P3) * z + P4
    q = ((((z + Q0) * z + Q1) * z + Q2) * z + Q3) * z + Q4
    a = s * (z * p / q) + s
    a = _select(far, PI_4 + (a + 0.5 * PI_2_LOW), a)
    a = _select(swap, PI_2 - a + PI_2_LOW, a)
    a = _select(x < 0.0, PI - a + 2.0 * PI_2_LOW, a)
    return _select(y < 0.0, -a, a)


def sincos(x):
    """sin(x) and cos(x) together (one argument reduction).

    Parameters
    ----------
    x : float or ndarray
        Angle, rad, |x| < 2^20 (beyond, the reduction loses bits).

    Returns
    -------
    (sin, cos) : tuple of float or ndarray
        Each within 2 ulp of NumPy's, bit for bit the same in NumPy and in a compiled kernel.

    See Also
    --------
    arctan2, numpy.sin, numpy.cos
    """
    n = np.rint(x * TWO_OVER_PI)
    z = ((x - n * PI_2_A) - n * PI_2_B) - n * PI_2_C
    zz = z * z
    s = z + z * zz * (((((S0 * zz + S1) * zz + S2) * zz + S3) * zz + S4) * zz + S5)
    c = 1.0 - 0.5 * zz + zz * zz * (((((C0 * zz + C1) * zz + C2) * zz + C3) * zz + C4) * zz
                                     + C5)
    # quadrant n mod 4: (sin, cos) = (s, c), (c, -s), (-s, -c), (-c, s)
    quadrant = n - 4.0 * np.floor(0.25 * n)
    odd = (quadrant == 1.0) | (quadrant == 3.0)
    sine = _select(odd, c, s)
    cosine = _select(odd, s, c)
    sine = _select(quadrant >= 2.0, -sine, sine)
    cosine = _select((quadrant == 1.0) | (quadrant == 2.0), -cosine, cosine)
    return sine, cosine


def chord_series(half):
    """sin(half) / half for |half| <= pi/4 without a division: 1 + z^2 S(z^2), the series of
    :func:`sincos`'s sine divided by its argument.

    See Also
    --------
    chord_ratio
    """
    zz = half * half
    return 1.0 + zz * (((((S0 * zz + S1) * zz + S2) * zz + S3) * zz + S4) * zz + S5)


def chord_ratio(half):
    """sin(half) / half, 1 at 0: the chord of a constant-turn arc over its length, for a
    heading change of 2 half.

    Parameters
    ----------
    half : float or ndarray
        Half the heading change over the step, rad.

    Returns
    -------
    float or ndarray
        :func:`chord_series` for |half| <= pi/4, else sin(half) / half (:func:`sincos`).  A
        kernel takes the branch instead of computing both
        (:func:`sdc_guidance.sim.kernel_math.chord_ratio`).

    See Also
    --------
    sincos, numpy.sinc
    """
    small = abs(half) <= PI_4
    return _select(small, chord_series(half), sincos(half)[0] / _select(small, 1.0, half))


def hypot(x, y):
    """sqrt(x^2 + y^2), correctly rounded operations only (no guard against overflow: for
    distances in m, |x|, |y| < 1e150).

    See Also
    --------
    numpy.hypot
    """
    return np.sqrt(x * x + y * y)
