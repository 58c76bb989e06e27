"""Spin until a condition or a deadline: the package's one bounded wait loop.

Every wait also ends on a stop signal (:data:`sdc_guidance.nodes.entry.stop_requested`),
which it polls at least every :data:`STOP_POLL_S`: no rclpy signal handler wakes the
executor (:mod:`sdc_guidance.nodes.process`).  Importing this module does not import rclpy
(app/ uses it; rclpy is imported when a node is spun or a context checked).
"""
from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Optional

from sdc_guidance.nodes.entry import stop_requested

__all__ = ['STOP_POLL_S', 'running', 'spin_once_of', 'spin_until']

#: Longest single wait, s: a stop signal ends any wait within this (plus the callback
#: running when it came).
STOP_POLL_S = 0.1


def spin_until(spinner: Any, predicate: Optional[Callable[[], bool]], timeout: float,
               poll: Optional[float] = None, context: Any = None) -> bool:
    """Serve callbacks until ``predicate()`` holds, ``timeout`` s of wall time pass, ROS
    shuts down or a stop signal comes.

    Parameters
    ----------
    spinner : rclpy.executors.Executor, rclpy.node.Node or callable
        What handles callbacks: an executor (its ``spin_once``), a node (its executor's,
        ``node.executor``, so that a composition's nodes are served together; without one
        ``rclpy.spin_once`` on it), or any ``spin_once(timeout_s)`` callable -- e.g.
        ``time.sleep`` to poll a condition without ROS.
    predicate : callable or None
        ``predicate() -> bool``, checked before the first wait and after each one.  None:
        wait out the whole ``timeout`` (pacing a loop to wall time).
    timeout : float
        Wall time, s; ``math.inf`` waits as long as ROS runs.  <= 0 checks once, no wait.
    poll : float, optional
        Longest single wait, s (at most :data:`STOP_POLL_S`; ``spin_once`` returns after the
        first callback anyway).
    context : rclpy.context.Context, optional
        Stop when it shuts down.  Default: the executor's or node's context; none for a
        plain callable.

    Returns
    -------
    bool
        Whether the predicate came true (False at the deadline, on shutdown, on a stop signal,
        and always for ``predicate=None``).

    See Also
    --------
    rclpy.spin_until_future_complete : the same for one future.
    """
    spin_once = spin_once_of(spinner)
    if context is None and not callable(spinner):
        context = spinner.context
    poll = STOP_POLL_S if poll is None else min(poll, STOP_POLL_S)
    deadline = time.monotonic() + timeout
    while context is None or _ok(context):
        if predicate is not None and predicate():
            return True
        left = deadline - time.monotonic()
        if left <= 0 or stop_requested.is_set():
            return False
        spin_once(min(left, poll))
    return False


def running(node: Any) -> bool:
    """Whether ``node``'s loop goes on: its context is up and no stop signal came."""
    return node.context.ok() and not stop_requested.is_set()


def spin_once_of(spinner: Any) -> Callable[[float], Any]:
    """``spin_once(timeout_s)`` of an executor, a node (its executor's, else the global
    executor on it) or a plain callable (returned as it is); see :func:`spin_until`."""
    if hasattr(spinner, 'spin_once'):                       # an executor
        return lambda timeout: spinner.spin_once(timeout_sec=timeout)
    if hasattr(spinner, 'get_node_names_and_namespaces'):   # a node
        return lambda timeout: _spin_node_once(spinner, timeout)
    if callable(spinner):
        return spinner
    raise TypeError(f'spin_until: cannot spin a {type(spinner).__name__}')


def _spin_node_once(node: Any, timeout: float) -> None:
    """One ``spin_once`` of the executor that serves ``node``, else of the global executor
    on it.  (``node.executor`` is not enough: ``rclpy.spin_once`` removes the node from the
    global executor again but leaves it named there, and spinning that served nothing.)"""
    executor = node.executor
    if executor is not None and node in executor.get_nodes():
        executor.spin_once(timeout_sec=timeout)
    else:
        import rclpy
        rclpy.spin_once(node, timeout_sec=timeout)


def _ok(context: Any) -> bool:
    import rclpy
    return rclpy.ok(context=context)
