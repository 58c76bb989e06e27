"""Recorded demo runs hold every message their nodes published, first to last, and a run
whose recorder dies is repaired, said and failed.

The default suite runs two short runs; the 20-run form of issue 16 is marked slow.
"""
from __future__ import annotations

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
from sdc_guidance.app.fastdds_shm import clean_zombies, locked_by
from sdc_guidance.app.launcher import RunFailedError, bag_message_counts, node_of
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
    # the bag holds rosbag2's files only; the readiness handshake is gone with the recorder
    assert_only_rosbag2_files(Path(bag))
    assert not (Path(bag).parent / 'logs' / 'recorder.ready').exists()
    log = (Path(bag).parent / 'logs' / 'recorder.log').read_text()
    # the fix of the 398-of-401 race: cmd_vel is transient-local before the run may start
    assert log.index('/cmd_vel [geometry_msgs/msg/TwistStamped] (reliable, transient_local)') \
        < log.index('recorder matched every publisher')


def _runs(tmp_path: Path, count: int, duration: float) -> None:
    domain = int(os.environ['ROS_DOMAIN_ID'])
    for k in range(count):
        summary = run_demo(str(tmp_path / f'run{k}'), duration=duration, domain_id=domain)
        _check_complete_run(summary, duration)


def test_short_recorded_runs_hold_every_published_message(tmp_path):
    _runs(tmp_path, 2, 2.0)


@pytest.mark.slow
def test_twenty_recorded_runs_hold_every_published_message(tmp_path):
    _runs(tmp_path, 20, 2.0)


def _recorder_pid(bag: str) -> int | None:
    """The pid of the recorder process writing ``bag`` (its command line names the
    parameter file of the run folder, which names the bag)."""
    params = os.path.join(os.path.dirname(bag), 'params', 'recorder.yaml').encode()
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/cmdline', 'rb') as f:
                argv = f.read().split(b'\0')
        except OSError:
            continue
        if node_of([a.decode(errors='replace') for a in argv]) == 'recorder' \
                and params in argv:
            return int(entry)
    return None


def test_demo_repairs_the_bag_of_a_killed_recorder_and_fails(tmp_path, capsys):
    root = tmp_path / 'runs'
    result: dict = {}

    def run() -> None:
        try:
            result['summary'] = run_demo(str(root), duration=20.0,
                                         domain_id=int(os.environ['ROS_DOMAIN_ID']))
        except BaseException as err:  # noqa: BLE001 - handed to the test thread
            result['error'] = err

    thread = threading.Thread(target=run)
    thread.start()
    deadline = time.monotonic() + 120.0
    killed = False
    while thread.is_alive() and time.monotonic() < deadline and not killed:
        for bag in root.glob('*/bag'):
            if bag_message_counts(str(bag)).get('/odom', 0) >= 40:
                pid = _recorder_pid(str(bag))
                if pid is not None:
                    # its shared-memory files, removed once it has gone (not our child)
                    held = locked_by(pid)
                    os.kill(pid, signal.SIGKILL)
                    killed = True
        time.sleep(0.05)
    thread.join(timeout=180)
    assert killed, result
    clean_zombies(only=held, min_age_s=0.0)
    assert isinstance(result.get('error'), RunFailedError), result
    assert 'recorder exited with code -9' in str(result['error'])
    out = capsys.readouterr().out
    assert 'the recorder did not close the bag' in out and 'repaired bag' in out
    (bag,) = root.glob('*/bag')
    assert not bag_needs_repair(bag)
    ours = sum(1 for _ in read_messages(bag))
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == ours >= 40


def test_cli_demo_failed_run_is_one_line_and_exit_1(monkeypatch, capsys):
    import sdc_guidance.app.runner
    from sdc_guidance.app.cli import main

    def failing(*args, **kwargs):
        raise RunFailedError('the bag misses published messages (/cmd_vel: 398 of 401)')

    monkeypatch.setattr(sdc_guidance.app.runner, 'run_scenario', failing)
    assert main(['demo', '--duration', '1']) == 1
    err = capsys.readouterr().err
    assert err == 'error: run failed: the bag misses published messages (/cmd_vel: 398 of ' \
                  '401)\n'
