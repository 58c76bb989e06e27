"""numba compilation as the package's compiled kernels use it.

The formation smoother (:mod:`sdc_guidance.smoothing.compiled`) and the Monte Carlo step
kernels (:mod:`sdc_guidance.sim.tracking_kernel`, :mod:`sdc_guidance.sim.wind_kernel`) are
compiled with NumPy float semantics (x/0 = inf, not an exception), no fast-math (they must
round as NumPy does), without the GIL, and cached on disk where a cache location is writable.
Importing this module does not import numba.
"""
from __future__ import annotations

import warnings


class CachedJit:
    """``numba.njit`` for one family of kernels, cached on disk where possible.

    Parameters
    ----------
    what : str
        The kernels, for the warning when numba finds no writable cache location (then they
        compile once per process), e.g. ``'the compiled smoother'``.

    Attributes
    ----------
    cached : bool
        False once numba found no writable cache location for one of them.
    """

    def __init__(self, what: str) -> None:
        self.what = what
        self.cached = True

    def __call__(self, fn, **extra):
        """``fn`` compiled; ``extra`` are further ``numba.njit`` options (e.g. ``inline``)."""
        import numba
        options = {'error_model': 'numpy', 'nogil': True, **extra}
        try:
            return numba.njit(cache=True, **options)(fn)
        except RuntimeError as exc:        # numba: "no locator available" (no writable dir)
            if self.cached:
                warnings.warn(f'numba cannot cache {self.what} ({exc}); they compile once per '
                              'process. Set NUMBA_CACHE_DIR to a writable directory.',
                              RuntimeWarning, stacklevel=2)
            self.cached = False
            return numba.njit(**options)(fn)
