"""Helpers shared by the in-process ROS tests (the ``ros_context`` fixture is in conftest)."""
from sdc_guidance.nodes.spin import spin_until as _spin_until


def spin_until(executor, predicate, timeout=10.0, poll=0.05) -> bool:
    """:func:`sdc_guidance.nodes.spin.spin_until` with the tests' defaults (10 s, 50 ms
    polls): bounded, never a fixed sleep.  Returns whether the predicate came true."""
    return _spin_until(executor, predicate, timeout, poll=poll)


def sigkill_participant(proc, timeout: float = 10.0) -> int:
    """SIGKILL ``proc`` (a ``subprocess.Popen`` with a DDS participant), wait for it, and remove
    the Fast DDS shared-memory files its death leaves (only those: the lock files it held just
    before, :func:`fastdds_shm.locked_by`); returns its exit code.  A test that kills a
    participant on purpose so leaves no zombie ports for later processes."""
    import signal

    from fastdds_shm import clean_zombies, locked_by
    held = locked_by(proc.pid)
    proc.send_signal(signal.SIGKILL)
    code = proc.wait(timeout=timeout)
    clean_zombies(only=held, min_age_s=0.0)
    return code


def status_with(arrays, key: str, value: str):
    """The first status of the DiagnosticArray messages ``arrays`` whose ``key`` reads
    ``value``, or None."""
    return next((status for array in arrays for status in array.status
                 if any(kv.key == key and kv.value == value for kv in status.values)), None)
