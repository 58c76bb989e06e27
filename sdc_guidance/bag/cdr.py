"""What can be read from a serialized (CDR) message without its type."""
from __future__ import annotations

from sdc_guidance.stamps import NS_PER_S

__all__ = ['cdr_stamp_ns']


def cdr_stamp_ns(data: bytes) -> int:
    """Time stored first in a CDR message, ns: ``header.stamp`` of stamped messages.

    Valid for types whose first field is a ``std_msgs/Header`` or a
    ``builtin_interfaces/Time`` (``rosgraph_msgs/Clock``, ``PointStamped``, ``Odometry``, ...).

    Parameters
    ----------
    data : bytes
        Serialized message with its 4-byte encapsulation header.

    Raises
    ------
    ValueError
        If ``data`` is too short or not plain CDR.
    """
    if len(data) < 12:
        raise ValueError(f'serialized message of {len(data)} bytes is too short to hold a stamp')
    kind = data[1]
    if data[0] != 0 or kind not in (0, 1):
        raise ValueError(f'not a plain CDR message (encapsulation {data[:2].hex()})')
    order = 'little' if kind == 1 else 'big'
    sec = int.from_bytes(data[4:8], order, signed=True)
    nanosec = int.from_bytes(data[8:12], order, signed=False)
    return sec * NS_PER_S + nanosec
