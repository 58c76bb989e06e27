"""The table store: every policy table solved here, on disk, keyed by its problem and the
solver's version.

A node re-solving its table live (:mod:`sdc_guidance.nodes.table_resolve`), the campaign
engine (:mod:`sdc_guidance.app.campaign.tasks`), the built-in tables
(:mod:`sdc_guidance.policy.defaults`) and ``sdc-guidance solve`` share it, so a table solved
once by any of them is found by all the others: a setting made before is instant.

Location: ``$SDC_GUIDANCE_TABLE_STORE`` if set, else ``$XDG_CACHE_HOME/sdc_guidance/tables``
(``~/.cache/sdc_guidance/tables``).  A campaign's ``table_cache`` names another one.

One entry is one ordinary table file (:class:`~sdc_guidance.policy.table.PolicyTable`),
named ``<kind>-<problem key>-<solver version>.npz``:

* the *kind* is the solver (:data:`KINDS`: ``tracking``, ``observation-loss``, ``wind-w1``,
  ``wind-w2``);
* the *problem key* is 16 hex digits of the SHA-256 of the problem's parameters (every field
  of its parameter object, e.g. :class:`~sdc_guidance.models.tracking.TrackingParameters`,
  floats as floats) and of the solver options that change the result (tolerance, method);
* the *solver version* (:func:`solver_version`) is 8 hex digits of the SHA-256 of the source
  of every module that computes a table (:data:`SOLVER_SOURCES`): an edit to the solver makes
  a new version, so a table is never served from an older solver (``sdc-guidance tables
  prune`` removes those).

Concurrent writers: a process about to solve an absent entry takes an exclusive lock
(``fcntl.flock`` on ``<entry>.lock``; released by the kernel if the process dies), looks
again, and solves only if the entry is still absent, so two nodes asking for the same table
at once solve it once; the file is written under a unique temporary name and renamed into
place (:meth:`PolicyTable.save`), so a reader never sees half a table and needs no lock.

A problem the package ships or builds a table for (the shipped tracking and wind tables) is
served from the package, not stored again.

See Also
--------
sdc_guidance.app.cli : ``sdc-guidance tables list`` and ``prune``; ``solve`` stores its table.
"""
from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import functools
import hashlib
import json
import os
import re
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Mapping, Optional

from sdc_guidance.policy.table import PolicyTable, PolicyTableError

__all__ = ['KINDS', 'SOLVER_SOURCES', 'STORE_VARIABLE', 'StoreEntry', 'TableStore',
           'kind_of', 'problem_parameters', 'solver_version', 'store_directory']

#: Environment variable naming the store's directory.
STORE_VARIABLE = 'SDC_GUIDANCE_TABLE_STORE'

#: Modules (paths under ``sdc_guidance/``) whose source makes the solver version: everything
#: the four kinds' solves import (test/test_table_store.py checks the list is complete).
SOLVER_SOURCES = (
    'mca/exits.py', 'mca/first_exit.py', 'mca/grid.py', 'mca/hybrid.py',
    'mca/interpolation.py', 'mca/jumps.py', 'mca/problem.py', 'mca/solver.py',
    'mca/transitions.py', 'models/geometry.py', 'models/observation_loss.py',
    'models/tracking.py', 'models/wind.py', 'laws/dubins.py', 'policy/solve.py',
    'policy/table.py', 'policy/wind_law.py',
)


@dataclass(frozen=True)
class Kind:
    """One solver of the store.

    Attributes
    ----------
    name : str
        As in the entry's file name and ``sdc-guidance solve`` (``tracking-loss`` there is
        ``observation-loss`` here, as in campaigns).
    options : mapping
        The solver options that change the result, with their defaults.
    """

    name: str
    options: Mapping[str, Any]

    def parameters(self, values: Mapping):
        """The problem's parameter object from a flat mapping (TypeError, ValueError for
        what the problem refuses)."""
        if self.name == 'tracking':
            from sdc_guidance.models.tracking import TrackingParameters
            return TrackingParameters(**values)
        if self.name == 'observation-loss':
            from sdc_guidance.models.observation_loss import ObservationLossParameters
            return ObservationLossParameters.from_flat(values)
        from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters
        return (WindW1Parameters if self.name == 'wind-w1' else WindW2Parameters)(**values)

    def solve(self, params, options: Mapping, progress: Optional[Mapping] = None
              ) -> PolicyTable:
        """Solve ``params`` with ``options`` (complete); ``progress`` holds the solver's
        callbacks by keyword (``progress``, ``plane_progress``, ``level_progress``).

        Raises
        ------
        sdc_guidance.mca.solver.ConvergenceError
        """
        progress = dict(progress or {})
        if self.name == 'tracking':
            from sdc_guidance.models.tracking import tracking_problem
            from sdc_guidance.policy.solve import compute_table
            return compute_table(tracking_problem(params), **options, **progress)
        if self.name == 'observation-loss':
            from sdc_guidance.policy.solve import compute_observation_loss_table
            return compute_observation_loss_table(params, **options, **progress)
        from sdc_guidance.policy.wind_law import compute_wind_table
        return compute_wind_table(params, **options, **progress)

    def packaged(self, params) -> Optional[str]:
        """Path of the table the package ships for exactly ``params``, or None."""
        if self.name == 'tracking':
            from sdc_guidance.policy.defaults import DEFAULT_TRACKING, default_tracking_table_path
            path = default_tracking_table_path()
            return path if params == DEFAULT_TRACKING and os.path.isfile(path) else None
        if self.name in ('wind-w1', 'wind-w2'):
            from sdc_guidance.policy.wind_law import default_wind_parameters, \
                default_wind_table_path
            model = self.name.replace('-', '_')
            path = default_wind_table_path(model)
            return path if params == default_wind_parameters(model) and os.path.isfile(path) \
                else None
        return None


#: The store's solvers, by name.
KINDS = {
    'tracking': Kind('tracking', {'tolerance': 1e-6, 'method': 'policy_iteration',
                                  'coarse_levels': 2}),
    'observation-loss': Kind('observation-loss', {'tolerance': 1e-6, 'max_sweeps': 50,
                                                  'max_plane_iterations': 100}),
    'wind-w1': Kind('wind-w1', {'tolerance': 1e-6, 'coarse_levels': 2, 'evaluation': 'auto'}),
    'wind-w2': Kind('wind-w2', {'tolerance': 1e-6, 'coarse_levels': 2, 'evaluation': 'auto'}),
}

_ENTRY = re.compile(r'^(?P<kind>[a-z0-9-]+?)-(?P<problem>[0-9a-f]{16})-(?P<solver>[0-9a-f]{8})'
                    r'\.npz$')


def kind_of(params) -> str:
    """The store kind of a problem parameter object (``TrackingParameters`` -> 'tracking')."""
    from sdc_guidance.models.observation_loss import ObservationLossParameters
    from sdc_guidance.models.tracking import TrackingParameters
    from sdc_guidance.models.wind import WindW1Parameters, WindW2Parameters
    for cls, name in ((TrackingParameters, 'tracking'),
                      (ObservationLossParameters, 'observation-loss'),
                      (WindW1Parameters, 'wind-w1'), (WindW2Parameters, 'wind-w2')):
        if isinstance(params, cls):
            return name
    raise TypeError(f'no table kind for {type(params).__name__}')


def problem_parameters(kind: str, values: Mapping):
    """The parameter object of the problem of ``kind`` from a flat mapping.

    Raises
    ------
    ValueError
        For an unknown kind, or parameters the problem refuses (also TypeError).
    """
    if kind not in KINDS:
        raise ValueError(f'unknown table kind {kind!r}; known: {", ".join(KINDS)}')
    return KINDS[kind].parameters(values)


def store_directory() -> str:
    """``$SDC_GUIDANCE_TABLE_STORE``, else ``$XDG_CACHE_HOME/sdc_guidance/tables``."""
    named = os.environ.get(STORE_VARIABLE)
    if named:
        return os.path.abspath(os.path.expanduser(named))
    from sdc_guidance.policy.defaults import cache_directory
    return os.path.join(cache_directory(), 'tables')


@functools.lru_cache(maxsize=1)
def solver_version() -> str:
    """8 hex digits of the SHA-256 over the source of :data:`SOLVER_SOURCES` (names and
    bytes): the same for the same solver code, whatever the install."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    digest = hashlib.sha256()
    for name in SOLVER_SOURCES:
        digest.update(name.encode() + b'\0')
        with open(os.path.join(root, name), 'rb') as f:
            digest.update(f.read())
    return digest.hexdigest()[:8]


def _normalized(params):
    """``params`` rebuilt with its float fields (nested ones too) as floats: ``speed=10``
    and ``speed=10.0`` are one problem, and the table stores 10.0."""
    values = {}
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if dataclasses.is_dataclass(value):
            value = _normalized(value)
        elif f.type in ('float', float) and not isinstance(value, bool):
            value = float(value)
        values[f.name] = value
    return type(params)(**values)


def _options(kind: str, options: Optional[Mapping]) -> dict:
    known = KINDS[kind].options
    unknown = sorted(set(options or {}) - set(known))
    if unknown:
        raise ValueError(f'unknown solver option(s) for {kind}: {", ".join(unknown)}; '
                         f'known: {", ".join(known)}')
    merged = {**known, **(options or {})}
    return {k: type(known[k])(v) for k, v in merged.items()}


@dataclass(frozen=True)
class StoreEntry:
    """One table of the store, as ``sdc-guidance tables list`` shows it.

    Attributes
    ----------
    path : str
    kind : str
    solver : str
        The solver version that made it.
    current : bool
        Whether that is this install's :func:`solver_version`.
    size : int
        Bytes.
    modified : float
        POSIX time of the file.
    parameters : dict
        The table's physical parameters (empty if its metadata cannot be read).
    """

    path: str
    kind: str
    solver: str
    current: bool
    size: int
    modified: float
    parameters: dict


class TableStore:
    """The table store in ``directory`` (default :func:`store_directory`).

    Parameters
    ----------
    directory : str, optional
        Created on the first write.
    """

    def __init__(self, directory: Optional[str] = None) -> None:
        self.directory = os.path.abspath(os.path.expanduser(directory or store_directory()))

    # ---- lookup ------------------------------------------------------------------------------
    def path(self, params, options: Optional[Mapping] = None) -> str:
        """Where the table of ``params`` (a problem parameter object) solved with ``options``
        is stored, whether or not it is there."""
        kind = kind_of(params)
        text = json.dumps({'kind': kind, 'parameters': dataclasses.asdict(_normalized(params)),
                           'options': _options(kind, options)}, sort_keys=True)
        key = hashlib.sha256(text.encode()).hexdigest()[:16]
        return os.path.join(self.directory, f'{kind}-{key}-{solver_version()}.npz')

    def find(self, params, options: Optional[Mapping] = None) -> Optional[str]:
        """Path of an existing table of ``params``: the package's own (default options
        only) or the store's entry; None if there is none."""
        kind = kind_of(params)
        if not options or _options(kind, options) == _options(kind, None):
            packaged = KINDS[kind].packaged(params)
            if packaged is not None:
                return packaged
        path = self.path(params, options)
        return path if os.path.isfile(path) else None

    def get(self, params, options: Optional[Mapping] = None,
            progress: Optional[Mapping] = None,
            log: Optional[Callable[[str], None]] = None) -> tuple[PolicyTable, str]:
        """The table of ``params`` and its path: found, or solved now and stored.

        Parameters
        ----------
        params : parameter object
            ``TrackingParameters``, ``ObservationLossParameters``, ``WindW1Parameters`` or
            ``WindW2Parameters``.
        options : mapping, optional
            Solver options of the kind (:data:`KINDS`); unknown ones raise ValueError.
        progress : mapping, optional
            The solver's progress callbacks by keyword.
        log : callable, optional
            Told before a solve starts (and while it waits for another process's).

        Raises
        ------
        sdc_guidance.mca.solver.ConvergenceError
            Nothing is stored then.
        PolicyTableError
            If the entry on disk is unreadable (it is removed, so the next call solves).
        """
        found = self.find(params, options)
        if found is not None:
            return self._load(found), found
        kind = kind_of(params)
        path = self.path(params, options)
        with self._locked(path, log):
            if os.path.isfile(path):            # another process solved it meanwhile
                return self._load(path), path
            if log is not None:
                log(f'solving {kind} table into the store: {path}')
            table = KINDS[kind].solve(_normalized(params), _options(kind, options), progress)
            return table, table.save(path)

    def _load(self, path: str) -> PolicyTable:
        try:
            return PolicyTable.load(path)
        except PolicyTableError:
            if os.path.dirname(os.path.abspath(path)) == self.directory:
                with contextlib.suppress(OSError):
                    os.remove(path)             # a damaged entry is solved again next time
            raise

    @contextlib.contextmanager
    def _locked(self, path: str, log: Optional[Callable[[str], None]]) -> Iterator[None]:
        """An exclusive lock on ``path`` + '.lock' (none where fcntl is missing)."""
        os.makedirs(self.directory, exist_ok=True)
        try:
            import fcntl
        except ImportError:                     # not POSIX: writes are still atomic
            yield
            return
        with open(path + '.lock', 'a') as lock:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if log is not None:
                    log(f'waiting for another process solving {os.path.basename(path)}')
                fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)

    # ---- maintenance -------------------------------------------------------------------------
    def entries(self) -> list[StoreEntry]:
        """Every table of the store, oldest first."""
        try:
            names = os.listdir(self.directory)
        except FileNotFoundError:
            return []
        found = []
        version = solver_version()
        for name in names:
            match = _ENTRY.match(name)
            if match is None:
                continue
            path = os.path.join(self.directory, name)
            try:
                stat = os.stat(path)
            except FileNotFoundError:           # pruned meanwhile
                continue
            found.append(StoreEntry(path, match['kind'], match['solver'],
                                    match['solver'] == version, stat.st_size, stat.st_mtime,
                                    _table_parameters(path)))
        return sorted(found, key=lambda e: (e.modified, e.path))

    def prune(self, everything: bool = False, older_than_days: Optional[float] = None,
              now: Optional[float] = None) -> list[StoreEntry]:
        """Remove the entries of other solver versions (``everything``: all entries; with
        ``older_than_days``: only those last written longer ago); returns what was removed.
        An entry being solved is not listed yet, so it is never removed."""
        now = _dt.datetime.now().timestamp() if now is None else now
        removed = []
        for entry in self.entries():
            if not everything and entry.current:
                continue
            if older_than_days is not None and now - entry.modified < older_than_days * 86400:
                continue
            with contextlib.suppress(FileNotFoundError):
                os.remove(entry.path)
                removed.append(entry)
            with contextlib.suppress(OSError):
                os.remove(entry.path + '.lock')
        return removed


def _table_parameters(path: str) -> dict:
    """The physical parameters in a table file's metadata, without reading its arrays."""
    import numpy as np
    try:
        with np.load(path, allow_pickle=False) as data:
            return dict(json.loads(str(data['metadata'])).get('parameters', {}))
    except Exception:  # noqa: BLE001 - a damaged entry is still listed, without parameters
        return {}
