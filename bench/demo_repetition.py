"""The main job, repeated: ``--short`` demos of ``--short-duration`` simulated seconds and
``--default`` demos of the default 200 s, one after the other in one folder, as a user runs
them (``sdc-guidance demo``, each its own process), optionally beside a CPU hog.

Counts the runs that fail (any exit code but 0: a bag that misses messages, a timeout, a
node that refused to start), and checks every completed run against its off-line twin
(:func:`sdc_guidance.sim.tracking_twin.twin_of_demo`): every recorded command equal, bit
for bit.  Prints the figures (wall seconds per run, min / median / max) and writes them to
``--json``.  Fails if any run failed or differs from its twin.

    python bench/demo_repetition.py --short 100 --default 10
    python bench/demo_repetition.py --short 100 --default 10 --hog   # one core kept busy
"""
from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import statistics
import subprocess
import sys
import tempfile
import time

from tqdm import tqdm

from _report import finish, host
from sdc_guidance.bag.reader import read_messages
from sdc_guidance.sim.tracking_twin import twin_of_demo


def first_difference(summary: dict):
    """Index of the first recorded command that differs from the twin's, or None."""
    twin = twin_of_demo(summary).turn_rate.tolist()
    recorded = [m.twist.angular.z for _, _, m in read_messages(summary['bag'], ['/cmd_vel'])]
    if len(recorded) != len(twin):
        return min(len(recorded), len(twin))
    return next((k for k, (a, b) in enumerate(zip(recorded, twin)) if a != b), None)


def _hog() -> None:
    while True:
        pass


def run_once(root: str, duration: float | None) -> dict:
    """One ``sdc-guidance demo`` in ``root``; its exit code, wall time and twin check."""
    cmd = [sys.executable, '-m', 'sdc_guidance.app.cli', 'demo', '--output', root]
    if duration is not None:
        cmd += ['--duration', f'{duration:g}']
    started = time.monotonic()
    done = subprocess.run(cmd, capture_output=True, text=True)
    run = {'duration_s': duration or 200.0, 'exit_code': done.returncode,
           'wall_s': time.monotonic() - started, 'load_1min': os.getloadavg()[0]}
    if done.returncode != 0:
        run['error'] = (done.stderr.strip().splitlines() or [''])[-1]
        return run
    with open(os.path.join(root, 'latest', 'summary.json')) as f:
        summary = json.load(f)
    run['first_difference_from_twin'] = first_difference(summary)
    run['lockstep_timeouts'] = summary['lockstep_timeouts']
    return run


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--short', type=int, default=100, help='short demos')
    parser.add_argument('--short-duration', type=float, default=20.0, help='their sim s')
    parser.add_argument('--default', type=int, default=10, help='default (200-s) demos')
    parser.add_argument('--hog', action='store_true', help='keep one core busy meanwhile')
    parser.add_argument('--json', default='bench/results/demo_repetition.json')
    args = parser.parse_args(argv)

    hog = multiprocessing.Process(target=_hog, daemon=True) if args.hog else None
    if hog is not None:
        hog.start()
    root = tempfile.mkdtemp(prefix='demo_repetition')
    plan = [args.short_duration] * args.short + [None] * args.default
    runs = []
    try:
        for duration in tqdm(plan, desc='demo runs', unit='run'):
            runs.append(run_once(root, duration))
            if runs[-1]['exit_code'] != 0 or runs[-1]['first_difference_from_twin'] is not None:
                tqdm.write(str(runs[-1]))
    finally:
        if hog is not None:
            hog.terminate()
    record = {'host': host(), 'hog': args.hog, 'runs': runs}
    failures = [f"run {k} ({r['duration_s']:g} s): exit {r['exit_code']}: {r.get('error')}"
                for k, r in enumerate(runs) if r['exit_code'] != 0]
    failures += [f"run {k} differs from its twin at command {r['first_difference_from_twin']}"
                 for k, r in enumerate(runs) if r.get('first_difference_from_twin') is not None]
    for duration in sorted({r['duration_s'] for r in runs}):
        walls = [r['wall_s'] for r in runs if r['duration_s'] == duration]
        record[f'wall_s_{duration:g}'] = {'runs': len(walls), 'min': min(walls),
                                          'median': statistics.median(walls),
                                          'max': max(walls)}
        print(f'{len(walls)} demos of {duration:g} sim s: wall s min {min(walls):.1f}, '
              f'median {statistics.median(walls):.1f}, max {max(walls):.1f}')
    loads = [r['load_1min'] for r in runs]
    record['load_1min'] = {'min': min(loads), 'max': max(loads)}
    print(f'{len(runs)} runs{" beside a CPU hog" if args.hog else ""}, load average '
          f'{min(loads):.1f}-{max(loads):.1f}: '
          f'{sum(r["exit_code"] != 0 for r in runs)} failed, '
          f'{sum(r.get("first_difference_from_twin") is not None for r in runs)} differ '
          'from their twin')
    return finish(record, failures, args.json)


if __name__ == '__main__':
    sys.exit(main())
