"""A short (1.5 s), looser bench/tracker_flood.py: under a 1-kHz odometry flood the shipped tracker
answers recent odometry with flat memory.

The comparison against the old 200-deep reliable queue is the bench's alone: that queue falls
behind only when the machine cannot keep up with the flood, so on a quiet machine both answer
within milliseconds and a ratio between them says nothing (CI measured old p99 4.5 ms, new 6.6 ms).
The 10-s run, its 50-ms p99 budget and the baseline ratio are in docs/robot.md."""
import importlib.util
from pathlib import Path

import pytest

pytestmark = pytest.mark.timing   # pytest.ini: a session of their own, one at a time

BENCH = Path(__file__).resolve().parents[1] / 'bench' / 'tracker_flood.py'


def test_flood_is_answered_recently_and_memory_stays_flat(tmp_path, ros_domain_env):
    spec = importlib.util.spec_from_file_location('tracker_flood', BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    new = bench.flood('newest', 1.5, 1000.0, ros_domain_env, str(tmp_path), 'flood_newest')
    assert new['answered'] > 0.1, new
    # loose: the bench measures <= 50 ms over 10 s; this machine is shared while tests run
    assert new['p99_ms'] <= 150.0, new
    assert new['rss_end_mb'] - new['rss_start_mb'] < 20.0, new
