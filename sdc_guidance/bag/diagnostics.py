"""The counters a run's nodes reported on ``/diagnostics``, read back from its bag.

Every sdc_guidance node publishes ``diagnostic_msgs/DiagnosticArray`` with one status whose
``hardware_id`` is the node's fully qualified name and whose key/value pairs are its counters
(steps, commands sent, inputs dropped by reason, lockstep timeouts, ...).  The last status of
a node is its final report; a recorded run (:mod:`sdc_guidance.app.scenario_run`) takes its
counters from there, not from log text.
"""
from __future__ import annotations

import math
import os
from typing import Any, Iterable

__all__ = ['diagnostic_value', 'final_diagnostics', 'status_values']

DIAGNOSTICS_TOPIC = '/diagnostics'


def diagnostic_value(text: str) -> Any:
    """A diagnostic value (always a string on the wire) as the number or flag it was.

    Examples
    --------
    >>> diagnostic_value('12'), diagnostic_value('0.5'), diagnostic_value('True')
    (12, 0.5, True)
    >>> diagnostic_value('nan') is None, diagnostic_value('cuf')
    (True, 'cuf')
    """
    if text in ('True', 'False'):
        return text == 'True'
    for kind in (int, float):
        try:
            value = kind(text)
        except ValueError:
            continue
        # strict JSON has no NaN: a counter that is not defined yet is null
        return None if isinstance(value, float) and not math.isfinite(value) else value
    return text


def status_values(status) -> dict[str, Any]:
    """``{key: value}`` of one ``diagnostic_msgs/DiagnosticStatus``, values converted."""
    return {kv.key: diagnostic_value(kv.value) for kv in status.values}


def final_diagnostics(bag: str | os.PathLike[str],
                      nodes: Iterable[str] | None = None) -> dict[str, dict[str, Any]]:
    """The last ``/diagnostics`` report of each node in a bag.

    Parameters
    ----------
    bag : str or os.PathLike
        Bag directory or ``.mcap`` file.
    nodes : iterable of str, optional
        Fully qualified node names (``/tracker``, ``/agent0/formation_agent``) to keep;
        default every node that reported.

    Returns
    -------
    dict of str to dict
        Node name -> its last status's values (see :func:`status_values`), plus
        ``'_stamp'`` (s, the report's header stamp: sim time in a simulated run) and
        ``'_level'`` (0 OK, 1 WARN, 2 ERROR).  The reports of one node are taken in bag order
        (the recorder's receive order equals the node's publish order: one writer).
    """
    from sdc_guidance.bag.reader import read_messages, topic_info

    wanted = None if nodes is None else set(nodes)
    if DIAGNOSTICS_TOPIC not in topic_info(bag):
        return {}
    last: dict[str, dict[str, Any]] = {}
    for _, _, msg in read_messages(bag, [DIAGNOSTICS_TOPIC]):
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        for status in msg.status:
            if wanted is not None and status.hardware_id not in wanted:
                continue
            level = status.level
            last[status.hardware_id] = {
                **status_values(status), '_stamp': stamp,
                '_level': level[0] if isinstance(level, (bytes, bytearray)) else int(level)}
    return last
