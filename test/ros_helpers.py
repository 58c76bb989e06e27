"""Helpers shared by the in-process ROS tests (the ``ros_context`` fixture is in conftest)."""
from sdc_guidance.nodes.spin import spin_until as _spin_until


def spin_until(executor, predicate, timeout=10.0, poll=0.05) -> bool:
    """:func:`sdc_guidance.nodes.spin.spin_until` with the tests' defaults (10 s, 50 ms
    polls): bounded, never a fixed sleep.  Returns whether the predicate came true."""
    return _spin_until(executor, predicate, timeout, poll=poll)
