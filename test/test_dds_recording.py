"""Recorded demo runs hold every message their nodes published, first to last, and a run
whose process is killed is repaired, summarised as far as it went, said and failed.

The default suite runs two short runs; the 20-run form of issue 16 is marked slow; the
100 + 10 demo repetition is bench/demo_repetition.py.
"""
from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader

from sdc_guidance.bag.reader import read_messages
from sdc_guidance.bag.repair import bag_needs_repair
from sdc_guidance.app.demo import run_demo
from sdc_guidance.app.composed_run import COMPOSITION
from sdc_guidance.errors import RunFailedError
from test_bag import assert_only_rosbag2_files

STEP_S = 0.05  # RECORDED_RUN_SIMULATOR's step (config/simulator.yaml)


def _stamps_ns(bag: str, topic: str) -> list[int]:
    return [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
            for _, _, m in read_messages(bag, [topic])]


def _check_complete_run(summary: dict, duration: float) -> None:
    bag = summary['bag']
    steps = int(round(duration / STEP_S))
    every_step = [round(k * STEP_S * 1e9) for k in range(steps + 1)]
    # first to last: the stamps of all steps, none missing at either end, none twice
    for topic in ('/odom', '/cmd_vel', '/target/ground_truth'):
        got = _stamps_ns(bag, topic)
        assert [round(t / 1e6) for t in got] == [round(t / 1e6) for t in every_step], topic
    assert summary['commands_published'] == summary['commands_recorded'] == steps + 1
    assert_only_rosbag2_files(Path(bag))
    log = (Path(bag).parent / 'logs' / 'run.log').read_text()
    assert 'recorder matched every publisher' in log


def _runs(tmp_path: Path, count: int, duration: float) -> None:
    for k in range(count):
        summary = run_demo(str(tmp_path / f'run{k}'), duration=duration)
        _check_complete_run(summary, duration)


def test_short_recorded_runs_hold_every_published_message(tmp_path):
    _runs(tmp_path, 2, 2.0)


@pytest.mark.slow
def test_twenty_recorded_runs_hold_every_published_message(tmp_path):
    _runs(tmp_path, 20, 2.0)


def _composition_pid(run_dir: Path) -> int | None:
    """The pid of the composed run whose members file is in ``run_dir``."""
    members = str(run_dir / 'params' / 'members.yaml').encode()
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/cmdline', 'rb') as f:
                argv = f.read().split(b'\0')
        except OSError:
            continue
        if COMPOSITION.encode() in argv and members in argv:
            return int(entry)
    return None


def _recorded_odometry(bag: Path) -> int:
    """Odometry messages in the flushed part of a bag being written."""
    try:
        return sum(1 for _ in read_messages(str(bag), ['/odom']))
    except Exception:     # noqa: BLE001 - a file being written: try again later
        return 0


def test_a_killed_run_is_repaired_summarised_said_and_failed(tmp_path, capsys):
    """SIGKILL of the run's process at about t = 2 s of a 20-s run: the runner repairs the
    bag (it loses at most the recorder's flush interval), writes summary.json ('incomplete',
    what was lost in one line, the statistics of what was recorded) and summary.png, and
    fails with that line."""
    root = tmp_path / 'runs'
    result: dict = {}

    def run() -> None:
        try:
            result['summary'] = run_demo(str(root), duration=20.0)
        except BaseException as err:  # noqa: BLE001 - handed to the test thread
            result['error'] = err

    thread = threading.Thread(target=run)
    thread.start()
    deadline = time.monotonic() + 120.0
    killed = False
    while thread.is_alive() and time.monotonic() < deadline and not killed:
        for bag in root.glob('*/bag'):
            if _recorded_odometry(bag) >= 40:
                pid = _composition_pid(bag.parent)
                if pid is not None:
                    os.kill(pid, signal.SIGKILL)
                    killed = True
        time.sleep(0.05)
    thread.join(timeout=180)
    assert killed, result
    assert isinstance(result.get('error'), RunFailedError), result
    message = str(result['error'])
    assert 'the run ended with exit code -9' in message
    assert 'summary.json and summary.png of what was recorded' in message
    assert 'repaired bag' in capsys.readouterr().err
    (bag,) = root.glob('*/bag')
    assert not bag_needs_repair(bag)
    ours = sum(1 for _ in read_messages(bag))
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == ours >= 40
    summary = json.loads((bag.parent / 'summary.json').read_text())
    assert summary['status'] == 'incomplete' and summary['lost'] in message
    assert 40 <= summary['samples'] < 401 and summary['mean_distance'] > 0
    assert (bag.parent / 'summary.png').stat().st_size > 0
    assert not (root / 'latest').exists()


def test_cli_demo_failed_run_is_one_line_and_exit_1(monkeypatch, capsys):
    import sdc_guidance.app.scenario_run
    from sdc_guidance.app.cli import main

    def failing(*args, **kwargs):
        raise RunFailedError('the bag misses published messages (/cmd_vel: 398 of 401)')

    monkeypatch.setattr(sdc_guidance.app.scenario_run, 'run_scenario', failing)
    assert main(['demo', '--duration', '1']) == 1
    err = capsys.readouterr().err
    assert err == 'error: run failed: the bag misses published messages (/cmd_vel: 398 of ' \
                  '401)\n'
