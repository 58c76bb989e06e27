"""A short (1.5 s), looser bench/tracker_flood.py: under a 1-kHz odometry flood the shipped tracker
answers recent odometry, far sooner than the old 200-deep reliable queue, with flat memory.
The 10-s run and its 50-ms p99 budget are the bench's (numbers in docs/robot.md)."""
import importlib.util
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / 'bench' / 'tracker_flood.py'


def test_flood_is_answered_recently_and_memory_stays_flat(tmp_path, ros_domain_env):
    spec = importlib.util.spec_from_file_location('tracker_flood', BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    new = bench.flood('newest', 1.5, 1000.0, ros_domain_env, str(tmp_path), 'flood_newest')
    old = bench.flood('queue', 1.5, 1000.0, ros_domain_env, str(tmp_path), 'flood_queue')
    assert new['answered'] > 0.1 and old['answered'] > 0.0
    # loose: the bench measures <= 50 ms over 10 s; this machine is shared while tests run
    assert new['p99_ms'] <= 150.0, new
    assert new['p99_ms'] < 0.5 * old['p99_ms'], (new, old)
    assert new['rss_end_mb'] - new['rss_start_mb'] < 20.0, new
