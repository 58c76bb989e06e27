"""Source lines that exist to make multi-process Fast DDS runs complete and deterministic:
at a baseline commit and now, and their ratio (issue 23, item 6).

What counts is listed below, unit by unit: whole modules whose one job that is (waits for
discovery and matching, start gates, ready signals, shared-memory cleaning, the free-domain
search and its run watch, the stop path that read ``/proc`` before ``os._exit``) and the
named functions and constants that do it inside other modules (wall-time holds for a
partner message, re-publishing unanswered steps, acknowledgement waits, the recorder's own
stop deadline, the recorded-run overrides).  A unit's lines are its whole extent in the file
(docstring and comments included), found with :mod:`ast`; lines inside a function that does
something else are not counted at either commit, so both figures are lower bounds of the
same kind.  Only package source is counted (``sdc_guidance/``, ``launch/``, ``config/``,
``bench/``), not tests.

    python bench/dds_timing_lines.py [--baseline 33971f6] [--json out.json]
"""
from __future__ import annotations

import argparse
import ast
import subprocess
import sys
from typing import Optional

from _report import finish, host

#: (path, unit): unit None = the whole file; 'f' a function or class anywhere in the file
#: (methods as 'Class.method'); 'NAME' a module-level assignment.
BASELINE = [
    ('sdc_guidance/nodes/runner.py', None),
    ('sdc_guidance/app/fastdds_shm.py', None),
    ('sdc_guidance/app/domain.py', None),
    ('sdc_guidance/nodes/start_gate.py', None),
    ('sdc_guidance/nodes/ready.py', None),
    ('bench/lockstep_ordering.py', None),
    ('sdc_guidance/nodes/recorder.py', 'Recorder._all_listed_matched'),
    ('sdc_guidance/nodes/recorder.py', 'Recorder._signal_ready'),
    ('sdc_guidance/nodes/recorder.py', 'Recorder.drain'),
    ('sdc_guidance/nodes/recorder.py', '_install_stop_handlers'),
    ('sdc_guidance/nodes/recorder.py', 'CLOSED_EXIT_DEADLINE_S'),
    ('sdc_guidance/nodes/tracker.py', 'TrackerNode.on_wait_timer'),
    ('sdc_guidance/nodes/formation_agent.py', 'FormationAgentNode.on_wait_timer'),
    ('sdc_guidance/nodes/replay.py', 'ReplayNode._wait_answer'),
    ('sdc_guidance/app/launcher.py', 'check_started'),
    ('sdc_guidance/app/launcher.py', 'wait_for_file'),
    ('sdc_guidance/app/launcher.py', 'bag_message_counts'),
    ('sdc_guidance/app/launcher.py', 'finish_recorded_run'),
    ('sdc_guidance/app/launcher.py', 'REPAIR_WAIT_S'),
    ('sdc_guidance/contract.py', 'RECORDED_RUN_SIMULATOR'),
    ('sdc_guidance/contract.py', 'RECORDED_RUN_TRACKER'),
    ('sdc_guidance/contract.py', 'RECORDED_FORMATION_AGENT'),
    ('sdc_guidance/contract.py', 'recorded_formation_simulator'),
]
#: The same job now: what multi-process lockstep runs still need, and what the composed
#: run checks instead of waiting.
NOW = [
    ('sdc_guidance/nodes/start_gate.py', None),
    ('sdc_guidance/nodes/ready.py', None),
    ('sdc_guidance/launch_environment.py', None),
    ('config/fastdds_lockstep.xml', None),
    ('sdc_guidance/nodes/process.py', 'wait_for_acknowledgements'),
    ('sdc_guidance/nodes/process.py', '_end_process'),
    ('sdc_guidance/nodes/process.py', '_threads_named'),
    ('sdc_guidance/nodes/process.py', '_watchdog_asleep'),
    ('sdc_guidance/nodes/process.py', '_in_shared_memory'),
    ('sdc_guidance/nodes/composition.py', 'check_matched'),
    ('sdc_guidance/nodes/composition.py', '_Progress.sample'),
    ('sdc_guidance/app/composed_run.py', 'run_environment'),
    ('sdc_guidance/app/domain.py', None),
    ('sdc_guidance/app/launcher.py', 'lockstep_environment'),
    ('sdc_guidance/nodes/recorder.py', 'Recorder._all_listed_matched'),
    ('sdc_guidance/nodes/recorder.py', 'Recorder._signal_ready'),
    ('sdc_guidance/nodes/recorder.py', 'Recorder.drain'),
    ('sdc_guidance/contract.py', 'RECORDED_RUN_SIMULATOR'),
    ('sdc_guidance/contract.py', 'RECORDED_RUN_TRACKER'),
    ('sdc_guidance/contract.py', 'RECORDED_FORMATION_AGENT'),
    ('sdc_guidance/contract.py', 'recorded_formation_simulator'),
]


def _text(commit: Optional[str], path: str) -> Optional[str]:
    if commit is None:
        try:
            with open(path, encoding='utf-8') as f:
                return f.read()
        except OSError:
            return None
    done = subprocess.run(['git', 'show', f'{commit}:{path}'], capture_output=True, text=True)
    return done.stdout if done.returncode == 0 else None


def _extent(source: str, unit: str) -> int:
    """Lines of the function, class or module-level assignment ``unit`` in ``source``."""
    tree = ast.parse(source)
    *outer, name = unit.split('.')
    scope = tree.body
    for part in outer:
        scope = next(n.body for n in scope if isinstance(n, ast.ClassDef) and n.name == part)
    for node in scope:
        names = [node.name] if isinstance(node, (ast.FunctionDef, ast.ClassDef)) else \
            [t.id for t in getattr(node, 'targets', [getattr(node, 'target', None)])
             if isinstance(t, ast.Name)]
        if name in names:
            start = min([node.lineno] + [d.lineno for d in
                                         getattr(node, 'decorator_list', [])])
            return node.end_lineno - start + 1
    raise LookupError(unit)


def count(commit: Optional[str], units) -> tuple[int, list]:
    """Total lines of ``units`` at ``commit`` (None: the working tree) and one row per unit."""
    total, rows = 0, []
    for path, unit in units:
        source = _text(commit, path)
        if source is None:
            rows.append((path, unit, None))
            continue
        lines = len(source.splitlines()) if unit is None else _extent(source, unit)
        rows.append((path, unit, lines))
        total += lines
    return total, rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--baseline', default='33971f6', help='commit to compare with')
    parser.add_argument('--json', help='write the figures here')
    args = parser.parse_args(argv)
    before, rows_before = count(args.baseline, BASELINE)
    after, rows_after = count(None, NOW)
    for title, rows in ((f'at {args.baseline}', rows_before), ('now', rows_after)):
        print(title)
        for path, unit, lines in rows:
            print(f'  {lines if lines is not None else "absent":>6}  {path}'
                  + (f':{unit}' if unit else ''))
    ratio = after / before
    print(f'DDS-timing lines: {before} at {args.baseline}, {after} now: {ratio:.2f} of the '
          'baseline')
    record = {'baseline': args.baseline, 'lines_before': before, 'lines_now': after,
              'ratio': ratio, 'host': host()}
    return finish(record, [] if ratio <= 0.5 else [f'ratio {ratio:.2f} > 0.5'], args.json)


if __name__ == '__main__':
    sys.exit(main())
