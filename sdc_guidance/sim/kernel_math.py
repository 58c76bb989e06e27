"""Scalar arithmetic the compiled Monte Carlo kernels share
(:mod:`sdc_guidance.sim.tracking_kernel`, :mod:`sdc_guidance.sim.wind_kernel`).

Each function is the scalar twin, bit for bit, of what the NumPy reference path computes on
arrays: :mod:`sdc_guidance.sim.elementary`'s arctan2, sin, cos, hypot and chord ratio compiled
as they stand (:func:`register_elementary`), NumPy's ``mod`` and ``clip``, the angle wraps of
:mod:`sdc_guidance.models.geometry`, and the exact constant-turn-rate arc of
:func:`sdc_guidance.sim.vehicle.step_dubins`.  All are inlined into the kernels
(:func:`~sdc_guidance.sim.backend.jit_inline`).

See Also
--------
sdc_guidance.sim.kernel_table : the policy-table lookup of the kernels.
"""
from __future__ import annotations

import math

from sdc_guidance.models.geometry import TWO_PI
from sdc_guidance.sim import elementary
from sdc_guidance.sim.backend import jit_inline


def register_elementary():
    """Compile :mod:`sdc_guidance.sim.elementary` as it stands: there ``_select`` is np.where,
    here the scalar choice, and its functions calling each other are compiled calls."""
    from numba.extending import overload

    @overload(elementary._select)
    def _select_scalar(condition, a, b):
        def choose(condition, a, b):
            return a if condition else b
        return choose

    # each typing function has its function's signature, as numba requires
    overload(elementary.arctan2)(lambda y, x: elementary.arctan2)
    overload(elementary.sincos)(lambda x: elementary.sincos)
    overload(elementary.chord_series)(lambda half: elementary.chord_series)
    overload(elementary.chord_ratio)(lambda half: elementary.chord_ratio)
    overload(elementary.hypot)(lambda x, y: elementary.hypot)


register_elementary()
atan2 = jit_inline(elementary.arctan2)
sincos = jit_inline(elementary.sincos)
hypot = jit_inline(elementary.hypot)
_chord_series = jit_inline(elementary.chord_series)
_chord_ratio_any = jit_inline(elementary.chord_ratio)


@jit_inline
def chord_ratio(half):
    """:func:`sdc_guidance.sim.elementary.chord_ratio`, taking its branch: the series alone in
    a step of at most pi/2 rad, as every closed-loop step is."""
    if abs(half) <= elementary.PI_4:
        return _chord_series(half)
    return _chord_ratio_any(half)


@jit_inline
def arc(x, y, heading, length, turn, last_turn, last_ratio):
    """The exact constant-turn-rate step of :func:`sdc_guidance.sim.vehicle.step_dubins`:
    the chord v dt sin(half) / half at the mid-step heading, half = turn / 2.  Returns the new
    x, y, the unwrapped heading + turn and the chord ratio sin(half) / half.

    ``last_ratio`` is taken as the ratio when ``turn == last_turn`` (a run repeating its
    command, as a saturated or nearest-cell law does): the same bits without the series.
    ``last_turn`` NaN always computes it, which is faster where commands rarely repeat
    (a multilinear table: the branch mispredicts more than the series costs).
    """
    half = 0.5 * turn
    ratio = last_ratio if turn == last_turn else chord_ratio(half)
    chord = length * ratio
    sine, cosine = sincos(heading + half)
    return x + chord * cosine, y + chord * sine, heading + turn, ratio


@jit_inline
def mod(a, b):
    """np.mod(a, b) for b > 0, bit for bit: fmod is exact, so on [-b, b) it is a or a + b,
    without the slow fmod call (numba's float % has np.mod's semantics for the rest).  Each
    further case inlined here (e.g. [b, 2 b), an exact a - b) cost ~3 s of compile time per
    kernel, an exact reduction loop ~8 s (tried and dropped: their speed gain was not measured
    apart from the other changes, the compile time was)."""
    if 0.0 <= a < b:
        return a + 0.0                 # -0.0 -> +0.0, as np.mod
    if -b <= a < 0.0:
        return a + b
    return a % b


@jit_inline
def imod(i, n):
    """i % n (Python's, as NumPy's) for n > 0 without the slow integer division where the
    index is at most one period off, as grid indices of wrapped angles are."""
    if 0 <= i < n:
        return i
    if n <= i < 2 * n:
        return i - n
    if -n <= i < 0:
        return i + n
    return i % n


@jit_inline
def wrap_to_pi(angle):
    """:func:`sdc_guidance.models.geometry.wrap_to_pi`, to [-pi, pi)."""
    return mod(angle + math.pi, TWO_PI) - math.pi


@jit_inline
def wrap_to_pi_inclusive(angle):
    """:func:`sdc_guidance.models.geometry.wrap_to_pi_inclusive`, to (-pi, pi]."""
    return math.pi - mod(math.pi - angle, TWO_PI)


@jit_inline
def clip(value, bound):
    """np.clip(value, -bound, bound), NaN passing through."""
    if value < -bound:
        return -bound
    if value > bound:
        return bound
    return value
