"""Test support: remove the shared-memory files that dead Fast DDS processes left in ``/dev/shm``.

The test session's nodes discover each other on localhost, where rmw_fastrtps uses the
shared-memory transport whatever ``FASTDDS_BUILTIN_TRANSPORTS`` says, and some tests SIGKILL
participants on purpose; the session cleans up after them (conftest, ``ros_helpers.
sigkill_participant``).  On a machine of your own, Fast DDS's ``fastdds shm clean`` does the
same (docs/robot.md); the package's own runs use no shared memory (docs/shutdown.md).

Fast DDS (rmw_fastrtps, the default rmw of ROS 2 Jazzy) puts two kinds of files there for
its shared-memory transport:

- a *segment* per participant, ``fastrtps_<16 hex>``, with its lock file
  ``fastrtps_<16 hex>_el``;
- a *port* per listening locator, ``fastrtps_port<n>`` (the port number depends on the domain
  and participant index, so later processes reuse it), with the lock file of its listener,
  ``fastrtps_port<n>_el`` (one reader) or ``_sl`` (shared), and the named mutex
  ``sem.fastrtps_port<n>_mutex`` that serialises opening the port.

A process holds a ``flock`` on its lock files while it lives: the kernel drops the lock when
the process dies, however it dies.  A lock file that exists but that nobody holds therefore
belongs to a dead process, and its segment or port is a *zombie*.  That is the rule of Fast
DDS itself (``SharedMemGlobal::Port::is_zombie``, and its ``fastdds shm clean`` tool,
``tools/fastdds/shm/clean.py``), and the only rule :func:`clean_zombies` uses:
a file is removed only together with an unlocked lock file, never a file without one (a
write-only port or a segment being created has none, and a live process may map it).  Two
guards on top of Fast DDS's tool:

- a lock file younger than :data:`MIN_AGE_S` is left alone: between creating a lock file and
  locking it, a starting process has it unlocked;
- the test takes the lock without creating anything and, while it holds the lock, removes the
  data file before the lock file (Fast DDS's shared lock re-checks that its file still exists
  after locking it for the same reason).

Why it matters: processes ended by SIGKILL (tests, killed Dask workers, a crashed node) leave
their files, and their ports keep the numbers the next participants of that domain use; Fast
DDS reports "matched but no data" after such crashes (its issues #2078, #2811, #5053).  See
docs/robot.md, "Stale shared memory".

Run ``python -m fastdds_shm`` (``--dry-run`` to only count); a ROS install
has the same as ``fastdds shm clean``.  Nothing here imports ROS.
"""
from __future__ import annotations

import argparse
import dataclasses
import errno
import fcntl
import os
import re
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

__all__ = ['SHM_DIR', 'MIN_AGE_S', 'ShmCleanReport', 'clean_zombies', 'locked_by', 'main']

#: Where Fast DDS's shared-memory files live on Linux (boost.interprocess ``shm_open``).
SHM_DIR = Path('/dev/shm')
#: Lock files younger than this are not judged, s: a participant creates a lock file and
#: locks it a moment later; 10 s is far beyond that moment even on a loaded machine.
MIN_AGE_S = 10.0

# Fast DDS 2.x names its files 'fastrtps_*', 3.x 'fastdds_*'.
_SEGMENT_LOCK = re.compile(r'^(?P<data>(fastrtps|fastdds)_[0-9a-z]{16})_(el|sl)$')
_PORT_LOCK = re.compile(r'^(?P<data>(fastrtps|fastdds)_port(\d+|_\d+_\d+))_(el|sl)$')


@dataclasses.dataclass
class ShmCleanReport:
    """What :func:`clean_zombies` found.

    Attributes
    ----------
    zombie_segments, zombie_ports : int
        Segments and ports whose lock file nobody held (removed unless ``dry_run``).
    segments_in_use, ports_in_use : int
        Those whose lock file a live process holds (left alone).
    too_young : int
        Lock files younger than ``min_age_s`` (left alone, not judged).
    freed_bytes : int
        Size of the files removed (or that would be, with ``dry_run``), bytes.
    removed : list of Path
        The files removed (empty with ``dry_run``).
    """

    zombie_segments: int = 0
    zombie_ports: int = 0
    segments_in_use: int = 0
    ports_in_use: int = 0
    too_young: int = 0
    freed_bytes: int = 0
    removed: list = dataclasses.field(default_factory=list)

    def summary(self) -> str:
        """One line for a log or a terminal."""
        return (f'Fast DDS shared memory: {self.zombie_segments} zombie segments and '
                f'{self.zombie_ports} zombie ports ({self.freed_bytes / 2**20:.1f} MiB), '
                f'{self.segments_in_use} segments and {self.ports_in_use} ports in use, '
                f'{self.too_young} too young to judge')


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return 0


def _unlink(path: Path, report: ShmCleanReport) -> None:
    try:
        path.unlink()
    except FileNotFoundError:
        return
    report.removed.append(path)


def _is_lock_file(name: str) -> bool:
    return bool(_SEGMENT_LOCK.match(name) or _PORT_LOCK.match(name))


def locked_by(pid: int, shm_dir: Path = SHM_DIR) -> set:
    """Names of the Fast DDS lock files in ``shm_dir`` that process ``pid`` holds now.

    Taken before a test kills a participant, they name exactly the files that its death
    leaves: ``clean_zombies(only=locked_by(pid), min_age_s=0)`` after it has gone removes them
    and nothing of anyone else.

    Parameters
    ----------
    pid : int
        A live process id.
    shm_dir : Path, optional
        The shared-memory directory (default ``/dev/shm``).

    Returns
    -------
    set of str
        File names (no directory); empty if the process holds none, or off Linux.
    """
    held = set()
    try:
        with open('/proc/locks') as locks:
            for line in locks:
                fields = line.split()
                # "1: FLOCK  ADVISORY  WRITE 18069 00:1c:706809 0 EOF" (a waiter has "->")
                if len(fields) >= 6 and fields[1] == 'FLOCK' and fields[4] == str(pid):
                    held.add(int(fields[5].rsplit(':', 1)[1]))
        names = os.listdir(shm_dir)
    except OSError:
        return set()
    found = set()
    for name in names:
        if _is_lock_file(name):
            try:
                if os.stat(Path(shm_dir) / name).st_ino in held:
                    found.add(name)
            except OSError:
                continue
    return found


def clean_zombies(shm_dir: Path = SHM_DIR, *, dry_run: bool = False,
                  min_age_s: float = MIN_AGE_S, now: Optional[float] = None,
                  only: Optional[set] = None) -> ShmCleanReport:
    """Remove the segments and ports of dead Fast DDS processes (see the module docstring).

    Parameters
    ----------
    shm_dir : Path, optional
        The shared-memory directory (default ``/dev/shm``); a missing one is empty.
    dry_run : bool, optional
        Only count: remove nothing.
    min_age_s : float, optional
        Lock files modified less than this long ago are not judged, s.
    now : float, optional
        The current time (``time.time()``), s since the epoch; for tests.
    only : set of str, optional
        Judge only these lock files (names, e.g. from :func:`locked_by`); default: all.

    Returns
    -------
    ShmCleanReport
        Counts of zombies and of files in use, and what was removed.

    Notes
    -----
    Safe while other Fast DDS processes run on the host: a file is removed only with a lock
    file that no process holds, tested with a non-blocking ``flock`` as Fast DDS does.

    See Also
    --------
    main : the same from a terminal.
    locked_by : the lock files a process holds.
    """
    shm_dir = Path(shm_dir)
    now = time.time() if now is None else now
    report = ShmCleanReport()
    try:
        names = sorted(os.listdir(shm_dir))
    except FileNotFoundError:
        return report
    for name in names:
        segment = _SEGMENT_LOCK.match(name)
        port = _PORT_LOCK.match(name)
        if not (segment or port) or (only is not None and name not in only):
            continue
        lock_path = shm_dir / name
        data = (segment or port).group('data')
        try:
            fd = os.open(lock_path, os.O_RDONLY | os.O_NOFOLLOW)
        except OSError:
            continue  # removed meanwhile (its owner ended cleanly)
        try:
            if now - os.fstat(fd).st_mtime < min_age_s:
                report.too_young += 1
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as error:
                if error.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                    raise
                if segment:
                    report.segments_in_use += 1
                else:
                    report.ports_in_use += 1
                continue
            # Nobody held it: a zombie.  Files go data first, the lock (still held) last.
            files = [shm_dir / data]
            if port:
                files.append(shm_dir / f'sem.{data}_mutex')
            files.append(lock_path)
            report.freed_bytes += sum(_size(path) for path in files)
            if segment:
                report.zombie_segments += 1
            else:
                report.zombie_ports += 1
            if not dry_run:
                for path in files:
                    _unlink(path, report)
        finally:
            os.close(fd)
    return report


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m fastdds_shm [--dry-run] [--dir DIR]``: remove the
    shared-memory files of dead Fast DDS processes and print what was found."""
    parser = argparse.ArgumentParser(
        prog='python -m fastdds_shm',
        description='Remove the Fast DDS shared-memory files of dead processes (zombie '
                    'segments and ports; like `fastdds shm clean`). Files of live processes '
                    'are left alone.')
    parser.add_argument('--dry-run', action='store_true', help='only count, remove nothing')
    parser.add_argument('--dir', type=Path, default=SHM_DIR,
                        help=f'shared-memory directory (default {SHM_DIR})')
    args = parser.parse_args(argv)
    report = clean_zombies(args.dir, dry_run=args.dry_run)
    print(('would remove: ' if args.dry_run else '') + report.summary())
    return 0


if __name__ == '__main__':
    sys.exit(main())
