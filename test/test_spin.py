"""sdc_guidance.nodes.spin.spin_until: bounded waits on an executor, a node or a callable."""
from __future__ import annotations

import math
import time

import pytest

from sdc_guidance.nodes.spin import spin_until


class _Clock:
    """A spin_once that advances nothing but counts and records its timeouts."""

    def __init__(self):
        self.timeouts = []

    def __call__(self, timeout):
        self.timeouts.append(timeout)
        time.sleep(min(timeout, 0.01))


def test_true_at_once_does_not_spin():
    spin = _Clock()
    assert spin_until(spin, lambda: True, 5.0) is True
    assert spin.timeouts == []


def test_true_after_some_spins():
    spin = _Clock()
    assert spin_until(spin, lambda: len(spin.timeouts) >= 3, 5.0, poll=0.01) is True
    assert len(spin.timeouts) == 3 and max(spin.timeouts) <= 0.01


@pytest.mark.timing
def test_timeout_returns_false_and_stays_bounded():
    spin = _Clock()
    start = time.monotonic()
    assert spin_until(spin, lambda: False, 0.1, poll=0.02) is False
    elapsed = time.monotonic() - start
    assert 0.1 <= elapsed < 1.0
    # no single wait runs past the deadline
    assert all(t <= 0.02 for t in spin.timeouts)


def test_zero_timeout_checks_once_and_none_predicate_waits_it_out():
    spin = _Clock()
    calls = []
    assert spin_until(spin, lambda: calls.append(1) or False, 0.0) is False
    assert calls == [1] and spin.timeouts == []
    start = time.monotonic()
    assert spin_until(time.sleep, None, 0.05) is False
    assert time.monotonic() - start >= 0.05


def test_an_object_that_cannot_spin_is_refused():
    with pytest.raises(TypeError, match='cannot spin'):
        spin_until(object(), lambda: True, 1.0)


def test_executor_with_its_own_context():
    """An executor of a non-default context: the helper serves its timers (the condition
    comes true from a callback) and returns at once after the context shut down."""
    rclpy = pytest.importorskip('rclpy')
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('spin_until_test', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    fired = []
    node.create_timer(0.02, lambda: fired.append(1))
    try:
        assert spin_until(executor, lambda: len(fired) >= 3, 10.0) is True
        assert spin_until(executor, lambda: False, 0.05) is False
        assert spin_until(executor, lambda: len(fired) >= 6, math.inf, poll=0.05) is True
        rclpy.shutdown(context=context)
        start = time.monotonic()
        assert spin_until(executor, lambda: False, 10.0) is False
        assert time.monotonic() - start < 1.0
    finally:
        executor.shutdown()
        node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)


def test_importing_it_does_not_import_rclpy():
    """app/ imports it at module level, and app/ must import without ROS."""
    import subprocess
    import sys
    code = ('import sys, sdc_guidance.nodes.spin, sdc_guidance.app.launcher, '
            'sdc_guidance.app.domain; print("rclpy" in sys.modules)')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    assert out.strip() == 'False'
