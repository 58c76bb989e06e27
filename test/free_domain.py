"""A ROS domain on which no other ROS node is seen: each test session takes one (conftest).

Tests start nodes as separate processes that discover each other on this host; another test
session or ROS process on the same domain would mix into them.  The look waits for
discovery (bounded): Fast DDS on one host often finds a running node within 0.2-0.6 s, but
on a loaded machine it took up to 3.1 s in 25 looks (a reply missed at the start waits for
the next periodic announcement, 3 s later), hence :data:`DISCOVERY_WAIT_S`.  (The package's
own recorded runs need none of this: they run composed, invisible to others,
:mod:`sdc_guidance.app.composed_run`.)
"""
from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterable, Iterator, Sequence
from typing import Optional

from sdc_guidance.app.domain import check_domain_id
from sdc_guidance.errors import DomainError
from sdc_guidance.nodes.spin import spin_until

#: Wall time to wait for the participants already on a domain to be discovered, s.
DISCOVERY_WAIT_S = 4.0
#: The watch node's name: a leading underscore hides it from ``ros2 node list``.
WATCH_NODE = '_sdc_guidance_domain_probe'
#: Environment variables that decide whom a participant discovers.
_DISCOVERY_VARIABLES = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
                        'ROS_LOCALHOST_ONLY', 'RMW_IMPLEMENTATION')


@contextlib.contextmanager
def _discovery_environment(env: Optional[dict]) -> Iterator[None]:
    """``os.environ`` with ``env``'s discovery settings while a context is created (rmw
    reads them then), restored afterwards."""
    saved = {k: os.environ.get(k) for k in _DISCOVERY_VARIABLES}
    try:
        for key in _DISCOVERY_VARIABLES:
            if env is not None and key in env:
                os.environ[key] = env[key]
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


class _GraphNode:
    """A hidden rclpy node in a context of its own on one domain."""

    def __init__(self, domain_id: int, env: Optional[dict] = None) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.domain_id = check_domain_id(domain_id)
        self.context = rclpy.context.Context()
        with _discovery_environment(env):
            rclpy.init(context=self.context, domain_id=self.domain_id)
        self.node = rclpy.create_node(WATCH_NODE, context=self.context, enable_rosout=False,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin(self, seconds: float) -> None:
        """Handle callbacks for up to ``seconds`` of wall time."""
        spin_until(self.executor, None, seconds, poll=0.05)

    def nodes(self) -> list[str]:
        """Fully qualified names of the other ROS nodes on the domain."""
        return sorted(_qualified(ns, name) for name, ns in
                      self.node.get_node_names_and_namespaces() if name != WATCH_NODE)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _qualified(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


def domain_nodes(domain_id: int, wait: float = DISCOVERY_WAIT_S,
                 env: Optional[dict] = None) -> list[str]:
    """The ROS nodes present on a domain.

    Parameters
    ----------
    domain_id : int
        ROS domain to look at.
    wait : float
        Longest wall time to wait for discovery, s; returns as soon as a node is seen.
    env : dict, optional
        Environment whose discovery settings (``ROS_AUTOMATIC_DISCOVERY_RANGE``, ...) the
        look uses, i.e. the one the run's processes will get; default ``os.environ``.

    Returns
    -------
    list of str
        Fully qualified node names (a node twice if two have the same name), ``[]`` if none.

    See Also
    --------
    choose_domain_id : the first domain without any.
    """
    probe = _GraphNode(domain_id, env)
    try:
        found: list[str] = []

        def seen() -> bool:
            found[:] = probe.nodes()
            return bool(found)

        spin_until(probe.spin, seen, wait, poll=0.05)
        return found
    finally:
        probe.close()


def _stderr(line: str) -> None:
    print(line, file=sys.stderr)


def candidate_domains(domains: Sequence[int]) -> list[int]:
    """Every domain of ``domains`` in the order a process tries them: from a place derived
    from its process id, in steps of 7, so that processes started at the same time try
    different domains first."""
    start = os.getpid() % len(domains)
    return [domains[(start + 7 * k) % len(domains)] for k in range(len(domains))]


def choose_domain_id(candidates: Iterable[int], wait: float = DISCOVERY_WAIT_S,
                     attempts: int = 8, env: Optional[dict] = None, log=_stderr) -> int:
    """A ROS domain on which no other ROS node is present.

    Parameters
    ----------
    candidates : iterable of int
        Domains to try in order (:func:`candidate_domains`).
    wait : float
        Discovery wait per candidate, s (see :func:`domain_nodes`).
    attempts : int
        Most candidates tried.
    env : dict, optional
        Environment of the run's processes (its discovery settings count).
    log : callable
        Receives one line when the look starts, one per occupied domain skipped and one for
        the domain chosen (default: stderr).

    Returns
    -------
    int

    Raises
    ------
    DomainError
        If every candidate tried has other nodes on it.
    """
    tried = []
    log(f'looking for a free ROS domain ({wait:g} s per candidate; set ROS_DOMAIN_ID to '
        'choose one yourself)')
    for domain_id in list(candidates)[:attempts]:
        found = domain_nodes(domain_id, wait, env)
        if not found:
            log(f'ROS domain {domain_id}: no other node seen, the run uses it')
            return int(domain_id)
        shown = ', '.join(found[:4]) + (', ...' if len(found) > 4 else '')
        log(f'ROS domain {domain_id} is in use ({shown}); trying another')
        tried.append(domain_id)
    raise DomainError(f'no free ROS domain among {tried}: set ROS_DOMAIN_ID (or --domain-id) '
                      'to one that no other ROS process uses')
