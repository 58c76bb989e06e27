"""Tables the package provides without a user step.

* The continuous-observation tracking table is shipped in the package (``data/``).
* The dissertation's two observation-loss tables (§4.3.3) are *built in*: named, solved on first use
  (about a minute each on two cores) and kept in the table store
  (:mod:`sdc_guidance.policy.store`), so a 3 MB file per table need not live in the source
  tree.  A node or the CLI names them as ``builtin:<name>``.
"""
from __future__ import annotations

import os
from importlib import resources
from typing import Callable, Optional

from sdc_guidance.models.observation_loss import ObservationLossParameters
from sdc_guidance.models.tracking import TrackingParameters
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
    """The package's cache: ``$XDG_CACHE_HOME/sdc_guidance`` (``~/.cache/...``); the table
    store lives in it unless ``$SDC_GUIDANCE_TABLE_STORE`` names another place."""
    return os.path.join(os.environ.get('XDG_CACHE_HOME', os.path.expanduser('~/.cache')),
                        'sdc_guidance')


def default_tracking_table_path() -> str:
    """Path of the table installed with the package."""
    return str(resources.files('sdc_guidance') / 'data' / DEFAULT_TRACKING_FILE)


def load_default_tracking_table() -> tuple[PolicyTable, str]:
    """The shipped table and its path; if it is missing from this install, solve it (about a
    second) into the table store."""
    from sdc_guidance.policy.store import TableStore
    return TableStore().get(DEFAULT_TRACKING)


def builtin_table_path(name: str) -> str:
    """The table store's path of built-in table ``name`` (its key is the table's parameters,
    so a changed definition is never served from a stale entry)."""
    from sdc_guidance.policy.store import TableStore
    return TableStore().path(builtin_parameters(name))


def load_builtin_table(name: str, progress: Optional[Callable[[str], None]] = None
                       ) -> tuple[PolicyTable, str]:
    """Built-in table ``name`` (see :data:`BUILTIN_LOSS_TABLES`) and its path.

    Solved into the table store on first use; ``progress(message)`` is told before a solve
    starts.

    Raises
    ------
    PolicyTableError
        For an unknown name.
    sdc_guidance.mca.solver.ConvergenceError
        If the solve does not converge (nothing is stored then).
    """
    from sdc_guidance.policy.store import TableStore
    params = builtin_parameters(name)
    store = TableStore()
    if progress is not None and store.find(params) is None:
        progress(f'solving built-in table {name!r} (first use; about a minute), storing it '
                 f'at {store.path(params)}')
    return store.get(params)


def load_table(spec: str, progress: Optional[Callable[[str], None]] = None
               ) -> tuple[PolicyTable, str]:
    """A table from a user setting: '' = the shipped tracking table, ``builtin:<name>`` = a
    built-in table, anything else = a file path."""
    if not spec:
        return load_default_tracking_table()
    if spec.startswith(BUILTIN_PREFIX):
        return load_builtin_table(spec[len(BUILTIN_PREFIX):], progress)
    return PolicyTable.load(spec), spec


def builtin_parameters(name: str) -> ObservationLossParameters:
    """The problem of built-in table ``name``; PolicyTableError for an unknown name."""
    if name not in BUILTIN_LOSS_TABLES:
        raise PolicyTableError(f'unknown built-in table {name!r}; choose one of '
                               f'{", ".join(sorted(BUILTIN_LOSS_TABLES))}')
    return BUILTIN_LOSS_TABLES[name]
