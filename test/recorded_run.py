"""One short recorded demo run shared by the replay, rerun, analyze and interop tests.

Made once per session (the demo's processes take a few seconds), on the session's ROS
domain.  The observation alternates (4 s seen, 2 s unseen), so the bag also exercises the
observation-loss metrics: over 12 s the target is unseen for t in [4, 6) and [10, 12).
"""
from __future__ import annotations

from pathlib import Path

from sdc_guidance.app.demo import run_demo

DURATION_S = 12.0
SEEN_S, UNSEEN_S = 4.0, 2.0
SIMULATOR = {'observation': 'alternating', 'seen_duration': SEEN_S,
             'unseen_duration': UNSEEN_S, 'seed': 5}

_RUNS: dict[str, tuple[Path, dict]] = {}


def recorded_run(tmp_path_factory) -> tuple[Path, dict]:
    """``(run directory, summary)`` of the shared run, recording it on first use."""
    if 'run' not in _RUNS:
        root = tmp_path_factory.mktemp('recorded_run')
        summary = run_demo(str(root), duration=DURATION_S, simulator_overrides=SIMULATOR)
        _RUNS['run'] = (root / 'latest').resolve(), summary
    return _RUNS['run']
