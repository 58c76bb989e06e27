"""A recorded run's folder: its name, its ``latest`` link, the nodes' parameter files.

A run of :func:`sdc_guidance.app.scenario_run.run_scenario` lives in
``<output>/<stamp>-<kind>/``: ``params/<label>.yaml`` (the one ROS 2 parameter file each node
reads) and ``params/members.yaml``, ``logs/run.log``, ``bag/``, ``summary.json`` and
``summary.png``; ``<output>/latest`` points at the newest complete run.  This module names
those places and reads and writes what the nodes are given; it starts nothing.
"""
from __future__ import annotations

import datetime as _dt
import os
from typing import Any, Mapping, Optional

import yaml

from sdc_guidance.app import strict_json

__all__ = ['MEMBERS_FILE', 'PARAMS_DIR', 'RUN_LOG', 'mark_failed', 'new_run_dir',
           'parameter_file', 'point_latest', 'read_parameter_file', 'write_parameter_file']

#: Folder of a run's parameter files, one per node: ``params/<label>.yaml``.
PARAMS_DIR = 'params'
#: The composition's members file, in :data:`PARAMS_DIR`.
MEMBERS_FILE = 'members.yaml'
#: The run's log, in ``logs/``: the composition's standard error and the nodes' reports.
RUN_LOG = 'run.log'


def parameter_file(run_dir: str, label: str) -> str:
    """Path of the parameter file the node labelled ``label`` reads in ``run_dir``."""
    return os.path.join(run_dir, PARAMS_DIR, f'{label}.yaml')


def write_parameter_file(path: str, params: Mapping[str, Any]) -> str:
    """Write ``params`` as a ROS 2 parameter file for any node name (``/**``); returns
    ``path``."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w') as f:
        yaml.safe_dump({'/**': {'ros__parameters': dict(params)}}, f, sort_keys=False)
    return path


def read_parameter_file(path: str) -> dict:
    """The parameters of a ROS 2 parameter file, all node sections merged.

    Raises
    ------
    OSError
        If it cannot be read.
    ValueError
        If it is not a ROS 2 parameter file.
    """
    with open(path) as f:
        try:
            data = yaml.safe_load(f) or {}
        except yaml.YAMLError as exc:
            raise ValueError(f'{path}: not YAML ({exc})') from None
    if not isinstance(data, dict):
        raise ValueError(f'{path}: not a ROS 2 parameter file')
    params: dict = {}
    for section in data.values():
        inner = (section or {}).get('ros__parameters', {}) if isinstance(section, dict) else None
        if not isinstance(inner, dict):
            raise ValueError(f'{path}: not a ROS 2 parameter file')
        params.update(inner)
    return params


def new_run_dir(output_root: str, kind: str) -> str:
    """A new run folder ``<output_root>/<stamp>-<kind>/`` (absolute path), made."""
    # microseconds: two runs started within a second (tests, scripts) get two folders
    stamp = _dt.datetime.now().strftime('%Y%m%d-%H%M%S-%f')
    run_dir = os.path.abspath(os.path.join(output_root, f'{stamp}-{kind}'))
    os.makedirs(run_dir)
    return run_dir


def point_latest(output_root: str, run_dir: str) -> None:
    """``<output_root>/latest`` -> ``run_dir`` (relative, replaced atomically); a real
    folder of that name is left alone."""
    latest = os.path.join(output_root, 'latest')
    if os.path.exists(latest) and not os.path.islink(latest):
        return
    tmp = f'{latest}.{os.getpid()}'
    if os.path.lexists(tmp):
        os.unlink(tmp)
    os.symlink(os.path.basename(run_dir), tmp)
    os.replace(tmp, latest)


def mark_failed(run_dir: str, kind: str, domain_id: Optional[int],
                exc: BaseException) -> None:
    """summary.json of a run that left nothing to summarise: status, reason, the log."""
    reason = 'interrupted' if isinstance(exc, KeyboardInterrupt) else str(exc) or \
        type(exc).__name__
    summary = {'status': 'failed', 'kind': kind, 'reason': reason, 'run_dir': run_dir,
               'logs': os.path.join(run_dir, 'logs'), 'ros_domain_id': domain_id}
    fatal = getattr(exc, 'fatal', None)
    if fatal is not None:
        summary.update(failed_node=exc.label, exit_code=exc.code, fatal=fatal)
    strict_json.dump(summary, os.path.join(run_dir, 'summary.json'))
