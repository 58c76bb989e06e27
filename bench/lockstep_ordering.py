"""How often a step's odometry overtakes its observation over DDS, and whether lockstep runs
still equal their off-line twin.

Runs the demo (simulator + tracker + recorder, each its own process) ``--rounds`` times for
each of ``--durations`` and reports, per run, the tracker's ``observation_waits`` (odometry
held because its observation had not arrived: each one a run that, answered at once, would
have used the previous step's observation), ``observation_wait_timeouts``,
``observations_late`` and the first command that differs from
:func:`sdc_guidance.sim.tracking_twin.twin_of_demo`.  Fails if any run differs from its twin
or any lockstep step timed out.

    python bench/lockstep_ordering.py --rounds 8 --durations 100 20 20
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile

from tqdm import tqdm

from _report import finish, host
from sdc_guidance.bag.reader import read_messages
from sdc_guidance.app.demo import run_demo
from sdc_guidance.sim.tracking_twin import twin_of_demo

COUNTS = ('observation_waits', 'observation_wait_timeouts', 'observations_late',
          'lockstep_timeouts')


def first_difference(summary: dict):
    """Index of the first recorded command that differs from the twin's, or None."""
    twin = twin_of_demo(summary).turn_rate.tolist()
    recorded = [m.twist.angular.z for _, _, m in read_messages(summary['bag'], ['/cmd_vel'])]
    if len(recorded) != len(twin):
        return min(len(recorded), len(twin))
    return next((k for k, (a, b) in enumerate(zip(recorded, twin)) if a != b), None)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rounds', type=int, default=4)
    parser.add_argument('--durations', type=float, nargs='+', default=[100.0, 20.0, 20.0],
                        help='simulated seconds of each run in a round')
    parser.add_argument('--domain-id', type=int, default=1 + os.getpid() % 100)
    parser.add_argument('--json', default='bench/results/lockstep_ordering.json')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    runs, root = [], tempfile.mkdtemp(prefix='lockstep_ordering')
    plan = [(i, d) for i in range(args.rounds) for d in args.durations]
    for k, (i, duration) in enumerate(tqdm(plan, desc='demo runs', unit='run')):
        summary = run_demo(os.path.join(root, str(k)), duration=duration,
                           domain_id=args.domain_id)
        runs.append({'round': i, 'duration_s': duration,
                     'steps': summary['commands_published'],
                     **{c: summary[c] for c in COUNTS},
                     'first_difference_from_twin': first_difference(summary)})
        tqdm.write(str(runs[-1]))
    steps = sum(r['steps'] for r in runs)
    waits = sum(r['observation_waits'] for r in runs)
    record = {'host': host(), 'runs': runs, 'total_steps': steps,
              'runs_with_a_wait': sum(r['observation_waits'] > 0 for r in runs),
              'observation_waits': waits, 'waits_per_step': waits / steps}
    print(f"{len(runs)} runs, {steps} steps: {waits} odometry messages overtook their "
          f"observation ({record['runs_with_a_wait']} runs); every run equal to its twin: "
          f"{all(r['first_difference_from_twin'] is None for r in runs)}")
    failures = [f"run {k} differs from its twin at command {r['first_difference_from_twin']}"
                for k, r in enumerate(runs) if r['first_difference_from_twin'] is not None]
    failures += [f'run {k}: {r["lockstep_timeouts"]} lockstep timeouts'
                 for k, r in enumerate(runs) if r['lockstep_timeouts']]
    return finish(record, failures, args.json)


if __name__ == '__main__':
    sys.exit(main())
