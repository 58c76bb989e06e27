"""Which implementation runs a Monte Carlo: the compiled step kernels or the NumPy reference.

:func:`~sdc_guidance.sim.tracking_run.simulate_tracking` and
:func:`~sdc_guidance.sim.wind_run.simulate_wind` each have two implementations of the same
closed loop (:data:`BACKENDS`):

* ``'compiled'``: one numba kernel advances every run (:mod:`sdc_guidance.sim.tracking_kernel`,
  :mod:`sdc_guidance.sim.wind_kernel`), the policy-table lookup inside.  The random numbers
  are drawn from the caller's NumPy generator, in the NumPy path's order, by the kernel
  itself (numba's ``np.random.Generator`` runs NumPy's algorithms on the same bit generator:
  the same numbers), so both paths consume the same stream; both take arctan2, sin, cos and hypot
  from :mod:`sdc_guidance.sim.elementary`, so they agree bit for bit (the tests bound every
  difference by 1e-12, and check bit equality over a 200-s tracking horizon);
* ``'numpy'``: the vectorised reference, one NumPy call per operation and step.

``backend='auto'`` (the default of both functions) takes the compiled kernel when numba
imports and the kernel covers the arguments (known target, observation and law types), and the
NumPy path otherwise.  The environment variable ``SDC_GUIDANCE_MONTE_CARLO`` (``auto``,
``compiled`` or ``numpy``), read at import, says what ``'auto'`` means for a process.

Compiled kernels are cached on disk (``cache=True``, as :mod:`sdc_guidance.smoothing.compiled`):
the first use on a machine compiles them (about 10 s per kernel), later processes load them.

The compiled path needs numba >= :data:`MIN_NUMBA`.  Under an older numba, or when a kernel
fails to compile, ``'auto'`` runs the NumPy path and says so once per process
(:class:`CompiledKernelWarning`); ``'compiled'`` raises ImportError.  numba 0.58.1 (what an
Ubuntu 24.04 ROS install may bring) compiles the inlined table lookup
(:func:`sdc_guidance.sim.kernel_table.table_value`) in 91 s instead of 3 s, and the tracking
kernel, which inlines it with the rest of the closed loop, had not compiled after 8 CPU-minutes
(18 min on 2 shared cores, 4.8 GB resident; 24 s with numba 0.59.1).  It was still in numba
0.58's untyped inlining (``InlineInlinables``), which deep-copies the IR of every
``inline='always'`` callee at every call site and reruns the untyped passes on it, nested
callees again inside each copy.  The version is checked before any compile, so none is
started that would not end.
"""
from __future__ import annotations

import os
import re
import warnings
from importlib import metadata
from typing import Optional

from sdc_guidance.jit import CachedJit

BACKENDS = ('compiled', 'numpy')
BACKEND_ENV = 'SDC_GUIDANCE_MONTE_CARLO'


def _default() -> str:
    choice = os.environ.get(BACKEND_ENV, 'auto').strip().lower() or 'auto'
    if choice not in ('auto',) + BACKENDS:
        raise ValueError(f'{BACKEND_ENV} must be auto, compiled or numpy, got {choice!r}')
    return choice


#: What ``backend='auto'`` means in this process: 'auto', 'compiled' or 'numpy'.
DEFAULT = _default()

#: ``numba.njit`` for the step kernels (:class:`sdc_guidance.jit.CachedJit`); ``jit.cached``
#: says whether they are cached on disk.  The kernels inline each other's helpers and
#: :mod:`sdc_guidance.sim.elementary`: a change to any of these files recompiles them all.
jit = CachedJit('the Monte Carlo kernels', depends=[
    os.path.join(os.path.dirname(__file__), name)
    for name in ('elementary.py', 'kernel_math.py', 'kernel_table.py', 'tracking_kernel.py',
                 'wind_kernel.py')])


#: The oldest numba that compiles the kernels in seconds (0.59.1: the tracking kernel in 24 s,
#: wind in 22 s; 0.58.1: the table lookup alone in 91 s, the tracking kernel not in 8 CPU-min).
MIN_NUMBA = (0, 59)


class CompiledKernelWarning(RuntimeWarning):
    """The compiled Monte Carlo kernels cannot run in this process; the NumPy path does."""


_warned = False
_compile_failure: Optional[str] = None


def _version_tuple(version: str) -> tuple[int, int]:
    """(major, minor) of a version string such as '0.58.1' or '0.60.0rc1'."""
    match = re.match(r'(\d+)\.(\d+)', version)
    return (int(match.group(1)), int(match.group(2))) if match else (0, 0)


def numba_problem(version: Optional[str] = None) -> Optional[str]:
    """Why the compiled kernels cannot run under the installed numba, or None.

    Parameters
    ----------
    version : str, optional
        A numba version to judge instead of the installed one (its metadata is read, numba
        itself is not imported).

    Returns
    -------
    str or None
        'numba X is older than 0.59 ...', the kernel compile that failed in this process, or
        None (also when numba is not installed: that the import then fails says so).
    """
    if version is None:
        try:
            version = metadata.version('numba')
        except metadata.PackageNotFoundError:
            return None
    if _version_tuple(version) < MIN_NUMBA:
        return (f'numba {version} is older than {".".join(map(str, MIN_NUMBA))}, which the '
                'compiled Monte Carlo kernels need (under numba 0.58.1 the tracking kernel '
                'had not compiled after 8 CPU-minutes)')
    return _compile_failure


def _warn_once(reason: str) -> None:
    global _warned
    if not _warned:
        _warned = True
        warnings.warn(f'{reason}: the Monte Carlo runs on the NumPy path (same results, '
                      'slower)', CompiledKernelWarning, stacklevel=4)


def compile_failed(exc: BaseException) -> bool:
    """Record that a kernel did not compile, so that 'auto' takes the NumPy path from now on.

    Returns True (and warns once) for numba's compile errors, False for any other exception,
    which the caller re-raises.
    """
    global _compile_failure
    try:
        from numba.core.errors import NumbaError
    except ImportError:
        return False
    if not isinstance(exc, NumbaError):
        return False
    _compile_failure = f'a compiled Monte Carlo kernel failed to compile ({type(exc).__name__})'
    _warn_once(_compile_failure)
    return True


def jit_inline(fn):
    """:func:`jit` inlined into its callers by numba: for the small helpers of the kernels."""
    return jit(fn, inline='always')


def resolve(backend: str, unsupported, load_kernel):
    """The kernel module to run with, or None for the NumPy path.

    Parameters
    ----------
    backend : {'auto', 'compiled', 'numpy'}
        The caller's choice; 'auto' follows :data:`DEFAULT`.
    unsupported : callable
        ``unsupported() -> str or None``: why the kernel cannot run these arguments (None: it
        can).  Called only when the kernel is wanted.
    load_kernel : callable
        Imports and returns the kernel module (ImportError without numba).

    Raises
    ------
    ValueError
        Unknown ``backend``, or 'compiled' asked for arguments the kernel does not cover.
    ImportError
        'compiled' asked for but numba cannot be imported, is older than :data:`MIN_NUMBA`,
        or a kernel failed to compile in this process.
    """
    if backend not in ('auto',) + BACKENDS:
        raise ValueError(f"backend must be 'auto', 'compiled' or 'numpy', got {backend!r}")
    if backend == 'auto':
        backend = DEFAULT
    if backend == 'numpy':
        return None
    reason = unsupported()
    if reason is not None:
        if backend == 'compiled':
            raise ValueError(f"backend='compiled' cannot run this simulation: {reason}")
        return None
    problem = numba_problem()
    if problem is not None:
        if backend == 'compiled':
            raise ImportError(f"backend='compiled' needs numba >= "
                              f"{'.'.join(map(str, MIN_NUMBA))}: {problem}")
        _warn_once(problem)
        return None
    try:
        return load_kernel()
    except ImportError as exc:
        if backend == 'compiled':
            raise ImportError(f"backend='compiled' needs numba: {exc}") from exc
        return None
