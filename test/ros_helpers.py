"""Helpers shared by the in-process ROS tests (the ``ros_context`` fixture is in conftest)."""
import time


def spin_until(executor, predicate, timeout=10.0, poll=0.05) -> bool:
    """Spin ``executor`` until ``predicate()`` holds or ``timeout`` s pass; bounded, never a
    fixed sleep.  Returns whether the predicate came true."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=poll)
    return True
