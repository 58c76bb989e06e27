"""Time stamps: ROS ``builtin_interfaces`` times, integer nanoseconds and seconds.

The package's one place for the ns-per-second constant and the conversions between the three
forms.  ROS-free: a stamp is anything with integer ``sec`` and ``nanosec`` attributes (a
``builtin_interfaces.msg.Time``, a ``Clock`` message's ``clock``, a decoded MCAP message), so
the bag tools and analyses use it as the nodes do.

Rounding, as every caller had it (DDS runs are compared bit for bit with their off-line
twins, so each keeps its arithmetic):

* seconds -> ns rounds to the nearest nanosecond, ties to even (``round(seconds * 1e9)``);
* ns -> seconds multiplies by 1e-9 (not a division by 1e9, which can differ in the last bit);
* a stamp -> seconds is ``sec + nanosec * 1e-9`` (not ``stamp_to_ns(stamp) * 1e-9``, which
  can differ in the last bit for large ``sec``);
* ns -> (sec, nanosec) floors, so ``nanosec`` is in [0, 1e9) and a negative time has a
  negative ``sec``, as ROS's ``Time`` does.
"""
from __future__ import annotations

from typing import Any

import numpy as np

#: Nanoseconds per second.
NS_PER_S = 1_000_000_000


def seconds_to_ns(seconds: float) -> int:
    """A time or duration in seconds as integer nanoseconds, rounded to the nearest (ties to
    even).

    Parameters
    ----------
    seconds : float
        Time, s.

    Returns
    -------
    int
        ``round(seconds * 1e9)``, ns.

    See Also
    --------
    ns_to_seconds : the inverse, to round-off.
    """
    return int(round(seconds * 1e9))


def ns_to_seconds(ns):
    """Integer (or float) nanoseconds as seconds.

    Parameters
    ----------
    ns : int, float or array_like
        Time, ns.

    Returns
    -------
    float or ndarray
        ``ns * 1e-9``, s (an array for an array).

    See Also
    --------
    seconds_to_ns
    """
    if isinstance(ns, (list, tuple)):
        ns = np.asarray(ns, dtype=float)
    return ns * 1e-9


def stamp_to_ns(stamp: Any) -> int:
    """A stamp (``sec``, ``nanosec``) as integer nanoseconds, exactly.

    Parameters
    ----------
    stamp : builtin_interfaces.msg.Time or any object with ``sec`` and ``nanosec``
        The stamp.

    Returns
    -------
    int
        ``sec * 1e9 + nanosec``, ns.

    See Also
    --------
    ns_to_sec_nanosec : the inverse.
    """
    return stamp.sec * NS_PER_S + stamp.nanosec


def stamp_to_seconds(stamp: Any) -> float:
    """A stamp (``sec``, ``nanosec``) as seconds, ``sec + nanosec * 1e-9``.

    Parameters
    ----------
    stamp : builtin_interfaces.msg.Time or any object with ``sec`` and ``nanosec``
        The stamp.

    Returns
    -------
    float
        Time, s.

    See Also
    --------
    stamp_to_ns : exact, in nanoseconds.
    """
    return stamp.sec + stamp.nanosec * 1e-9


def ns_to_sec_nanosec(ns: int) -> tuple[int, int]:
    """Integer nanoseconds as a stamp's ``(sec, nanosec)``, ``nanosec`` in [0, 1e9).

    Parameters
    ----------
    ns : int
        Time, ns (negative: ``sec`` is negative, ``nanosec`` still >= 0).

    Returns
    -------
    (int, int)
        ``divmod(ns, 1e9)``.

    See Also
    --------
    stamp_to_ns : the inverse.
    """
    return divmod(int(ns), NS_PER_S)


def seconds_on_stamp(seconds: float) -> float:
    """``seconds`` as it reads back from a stamp: rounded to the nanosecond, then
    :func:`stamp_to_seconds` (what a node receiving ``seconds`` in a header sees).

    Parameters
    ----------
    seconds : float
        Time, s.

    Returns
    -------
    float
        Time, s.
    """
    sec, nanosec = ns_to_sec_nanosec(seconds_to_ns(seconds))
    return sec + nanosec * 1e-9
