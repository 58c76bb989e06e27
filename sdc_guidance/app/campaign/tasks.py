"""A campaign as tasks: one table solve per distinct table, Monte Carlo chunks per point and law.

Both kinds of task are pure functions of their description, so running one twice (a worker
lost mid-task and the task retried, a resumed campaign) gives the same result bit for bit:

* :func:`solve_table` writes the table into the table store
  (:mod:`sdc_guidance.policy.store`: keyed by its parameters and the solver's version,
  atomically, one solve however many processes ask at once), or finds it there -- every
  point, every campaign, ``sdc-guidance solve`` and the nodes that need the same table read
  the same file;
* :func:`run_chunk` simulates ``n_runs`` runs of one law at one point from its own random
  stream, :func:`chunk_seed`.

Random streams.  A chunk's stream is ``SeedSequence(master seed, spawn_key=(point hash,
law slot, chunk index))``.  Laws compared at a point are *paired*: they all use law slot 0,
so run i of chunk k sees the same initial state and noise under every law (common random
numbers; the paired differences in :mod:`.results` rely on it).  The point enters by the hash
of its parameters, not its position in the grid, so adding points to a sweep leaves the
streams -- and the stored chunks -- of the others unchanged.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from typing import Mapping, Optional

import numpy as np

from sdc_guidance.app.campaign.config import Campaign, point_key

#: Bump when a chunk's content would change for the same description (invalidates stores).
CHUNK_FORMAT = 1
#: All compared laws use this slot of the spawn key: paired noise.
PAIRED_LAW_SLOT = 0


@dataclass(frozen=True)
class TableTask:
    """Solve (or find) one policy table.  ``path`` is where it is cached."""

    kind: str
    parameters: tuple   # sorted (name, value) pairs: hashable
    path: str

    @property
    def key(self) -> str:
        return os.path.basename(self.path)[:-len('.npz')]


@dataclass(frozen=True)
class ChunkTask:
    """``n_runs`` runs of ``law`` at grid point ``point_index`` (chunk ``chunk`` of it)."""

    scenario: str
    point_index: int
    point: tuple        # sorted (name, value) pairs
    law: str
    chunk: int
    n_runs: int
    duration: float
    seed: int
    table: Optional[str]        # key of the TableTask it needs, or None

    @property
    def point_dict(self) -> dict:
        return dict(self.point)

    @property
    def key(self) -> str:
        """Content hash naming the chunk's result file: everything the result depends on."""
        text = json.dumps({'format': CHUNK_FORMAT, 'scenario': self.scenario,
                           'point': self.point_dict, 'law': self.law, 'chunk': self.chunk,
                           'n_runs': self.n_runs, 'duration': self.duration,
                           'seed': self.seed, 'table': self.table}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:24]


def chunk_seed(master_seed: int, point: Mapping, chunk: int,
               law_slot: int = PAIRED_LAW_SLOT) -> np.random.SeedSequence:
    """The random stream of a chunk (see the module docstring)."""
    return np.random.SeedSequence(master_seed, spawn_key=(int(point_key(point)[:15], 16),
                                                          law_slot, chunk))


# ---- tables -----------------------------------------------------------------------------------
def table_parameters_object(kind: str, parameters: Mapping):
    """The problem parameters of a table kind, built from a flat mapping (None for the
    shipped table).

    Raises
    ------
    TypeError, ValueError
        For parameters the problem refuses.
    """
    if kind == 'shipped-tracking':
        return None
    from sdc_guidance.policy.store import problem_parameters
    return problem_parameters(kind, parameters)


def table_grid(kind: str, parameters: Mapping):
    """The grid of a table kind's problem (None for the shipped table): building it checks
    the parameters without solving anything.

    Raises
    ------
    TypeError, ValueError
        For parameters the problem refuses.
    """
    params = table_parameters_object(kind, parameters)
    if kind == 'tracking':
        from sdc_guidance.models.tracking import tracking_grid
        return tracking_grid(params)
    if kind == 'observation-loss':
        from sdc_guidance.models.observation_loss import observation_loss_grid
        return observation_loss_grid(params)
    if kind in ('wind-w1', 'wind-w2'):
        from sdc_guidance.models.wind import w1_grid, w2_grid
        return (w1_grid if kind == 'wind-w1' else w2_grid)(params)
    return None


def table_task(kind: str, parameters: Mapping, cache: str) -> TableTask:
    """The task of the table ``kind`` with ``parameters``, kept in the table store in
    directory ``cache`` (:class:`~sdc_guidance.policy.store.TableStore`)."""
    from sdc_guidance.policy.store import TableStore
    params = tuple(sorted(parameters.items()))
    if kind == 'shipped-tracking':
        from sdc_guidance.policy.defaults import default_tracking_table_path
        return TableTask(kind, params, default_tracking_table_path())
    store = TableStore(cache)
    problem = table_parameters_object(kind, parameters)
    return TableTask(kind, params, store.find(problem) or store.path(problem))


def solve_table(task: TableTask) -> str:
    """Make sure the table of ``task`` is in the store; returns its path.

    A table the package ships for the problem (the shipped tracking and wind tables) is read
    from the package; one another process is solving is waited for, not solved twice
    (:meth:`~sdc_guidance.policy.store.TableStore.get`).

    Raises
    ------
    sdc_guidance.mca.solver.ConvergenceError
        If the solve does not converge (nothing is stored then).
    """
    if os.path.isfile(task.path):
        return task.path
    if task.kind == 'shipped-tracking':
        from sdc_guidance.policy.defaults import load_default_tracking_table
        return load_default_tracking_table()[1]
    from sdc_guidance.policy.store import TableStore
    return TableStore(os.path.dirname(task.path)).get(
        table_parameters_object(task.kind, dict(task.parameters)))[1]


# ---- expansion
# ------------------------------------------------------------------------------------
def expand(campaign: Campaign) -> tuple[dict, list]:
    """Tables (key -> TableTask, each distinct table once) and chunks (in the canonical
    order: point, law, chunk) of ``campaign``."""
    tables: dict[str, TableTask] = {}
    chunks: list[ChunkTask] = []
    sizes = campaign.chunk_sizes()
    for index, point in enumerate(campaign.points):
        items = tuple(sorted(point.items()))
        for law in campaign.laws:
            spec = campaign.scenario.table(law, point)
            key = None
            if spec is not None:
                task = table_task(spec[0], spec[1], campaign.table_cache)
                tables.setdefault(task.key, task)
                key = task.key
            for chunk, n_runs in enumerate(sizes):
                chunks.append(ChunkTask(campaign.scenario.name, index, items, law, chunk,
                                        n_runs, campaign.duration, campaign.seed, key))
    return tables, chunks


def run_chunk(task: ChunkTask, table_path: Optional[str] = None) -> dict:
    """Simulate one chunk: per-run arrays (name -> ndarray (n_runs,)).

    ``table_path`` is the result of the chunk's :func:`solve_table` (Dask passes it in once
    the table task has finished); the table is read once per worker process.
    """
    from sdc_guidance.app.campaign.scenarios import SCENARIOS
    scenario = SCENARIOS[task.scenario]
    point = task.point_dict
    raw = scenario.simulate(task.law, point, task.n_runs, task.duration,
                            chunk_seed(task.seed, point, task.chunk), table_path)
    return {name: np.asarray(value) for name, value in raw.items()}
