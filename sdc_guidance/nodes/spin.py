"""Spin until a condition or a deadline: the package's one bounded wait loop.

Importing this module does not import rclpy (app/ uses it; rclpy is imported when a node is
spun or a context checked).
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, Optional

__all__ = ['spin_until']


def spin_until(spinner: Any, predicate: Optional[Callable[[], bool]], timeout: float,
               poll: Optional[float] = None, context: Any = None) -> bool:
    """Serve callbacks until ``predicate()`` holds, ``timeout`` s of wall time pass or ROS
    shuts down.

    Parameters
    ----------
    spinner : rclpy.executors.Executor, rclpy.node.Node or callable
        What handles callbacks: an executor (its ``spin_once``), a node (``rclpy.spin_once``
        on it, the global executor), or any ``spin_once(timeout_s)`` callable -- e.g.
        ``time.sleep`` to poll a condition without ROS.
    predicate : callable or None
        ``predicate() -> bool``, checked before the first wait and after each one.  None:
        wait out the whole ``timeout`` (pacing a loop to wall time).
    timeout : float
        Wall time, s; ``math.inf`` waits as long as ROS runs.  <= 0 checks once, no wait.
    poll : float, optional
        Longest single wait, s.  Default: the time left (``spin_once`` returns after the
        first callback anyway).
    context : rclpy.context.Context, optional
        Stop when it shuts down.  Default: the executor's or node's context; none for a
        plain callable.

    Returns
    -------
    bool
        Whether the predicate came true (False at the deadline, on shutdown, and always for
        ``predicate=None``).

    See Also
    --------
    rclpy.spin_until_future_complete : the same for one future.
    """
    spin_once = _spin_once(spinner)
    if context is None and not callable(spinner):
        context = spinner.context
    deadline = time.monotonic() + timeout
    while context is None or _ok(context):
        if predicate is not None and predicate():
            return True
        left = deadline - time.monotonic()
        if left <= 0:
            return False
        spin_once(left if poll is None else min(left, poll))
    return False


def _spin_once(spinner: Any) -> Callable[[float], Any]:
    if hasattr(spinner, 'spin_once'):                       # an executor
        return lambda timeout: spinner.spin_once(timeout_sec=_finite(timeout))
    if hasattr(spinner, 'get_node_names_and_namespaces'):   # a node: the global executor
        import rclpy
        return lambda timeout: rclpy.spin_once(spinner, timeout_sec=_finite(timeout))
    if callable(spinner):
        return spinner
    raise TypeError(f'spin_until: cannot spin a {type(spinner).__name__}')


def _finite(timeout: float) -> float:
    # rclpy takes None (not inf) for "wait forever"; a day keeps the shutdown check alive
    return timeout if math.isfinite(timeout) else 86400.0


def _ok(context: Any) -> bool:
    import rclpy
    return rclpy.ok(context=context)
