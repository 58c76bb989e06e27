#!/usr/bin/env python3
"""Scaling of a campaign: the same tracking campaign inline, on 1 and on 2 Dask workers.

One grid point, the shipped tracking table, ``--runs`` (64000) runs of ``--duration`` (200) s
in chunks of ``--chunk-runs`` (400), run three ways into fresh folders (the table is shipped,
so no solve is timed):

1. inline, in this process, no cluster (the baseline);
2. on an embedded LocalCluster of 1 worker process (one thread);
3. on a LocalCluster of 2 worker processes.

The cluster's start-up (processes, imports on the workers) is timed separately: it is paid
once per campaign, not per chunk.  On a shared machine one measurement varies by +-30 %
(another job takes the core), so the three are interleaved ``--repeat`` (3) times and each
figure is the best of its repetitions -- the time the work needs when it gets its core.
Each timing covers the whole campaign but its plots (a fixed, serial ~0.5 s of matplotlib in
the client, the same for every engine): expansion, table lookup, every chunk, storing them,
and the aggregate.  The three aggregates must be equal bit for bit.  Printed: wall time, runs/s in
total and per
worker, the 2-worker speed-up over 1 worker (target >= 1.7x), the 1-worker time against
inline (target within 10 %), and the per-task overhead two ways: (T_1 worker - T_inline) /
chunks, and the round trip of empty tasks on the same cluster (the scheduler's own cost).
From those it projects, on paper, the throughput at 100 workers and the smallest chunk that
keeps the scheduler below 5 % of the time (see docs/campaigns.md).

The machine's load average is printed beside the figures: on 2 cores shared with other jobs
the 2-worker figure measures the share of the second core this process got.

Usage::

    python bench/campaign_scaling.py [--runs 8000] [--chunk-runs 200] [--duration 100]
                                     [--json out.json]
"""
from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from _report import finish, host  # noqa: E402

from sdc_guidance.app.campaign.config import parse_campaign  # noqa: E402
from sdc_guidance.app.campaign.engine import cluster_client, run_campaign  # noqa: E402

TARGET_SPEEDUP = 1.7
TARGET_OVERHEAD = 0.10
EMPTY_TASKS = 200
#: Workers and scheduler share in the projection.
PROJECTED_WORKERS = 100
SCHEDULER_SHARE = 0.05


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=64000,
                        help='tracking runs (>= 2000; the compiled kernel does 2000 in about '
                        '1 s, too little work to time an engine by: 8000 runs, 4 s, varied '
                        'by 10 %% between repetitions on a quiet machine)')
    parser.add_argument('--chunk-runs', type=int, default=400,
                        help='runs per chunk (400: 0.2 s of work, against 3 ms of scheduler '
                        'round trip and about 20 ms of CPU per task)')
    parser.add_argument('--duration', type=float, default=200.0, help='simulated s per run')
    parser.add_argument('--repeat', type=int, default=3, help='interleaved repetitions (best)')
    parser.add_argument('--json', metavar='PATH')
    return parser.parse_args(argv)


def _noop(i: int) -> int:
    return i


def _cpu_seconds(client) -> float:
    """CPU time used so far by this process and by every worker process, s."""
    workers = client.run(time.process_time).values() if client is not None else ()
    return time.process_time() + sum(workers)


def _timed(campaign, folder: str, client) -> tuple[float, float, bytes]:
    """Wall time, CPU time (this process + workers) and the aggregate of one campaign."""
    shutil.rmtree(folder, ignore_errors=True)
    cpu = _cpu_seconds(client)
    start = time.perf_counter()
    run_campaign(campaign, folder, client, progress=False, log=lambda message: None,
                 plot=False)
    elapsed = time.perf_counter() - start
    cpu = _cpu_seconds(client) - cpu
    with open(os.path.join(folder, 'results.json'), 'rb') as f:
        return elapsed, cpu, f.read()


def _empty_task_round_trip(client) -> float:
    """Seconds per empty task through the scheduler (submitted together, as a campaign's)."""
    from dask.distributed import wait
    start = time.perf_counter()
    futures = [client.submit(_noop, i, pure=False) for i in range(EMPTY_TASKS)]
    wait(futures)
    return (time.perf_counter() - start) / EMPTY_TASKS


def main(argv=None) -> int:
    args = parse_args(argv)
    root = tempfile.mkdtemp(prefix='campaign_scaling_')
    campaign = parse_campaign({'scenario': 'tracking', 'laws': ['shipped'], 'runs': args.runs,
                               'chunk_runs': args.chunk_runs, 'duration': args.duration,
                               'seed': 1, 'table_cache': os.path.join(root, 'tables')})
    chunks = campaign.n_chunks
    steps = int(round(args.duration / 0.05)) + 1
    print(f'campaign: {args.runs} tracking runs x {args.duration:g} s in {chunks} chunks of '
          f'{args.chunk_runs}; load average before: {os.getloadavg()[0]:.2f}')
    record = {'host': host(), 'runs': args.runs, 'chunk_runs': args.chunk_runs,
              'duration_s': args.duration, 'chunks': chunks}
    inline, timings, startup, round_trip, load = [], {1: [], 2: []}, {}, {}, []
    cpu = {0: [], 1: [], 2: []}
    reference, same = None, True
    with contextlib.ExitStack() as stack:
        clients = {}
        for workers in (1, 2):
            start = time.perf_counter()
            clients[workers] = stack.enter_context(cluster_client(workers=workers,
                                                                  log=lambda message: None))
            startup[workers] = time.perf_counter() - start
        for rep in range(args.repeat):
            elapsed, used, result = _timed(campaign, os.path.join(root, 'inline'), None)
            inline.append(elapsed)
            cpu[0].append(used)
            reference = reference or result
            same &= result == reference
            for workers in (1, 2):
                elapsed, used, result = _timed(campaign, os.path.join(root, f'workers{workers}'),
                                               clients[workers])
                timings[workers].append(elapsed)
                cpu[workers].append(used)
                same &= result == reference
            load.append(os.getloadavg()[0])
            print(f'repetition {rep + 1}: inline {inline[-1]:.2f} s, 1 worker '
                  f'{timings[1][-1]:.2f} s, 2 workers {timings[2][-1]:.2f} s; load average '
                  f'{load[-1]:.2f}')
        for workers in (1, 2):
            round_trip[workers] = _empty_task_round_trip(clients[workers])
    inline_s = min(inline)
    print(f'inline:    {inline_s:7.2f} s  {args.runs / inline_s:7.1f} runs/s  '
          f'({args.runs * steps / inline_s / 1e6:.2f} M run-steps/s)  (best of {args.repeat})')
    all_timings, timings = timings, {w: min(t) for w, t in timings.items()}
    for workers in (1, 2):
        elapsed = timings[workers]
        print(f'{workers} worker{"s" if workers > 1 else " "}: {elapsed:7.2f} s  '
              f'{args.runs / elapsed:7.1f} runs/s, {args.runs / elapsed / workers:7.1f} runs/s '
              f'per worker (cluster start-up {startup[workers]:.1f} s, not counted; empty-task '
              f'round trip {round_trip[workers] * 1e3:.2f} ms)')
    best_cpu = {k: min(v) for k, v in cpu.items()}
    cpu_per_task = (best_cpu[1] - best_cpu[0]) / chunks
    print(f'CPU time (this process + workers, best): inline {best_cpu[0]:.2f} s, 1 worker '
          f'{best_cpu[1]:.2f} s, 2 workers {best_cpu[2]:.2f} s; CPU overhead per task '
          f'{cpu_per_task * 1e3:.1f} ms ({best_cpu[1] / best_cpu[0] - 1:+.1%} for 1 worker): '
          'what the cluster costs in work, independent of how the load shares the cores')
    speedup = timings[1] / timings[2]
    overhead = timings[1] / inline_s - 1.0
    per_task = (timings[1] - inline_s) / chunks
    per_worker_rate = args.runs / timings[1]
    chunk_s = timings[1] / chunks
    print(f'2 workers vs 1: {speedup:.2f}x (target >= {TARGET_SPEEDUP}x); the CPU times allow '
          f'{2 * best_cpu[1] / best_cpu[2]:.2f}x on two free cores (2 x CPU_1 / CPU_2)')
    print(f'1 worker vs inline: {overhead:+.1%} (target within {TARGET_OVERHEAD:.0%})')
    print(f'per-task overhead: {per_task * 1e3:.1f} ms from (T_1 - T_inline) / {chunks} '
          f'chunks; scheduler round trip of an empty task {round_trip[1] * 1e3:.2f} ms')
    # projection: 100 workers each as fast as the 1-worker run, limited by the scheduler's
    # serial cost per task c: its busy share is workers * c / chunk time
    c = round_trip[1]
    min_chunk_s = PROJECTED_WORKERS * c / SCHEDULER_SHARE
    min_chunk_runs = min_chunk_s * per_worker_rate
    projected = PROJECTED_WORKERS * per_worker_rate / (1.0 + max(per_task, 0.0) / chunk_s)
    print(f'projection at {PROJECTED_WORKERS} workers: {projected:.0f} runs/s '
          f'({PROJECTED_WORKERS} x {per_worker_rate:.1f} runs/s, less the per-task overhead '
          f'at chunks of {chunk_s:.2f} s); scheduler below {SCHEDULER_SHARE:.0%} for chunks '
          f'of >= {min_chunk_s:.1f} s, i.e. >= {min_chunk_runs:.0f} runs of {args.duration:g} s')
    print(f'aggregates inline / 1 worker / 2 workers bit-identical: {same}')
    record.update(cpu_s=cpu, cpu_bound_speedup=2 * best_cpu[1] / best_cpu[2],
                  cpu_overhead_per_task_s=cpu_per_task, inline_s=inline_s, workers_s=timings,
                  inline_all_s=inline, workers_all_s=all_timings, startup_s=startup,
                  load_average=load, speedup_2_over_1=speedup,
                  overhead_1_vs_inline=overhead, per_task_overhead_s=per_task,
                  empty_task_round_trip_s=round_trip, runs_per_s_per_worker={
                      w: args.runs / t / w for w, t in timings.items()},
                  projected_runs_per_s_100_workers=projected,
                  min_chunk_s_scheduler_5pct=min_chunk_s,
                  min_chunk_runs_scheduler_5pct=min_chunk_runs, bit_identical=same)
    failures = []
    if not same:
        failures.append('aggregates differ between inline and cluster runs')
    if speedup < TARGET_SPEEDUP:
        failures.append(f'2 workers only {speedup:.2f}x faster than 1')
    if overhead > TARGET_OVERHEAD:
        failures.append(f'1 worker {overhead:.1%} slower than inline')
    return finish(record, failures, args.json)


if __name__ == '__main__':
    sys.exit(main())
