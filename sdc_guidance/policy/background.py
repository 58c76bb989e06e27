"""A policy table made in the background: solved in a child process, loaded on a thread.

A node that re-solves its table while it commands (:mod:`sdc_guidance.nodes.table_resolve`)
must never wait for the solver.  :class:`BackgroundTable` therefore

* solves in a **child process** (``python -m sdc_guidance.policy.background``), which the
  GIL cannot tie to the caller; the child runs at a lower priority (nice +10) and with one
  BLAS/OpenMP thread, so that on a small machine the command path keeps its core, and puts
  its table into the table store (:class:`~sdc_guidance.policy.store.TableStore`: one solve
  however many nodes ask at once);
* reads the stored table on a **thread** of the caller's process that holds no lock the
  caller uses (the file's decompression and checksum release the GIL); a table the store
  has already is read at once, without a child;
* is **polled** (:meth:`BackgroundTable.poll`, no blocking) from the caller's own thread,
  which then swaps the table in itself.

The child ends with its parent: it reads its standard input, which only the parent holds
open, and exits when that closes (the parent ended, however), and on Linux it also asks the
kernel for SIGKILL when its parent dies (``PR_SET_PDEATHSIG``).  :meth:`cancel` kills it
(SIGKILL) and reaps it at once: a superseded or cancelled solve leaves no process behind.
A child killed while solving holds the store's lock no longer (the kernel drops it) and has
written nothing.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from typing import Optional

from sdc_guidance.errors import SolveFailed  # noqa: F401 (raised here, re-exported)
from sdc_guidance.policy.store import TableStore, kind_of, problem_parameters
from sdc_guidance.policy.table import PolicyTable

__all__ = ['BackgroundTable', 'SolveFailed', 'Solved']

#: Environment of the child: one thread for BLAS and OpenMP (the caller's own settings win).
_CHILD_THREADS = ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS',
                  'NUMBA_NUM_THREADS')
#: Niceness added to the child's.
CHILD_NICENESS = 10


@dataclass(frozen=True)
class Solved:
    """A finished :class:`BackgroundTable`.

    Attributes
    ----------
    table : PolicyTable
    path : str
        Where it is stored.
    solved : bool
        True if a child solved it now; False if the store (or the package) had it.
    elapsed_s : float
        Wall time from the start to the table loaded, s.
    """

    table: PolicyTable
    path: str
    solved: bool
    elapsed_s: float


class BackgroundTable:
    """The table of ``params``, found in or solved into ``store`` in the background.

    Parameters
    ----------
    params : parameter object
        ``TrackingParameters``, ``ObservationLossParameters``, ``WindW1Parameters`` or
        ``WindW2Parameters``.
    store : TableStore, optional
        Default: the table store of :func:`~sdc_guidance.policy.store.store_directory`.

    Attributes
    ----------
    params
    started : float
        ``time.monotonic()`` at the start.
    pid : int or None
        The child's process id while one solves.
    """

    def __init__(self, params, store: Optional[TableStore] = None) -> None:
        self.params = params
        self.store = store or TableStore()
        self.started = time.monotonic()
        self.pid: Optional[int] = None
        self._process: Optional[subprocess.Popen] = None
        self._result: Optional[Solved] = None
        self._error: Optional[str] = None
        self._cancelled = False
        self._done = threading.Event()
        found = self.store.find(params)
        if found is None:
            self._process = _start_child(params, self.store.directory)
            self.pid = self._process.pid
        self._thread = threading.Thread(target=self._finish, args=(found,), daemon=True,
                                        name='sdc_guidance table load')
        self._thread.start()

    @property
    def solving(self) -> bool:
        """Whether a child process is (still) solving."""
        return self._process is not None and self._process.poll() is None

    def poll(self) -> Optional[Solved]:
        """The result once it is there, else None; never blocks.

        Raises
        ------
        SolveFailed
            The solve did not converge, the problem was refused, the child died, or the
            table did not load.
        """
        if not self._done.is_set():
            return None
        if self._error is not None:
            raise SolveFailed(self._error)
        return self._result

    def cancel(self) -> None:
        """Stop: kill the child (if any) and reap it; a later :meth:`poll` returns None."""
        self._cancelled = True
        process = self._process
        if process is not None and process.poll() is None:
            process.kill()
        if process is not None:
            try:
                process.wait(timeout=1.0)
            except subprocess.TimeoutExpired:   # pragma: no cover - SIGKILL does not wait
                pass
            for stream in (process.stdin, process.stdout):
                try:
                    stream.close()
                except OSError:
                    pass
        self._done.clear()

    def _finish(self, found: Optional[str]) -> None:
        """Thread: wait for the child's answer (if solving), then load the table."""
        try:
            path = found
            if path is None:
                path = self._answer()
            if path is None:
                return
            table = PolicyTable.load(path)
            if not self._cancelled:
                self._result = Solved(table, path, found is None,
                                      time.monotonic() - self.started)
        except Exception as exc:  # noqa: BLE001 - reported by poll(), never raised here
            self._error = f'{type(exc).__name__}: {exc}'
        if not self._cancelled:
            self._done.set()

    def _answer(self) -> Optional[str]:
        """The child's one line: the stored path; raises with its error."""
        process = self._process
        line = process.stdout.readline()
        if self._cancelled:
            return None
        if not line:
            code = process.wait()
            raise SolveFailed(f'the solver process ended without an answer (exit code {code})')
        answer = json.loads(line)
        process.stdin.close()                   # done: it may exit
        process.wait()
        if 'error' in answer:
            raise SolveFailed(answer['error'])
        return answer['path']


def _start_child(params, store_directory: str) -> subprocess.Popen:
    """``python -m sdc_guidance.policy.background`` with the request on its stdin."""
    import dataclasses
    package_parent = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(
        __file__))))
    env = dict(os.environ)
    # the child imports this very package, wherever the caller found it
    env['PYTHONPATH'] = os.pathsep.join([package_parent] + [
        p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    for name in _CHILD_THREADS:
        env.setdefault(name, '1')
    request = {'kind': kind_of(params), 'store': store_directory,
               'parameters': _flat(dataclasses.asdict(params)), 'parent': os.getpid()}
    process = subprocess.Popen([sys.executable, '-m', 'sdc_guidance.policy.background'],
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env,
                               close_fds=True, text=True)
    process.stdin.write(json.dumps(request) + '\n')
    process.stdin.flush()
    return process


def _flat(values: dict) -> dict:
    """A nested parameter dict (observation loss: its ``tracking``) as one flat mapping."""
    flat = {}
    for key, value in values.items():
        if isinstance(value, dict):
            flat.update(value)
        else:
            flat[key] = value
    return flat


# ---- the child ------------------------------------------------------------------------------
#: Set once the child has its answer: the parent closing stdin then is the normal end.
_ANSWERED = threading.Event()


def _die_with_parent(parent: int) -> None:
    """Exit when the parent is gone: SIGKILL from the kernel (Linux), and a thread that
    exits when stdin (held only by the parent) closes -- with 1 unless the answer is out."""
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))      # PR_SET_PDEATHSIG
    except (OSError, AttributeError):           # not Linux: the stdin watch below suffices
        pass
    if os.getppid() != parent:                  # it died before the prctl
        os._exit(1)

    def watch() -> None:
        sys.stdin.read()                        # returns at EOF: the parent closed or died
        os._exit(0 if _ANSWERED.is_set() else 1)
    threading.Thread(target=watch, daemon=True, name='parent watch').start()


def _child_main() -> int:
    request = json.loads(sys.stdin.readline())
    _die_with_parent(int(request['parent']))
    try:
        os.nice(CHILD_NICENESS)
    except OSError:
        pass
    out = sys.stdout
    sys.stdout = sys.stderr                     # anything a solver prints is not the answer
    try:
        params = problem_parameters(request['kind'], request['parameters'])
        _, path = TableStore(request['store']).get(
            params, log=lambda line: print(f'[table solver] {line}', file=sys.stderr))
        answer = {'path': path}
    except Exception as exc:  # noqa: BLE001 - the parent reports it in one line
        answer = {'error': f'{type(exc).__name__}: {exc}'}
    _ANSWERED.set()
    out.write(json.dumps(answer) + '\n')   # the pipe keeps it for the parent, which reaps us
    out.flush()
    return 0


if __name__ == '__main__':
    sys.exit(_child_main())
