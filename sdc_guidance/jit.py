"""numba compilation as the package's compiled kernels use it.

The formation smoother (:mod:`sdc_guidance.smoothing.compiled`) and the Monte Carlo step
kernels (:mod:`sdc_guidance.sim.tracking_kernel`, :mod:`sdc_guidance.sim.wind_kernel`) are
compiled with NumPy float semantics (x/0 = inf, not an exception), no fast-math (they must
round as NumPy does), without the GIL, and cached on disk where a cache location is writable.
Importing this module does not import numba.
"""
from __future__ import annotations

import hashlib
import warnings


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
        # numba stores the stamp (mtime, size) of fn's file with the cache and reloads only
        # on an equal stamp (numba.core.caching.IndexDataCacheFile); the helpers' hash joins it
        cache_file = getattr(getattr(dispatcher, '_cache', None), '_cache_file', None)
        if self.depends and hasattr(cache_file, '_source_stamp'):
            cache_file._source_stamp = (cache_file._source_stamp, self.fingerprint())
        return dispatcher
