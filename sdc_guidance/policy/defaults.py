"""Tables the package provides without a user step.

* The continuous-observation tracking table is shipped in the package (``data/``).
* The dissertation's two observation-loss tables (§4.3.3) are *built in*: named, solved on first use
  (about a minute each on two cores) and cached under ``$XDG_CACHE_HOME/sdc_guidance``, so a
  3 MB file per table need not live in the source tree.  A node or the CLI names them as
  ``builtin:<name>``.
"""
from __future__ import annotations

import hashlib
import json
import os
from importlib import resources
from typing import Callable, Optional

from sdc_guidance.models.observation_loss import ObservationLossParameters
from sdc_guidance.models.tracking import TrackingParameters, tracking_problem
from sdc_guidance.policy.solve import compute_observation_loss_table, compute_table
from sdc_guidance.policy.table import PolicyTable, PolicyTableError

#: Parameters of the shipped table: the dissertation's §4.3.2 case, epsilon = 0.
DEFAULT_TRACKING = TrackingParameters()
DEFAULT_TRACKING_FILE = 'tracking_default.npz'

#: Grid of the observation-loss tables: dr = 1 m, 64 angles, dtau = 0.5 s.  Finer (r, phi)
#: grids were measured to give a *worse* closed-loop policy (see README, "Observation loss").
LOSS_TRACKING = TrackingParameters(n_r=81, n_phi=64)
#: Built-in tables, by name: the dissertation's two loss/recovery cases.
BUILTIN_LOSS_TABLES = {
    'observation_loss_0.01_0.1': ObservationLossParameters(LOSS_TRACKING, 0.01, 0.1,
                                                           tau_step=0.5),
    'observation_loss_0.05_0.5': ObservationLossParameters(LOSS_TRACKING, 0.05, 0.5,
                                                           tau_step=0.5),
}
BUILTIN_PREFIX = 'builtin:'


def cache_directory() -> str:
    """Where solved tables are cached: ``$XDG_CACHE_HOME/sdc_guidance`` (``~/.cache/...``)."""
    return os.path.join(os.environ.get('XDG_CACHE_HOME', os.path.expanduser('~/.cache')),
                        'sdc_guidance')


def default_tracking_table_path() -> str:
    """Path of the table installed with the package."""
    return str(resources.files('sdc_guidance') / 'data' / DEFAULT_TRACKING_FILE)


def load_default_tracking_table() -> tuple[PolicyTable, str]:
    """The shipped table and its path; if it is missing from this install, solve it (about a
    second) and cache it under ``$XDG_CACHE_HOME/sdc_guidance``."""
    path = default_tracking_table_path()
    if os.path.isfile(path):
        return PolicyTable.load(path), path
    cache = os.path.join(cache_directory(), DEFAULT_TRACKING_FILE)
    if os.path.isfile(cache):
        return PolicyTable.load(cache), cache
    table = compute_table(tracking_problem(DEFAULT_TRACKING))
    return table, table.save(cache)


def builtin_table_path(name: str) -> str:
    """Cache path of built-in table ``name``; the file name carries a hash of its parameters,
    so a changed definition is never served from a stale cache."""
    params = _builtin_parameters(name)
    digest = hashlib.sha256(json.dumps(params.to_dict(), sort_keys=True).encode()).hexdigest()
    return os.path.join(cache_directory(), f'{name}-{digest[:12]}.npz')


def load_builtin_table(name: str, progress: Optional[Callable[[str], None]] = None
                       ) -> tuple[PolicyTable, str]:
    """Built-in table ``name`` (see :data:`BUILTIN_LOSS_TABLES`) and its path.

    Solved and cached on first use; ``progress(message)`` is told before a solve starts.

    Raises
    ------
    PolicyTableError
        For an unknown name.
    sdc_guidance.mca.solver.ConvergenceError
        If the solve does not converge (nothing is cached then).
    """
    path = builtin_table_path(name)
    if os.path.isfile(path):
        return PolicyTable.load(path), path
    if progress is not None:
        progress(f'solving built-in table {name!r} (first use; about a minute), caching it '
                 f'at {path}')
    table = compute_observation_loss_table(_builtin_parameters(name))
    return table, table.save(path)


def load_table(spec: str, progress: Optional[Callable[[str], None]] = None
               ) -> tuple[PolicyTable, str]:
    """A table from a user setting: '' = the shipped tracking table, ``builtin:<name>`` = a
    built-in table, anything else = a file path."""
    if not spec:
        return load_default_tracking_table()
    if spec.startswith(BUILTIN_PREFIX):
        return load_builtin_table(spec[len(BUILTIN_PREFIX):], progress)
    return PolicyTable.load(spec), spec


def _builtin_parameters(name: str) -> ObservationLossParameters:
    if name not in BUILTIN_LOSS_TABLES:
        raise PolicyTableError(f'unknown built-in table {name!r}; choose one of '
                               f'{", ".join(sorted(BUILTIN_LOSS_TABLES))}')
    return BUILTIN_LOSS_TABLES[name]
