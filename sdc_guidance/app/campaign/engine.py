"""Run a campaign's tasks in this process or on a Dask distributed cluster.

* Inline (``client=None``): tables, then chunks, one after the other -- the reference every
  cluster run must equal bit for bit.
* Dask (:func:`cluster_client`): an embedded ``LocalCluster`` of worker *processes* with one
  thread each (numpy, BLAS and numba inside a task then never oversubscribe the cores), or
  any running scheduler (``tcp://host:8786``: dask-jobqueue, Kubernetes, ``dask scheduler``
  by hand).  Table solves are tasks; each chunk task depends on its table's future, so a
  table is solved once, before the chunks that read it, and the workers read it from the
  shared table cache (on a real cluster that directory must be on a shared file system).

Every chunk is stored (:class:`~.store.ChunkStore`) by the client as soon as its result
arrives, and chunks already in the folder are not submitted again: re-running the command
resumes.  Tasks are pure functions of their description, so when a worker dies the scheduler
re-runs its task elsewhere with the same result.
"""
from __future__ import annotations

import contextlib
import importlib.util
import json
import logging
import os
from typing import Callable, Iterator, Optional

from tqdm import tqdm

from sdc_guidance.app.campaign.config import Campaign
from sdc_guidance.app.campaign.store import ChunkStore
from sdc_guidance.app.campaign.tasks import ChunkTask, expand, run_chunk, solve_table
from sdc_guidance.errors import SchedulerConnectionError

#: How long to try to reach a given scheduler, s.
SCHEDULER_TIMEOUT_S = 10.0
#: Retries of a task that raised (a lost worker is retried by the scheduler regardless).
TASK_RETRIES = 2
#: Dask distributed is optional: it has no rosdep key on ROS 2 Jazzy (docs/install.md).
DASK_MISSING = ("Dask distributed is not installed (no rosdep key on ROS 2 Jazzy): "
                "pip install 'dask[distributed]>=2024.1'")


def default_workers() -> int:
    """Worker processes of the embedded cluster: the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:          # not on Linux
        return os.cpu_count() or 1


#: Imported on every worker when the client connects, so the first chunk on a worker does not
#: pay for them (about a second per process here): start-up cost, not per-task cost.
WORKER_IMPORTS = ('sdc_guidance.app.campaign.tasks', 'sdc_guidance.app.campaign.scenarios',
                  'sdc_guidance.sim.tracking_run', 'sdc_guidance.sim.wind_run',
                  'sdc_guidance.policy.tracking_law', 'sdc_guidance.policy.wind_law',
                  'sdc_guidance.analysis.tracking', 'sdc_guidance.analysis.observation_loss')


def _import_on_worker(names: tuple) -> None:
    import importlib
    for name in names:
        importlib.import_module(name)
    _load_kernels()


def _load_kernels() -> None:
    """Load the compiled Monte Carlo kernels (numba's disk cache; a compile on a new machine)
    with two-run simulations on the shipped tables: 0.5 s per process here, start-up cost
    that would otherwise fall on each worker's first chunk."""
    from sdc_guidance.models.wind import WindW1Parameters
    from sdc_guidance.policy.defaults import load_table
    from sdc_guidance.policy.tracking_law import TrackingLaw
    from sdc_guidance.policy.wind_law import TableWindLaw, load_default_wind_table
    from sdc_guidance.sim.targets import BrownianTarget
    from sdc_guidance.sim.tracking_run import simulate_tracking, table_controller
    from sdc_guidance.sim.wind_run import simulate_wind
    table, _ = load_table('')
    law = TrackingLaw(table, 'linear', table.parameters['max_turn_rate'])
    simulate_tracking(table_controller(law), BrownianTarget(), 2, 0.1,
                      table.parameters['speed'], table.parameters['max_turn_rate'])
    simulate_wind(TableWindLaw(load_default_wind_table('wind_w1')[0]), WindW1Parameters(),
                  (1.0, 0.0), 2, horizon=0.05)


@contextlib.contextmanager
def cluster_client(scheduler: Optional[str] = None, workers: Optional[int] = None,
                   log: Callable[[str], None] = print) -> Iterator:
    """A ``dask.distributed.Client`` for a campaign, closed (with its cluster) on exit.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler, e.g. ``tcp://host:8786``; attach to it
        (:class:`SchedulerConnectionError` if it cannot be reached).
    workers : int, optional
        Otherwise: worker processes of an embedded LocalCluster (one thread each; default
        :func:`default_workers`).  0 yields None: run inline, without a cluster.
    log : callable
        Told the dashboard address when there is one, and, without Dask distributed
        installed, that the campaign runs inline (one line: it yields None then).

    Raises
    ------
    SchedulerConnectionError
        For ``scheduler`` without Dask distributed installed, too.
    """
    if scheduler is None and workers == 0:
        yield None
        return
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        if scheduler is not None:
            raise SchedulerConnectionError(f'cannot reach {scheduler!r}: {DASK_MISSING}')
        # the same results (inline is the reference a cluster run equals), on one core
        log(f'WARN: {DASK_MISSING}; the campaign runs inline in this process (--workers 0)')
        yield None
        return
    cluster = None
    if scheduler is None:
        # ':0': a free port, so campaigns running side by side do not collide on 8787
        cluster = LocalCluster(n_workers=workers or default_workers(), threads_per_worker=1,
                               processes=True, dashboard_address=':0',
                               silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
        except (OSError, ValueError) as exc:   # refused, timed out, malformed address
            raise SchedulerConnectionError(f'cannot connect to the Dask scheduler '
                                           f'{scheduler!r}: {exc}') from exc
    try:
        client.run(_import_on_worker, WORKER_IMPORTS)
        services = client.scheduler_info().get('services', {})
        if 'dashboard' in services:
            # distributed serves the address without bokeh too, with a page asking for it
            hint = '' if importlib.util.find_spec('bokeh') else ' (pip install bokeh to see it)'
            log(f'Dask dashboard: {client.dashboard_link}{hint}')
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_campaign(campaign: Campaign, output: str, client=None, progress: bool = True,
                 on_chunk: Optional[Callable[[ChunkTask, int], None]] = None,
                 log: Callable[[str], None] = print, plot: bool = True) -> dict:
    """Run (or resume) ``campaign`` into the folder ``output``; returns the aggregate.

    Parameters
    ----------
    campaign : Campaign
    output : str
        Campaign folder: ``chunks/`` (one file per finished chunk), then ``results.csv``,
        ``results.json``, ``differences.csv``, ``runs.csv`` and ``plots/``.
    client : dask.distributed.Client, optional
        None runs inline in this process.
    progress : bool
        Show a tqdm bar over the chunks, with the ETA.
    on_chunk : callable (task, chunks_done), optional
        Called after each stored chunk.
    log : callable
        Where messages go (table solves, skipped chunks).
    plot : bool
        Write ``plots/`` (False: numbers only).

    Returns
    -------
    dict
        The aggregate of :func:`sdc_guidance.app.campaign.results.aggregate`, also written to
        the folder.

    Raises
    ------
    KeyboardInterrupt
        Passed on after cancelling the submitted tasks; every chunk stored so far stays, and
        running again resumes.
    """
    from sdc_guidance.app.campaign.plots import plot_campaign
    from sdc_guidance.app.campaign.results import aggregate, write_results
    os.makedirs(output, exist_ok=True)
    with open(os.path.join(output, 'campaign.json'), 'w') as f:
        json.dump(campaign.describe(), f, indent=1, sort_keys=True)
    tables, chunks = expand(campaign)
    store = ChunkStore(output)
    todo = [c for c in chunks if not store.has(c)]
    if len(todo) < len(chunks):
        log(f'{len(chunks) - len(todo)} of {len(chunks)} chunks already in {output}: '
            'skipping them')
    needed = sorted({c.table for c in todo if c.table is not None})
    bar = tqdm(total=len(chunks), initial=len(chunks) - len(todo), unit='chunk',
               desc=f'campaign {campaign.scenario.name}', disable=not progress,
               dynamic_ncols=True)
    done = [len(chunks) - len(todo)]

    def stored(task: ChunkTask, arrays: dict) -> None:
        store.write(task, arrays)
        done[0] += 1
        bar.update(1)
        if on_chunk is not None:
            on_chunk(task, done[0])

    try:
        if client is None:
            paths = {}
            for key in needed:
                if not os.path.isfile(tables[key].path):
                    bar.write(f'solving table {key} (cached at {tables[key].path})')
                paths[key] = solve_table(tables[key])
            for task in todo:
                stored(task, run_chunk(task, paths.get(task.table)))
        else:
            _run_dask(client, tables, needed, todo, stored, bar)
    finally:
        bar.close()
    result = aggregate(campaign, store)
    write_results(result, output)
    if plot:
        plot_campaign(result, os.path.join(output, 'plots'))
    return result


def _run_dask(client, tables: dict, needed: list, todo: list, stored, bar) -> None:
    from dask.distributed import as_completed
    table_futures = {}
    for key in needed:
        if not os.path.isfile(tables[key].path):
            bar.write(f'solving table {key} on the cluster (cached at {tables[key].path})')
        table_futures[key] = client.submit(solve_table, tables[key], key=f'table-{key}',
                                           retries=TASK_RETRIES)
    by_key = {}
    futures = []
    for task in todo:
        future = client.submit(run_chunk, task, table_futures.get(task.table),
                               key=f'chunk-{task.key}', retries=TASK_RETRIES)
        by_key[future.key] = task
        futures.append(future)
    try:
        for future in as_completed(futures):
            stored(by_key[future.key], future.result())
            future.release()
    except BaseException:
        client.cancel(futures + list(table_futures.values()))
        raise
