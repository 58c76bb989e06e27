"""The zombie rule of :mod:`fastdds_shm`: only the files of an unlocked (dead
owner's) lock file go, never those of a live process, on fake files and on a real participant
killed by SIGKILL."""
from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import fastdds_shm
from fastdds_shm import SHM_DIR, clean_zombies, locked_by

SEGMENT = 549408    # a participant's segment size, bytes (as measured in /dev/shm)


def _make(directory: Path, name: str, size: int = 0, age_s: float = 3600.0) -> Path:
    path = directory / name
    path.write_bytes(b'\0' * size)
    old = time.time() - age_s
    os.utime(path, (old, old))
    return path


def _hold(path: Path, how: int) -> int:
    """A lock on ``path`` through a file description of its own, as another process's."""
    fd = os.open(path, os.O_RDONLY)
    fcntl.flock(fd, how | fcntl.LOCK_NB)
    return fd


def test_only_files_of_unlocked_lock_files_are_removed(tmp_path):
    zombie = [_make(tmp_path, 'fastrtps_0123456789abcdef', SEGMENT),
              _make(tmp_path, 'fastrtps_0123456789abcdef_el'),
              _make(tmp_path, 'fastrtps_port7011', 52400),
              _make(tmp_path, 'sem.fastrtps_port7011_mutex', 32),
              _make(tmp_path, 'fastrtps_port7011_el'),
              _make(tmp_path, 'fastdds_port7013', 52400),     # Fast DDS 3 names, shared lock
              _make(tmp_path, 'fastdds_port7013_sl')]
    kept = [_make(tmp_path, 'fastrtps_1111111111111111', SEGMENT),   # held exclusively
            _make(tmp_path, 'fastrtps_1111111111111111_el'),
            _make(tmp_path, 'fastrtps_port7021', 52400),            # held shared
            _make(tmp_path, 'sem.fastrtps_port7021_mutex', 32),
            _make(tmp_path, 'fastrtps_port7021_sl'),
            _make(tmp_path, 'fastrtps_2222222222222222', SEGMENT),   # lock too young
            _make(tmp_path, 'fastrtps_2222222222222222_el', age_s=1.0),
            _make(tmp_path, 'fastrtps_port7031', 52400),            # no lock file at all:
            _make(tmp_path, 'sem.fastrtps_port7031_mutex', 32),     # a writer's, maybe live
            _make(tmp_path, 'fastrtps_3333333333333333', SEGMENT),
            _make(tmp_path, 'unrelated_el')]
    held = [_hold(tmp_path / 'fastrtps_1111111111111111_el', fcntl.LOCK_EX),
            _hold(tmp_path / 'fastrtps_port7021_sl', fcntl.LOCK_SH)]
    try:
        counted = clean_zombies(tmp_path, dry_run=True)
        assert all(p.exists() for p in zombie + kept) and counted.removed == []
        report = clean_zombies(tmp_path)
    finally:
        for fd in held:
            os.close(fd)
    assert (report.zombie_segments, report.zombie_ports) == (1, 2)
    assert (report.segments_in_use, report.ports_in_use, report.too_young) == (1, 1, 1)
    assert report.freed_bytes == counted.freed_bytes == SEGMENT + 2 * 52400 + 32
    assert sorted(report.removed) == sorted(zombie)
    assert not any(p.exists() for p in zombie) and all(p.exists() for p in kept)
    assert 'zombie segments' in report.summary()


def test_a_missing_directory_is_empty(tmp_path):
    report = clean_zombies(tmp_path / 'none')
    assert report.zombie_segments == report.zombie_ports == 0 and report.removed == []


def test_the_command_counts_without_removing_on_dry_run(tmp_path, capsys):
    lock = _make(tmp_path, 'fastrtps_0123456789abcdef_el')
    assert fastdds_shm.main(['--dry-run', '--dir', str(tmp_path)]) == 0
    assert lock.exists()
    assert capsys.readouterr().out.startswith('would remove: Fast DDS shared memory: 1 zombie '
                                              'segments')
    assert fastdds_shm.main(['--dir', str(tmp_path)]) == 0
    assert not lock.exists()


_PARTICIPANT = """
import sys
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node('shm_zombie_probe')
node.create_publisher(String, 'shm_probe', 10)
print('ready', flush=True)
sys.stdin.read()
"""


def test_a_participant_killed_by_sigkill_leaves_zombies_only_it_held(ros_domain_env):
    """A real Fast DDS participant: while it lives its lock files are in use; SIGKILLed, exactly
    its files go (named by :func:`locked_by` before the kill), and a live participant's stay."""
    def start():
        proc = subprocess.Popen([sys.executable, '-c', _PARTICIPANT], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True, env=ros_domain_env)
        assert proc.stdout.readline().strip() == 'ready'
        return proc
    victim, survivor = start(), start()
    try:
        mine, theirs = locked_by(victim.pid), locked_by(survivor.pid)
        assert mine and theirs and not mine & theirs
        assert any('_port' in name for name in mine)   # its listening ports
        while_alive = clean_zombies(only=mine, min_age_s=0.0)
        assert while_alive.removed == [] and all((SHM_DIR / n).exists() for n in mine)
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=10)
        report = clean_zombies(only=mine, min_age_s=0.0)
        assert not any((SHM_DIR / name).exists() for name in mine), report.summary()
        assert report.zombie_segments >= 1 and report.zombie_ports >= 1
        assert all((SHM_DIR / name).exists() for name in theirs)
    finally:
        for proc in (victim, survivor):
            if proc.poll() is None:
                proc.stdin.close()
                proc.wait(timeout=20)
