"""numba compilation as the package's compiled kernels use it.

The formation smoother (:mod:`sdc_guidance.smoothing.compiled`) and the Monte Carlo step
kernels (:mod:`sdc_guidance.sim.tracking_kernel`, :mod:`sdc_guidance.sim.wind_kernel`) are
compiled with NumPy float semantics (x/0 = inf, not an exception), no fast-math (they must
round as NumPy does), without the GIL, and cached on disk where a cache location is writable,
one process compiling a kernel at a time (the others then load it from the cache).
Importing this module does not import numba.
"""
from __future__ import annotations

import functools
import hashlib
import os
import warnings

try:
    import fcntl
except ImportError:       # not POSIX: the kernels compile without the lock
    fcntl = None


class CachedJit:
    """``numba.njit`` for one family of kernels, cached on disk where possible.

    Parameters
    ----------
    what : str
        The kernels, for the warning when numba finds no writable cache location (then they
        compile once per process), e.g. ``'the compiled smoother'``.
    depends : sequence of str
        Source files the kernels also compile from (helpers inlined from other modules).
        numba revalidates a cached kernel against its own file only; their content hash is
        added to that check, so editing a helper recompiles the kernels that inline it.

    Attributes
    ----------
    cached : bool
        False once numba found no writable cache location for one of them.
    """

    def __init__(self, what: str, depends=()) -> None:
        self.what = what
        self.cached = True
        self.depends = tuple(depends)
        self._fingerprint = None

    def fingerprint(self) -> str:
        """sha256 of the :attr:`depends` files' contents (computed once)."""
        if self._fingerprint is None:
            digest = hashlib.sha256()
            for path in self.depends:
                with open(path, 'rb') as source:
                    digest.update(source.read())
            self._fingerprint = digest.hexdigest()
        return self._fingerprint

    def __call__(self, fn, **extra):
        """``fn`` compiled; ``extra`` are further ``numba.njit`` options (e.g. ``inline``)."""
        import numba
        options = {'error_model': 'numpy', 'nogil': True, **extra}
        try:
            dispatcher = numba.njit(cache=True, **options)(fn)
        except RuntimeError as exc:        # numba: "no locator available" (no writable dir)
            if self.cached:
                warnings.warn(f'numba cannot cache {self.what} ({exc}); they compile once per '
                              'process. Set NUMBA_CACHE_DIR to a writable directory.',
                              RuntimeWarning, stacklevel=2)
            self.cached = False
            return numba.njit(**options)(fn)
        # numba stores a stamp of fn's file with the cache (its content hash in numba 0.68,
        # mtime and size before) and reloads only on an equal stamp
        # (numba.core.caching.IndexDataCacheFile); the helpers' hash joins it
        cache = getattr(dispatcher, '_cache', None)
        cache_file = getattr(cache, '_cache_file', None)
        if self.depends and hasattr(cache_file, '_source_stamp'):
            cache_file._source_stamp = (cache_file._source_stamp, self.fingerprint())
        cache_path = getattr(cache, '_cache_path', None)
        if cache_path is not None and fcntl is not None:
            name = os.path.splitext(os.path.basename(fn.__code__.co_filename))[0]
            dispatcher.compile = _one_at_a_time(
                dispatcher.compile, os.path.join(cache_path, f'{name}.{fn.__qualname__}.lock'))
        return dispatcher


def _one_at_a_time(compile_signature, lock_path):
    """``Dispatcher.compile`` under an exclusive lock on ``lock_path``, beside the cache: of
    the processes that miss the cache at once (a campaign's Dask workers, test workers, a
    node and its solving child) one compiles and saves, the others wait and then load it.
    numba calls ``compile`` once per new signature in a process (typing a call included),
    and looks in the cache first, so the lock costs a file lock per signature and process.
    Without a writable lock file it compiles unlocked."""
    @functools.wraps(compile_signature)
    def compile_locked(sig):
        try:
            lock = open(lock_path, 'a')
        except OSError:
            return compile_signature(sig)
        with lock:
            fcntl.flock(lock, fcntl.LOCK_EX)     # released when closed
            return compile_signature(sig)
    return compile_locked
