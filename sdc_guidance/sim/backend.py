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
"""
from __future__ import annotations

import os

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
        'compiled' asked for but numba cannot be imported.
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
    try:
        return load_kernel()
    except ImportError as exc:
        if backend == 'compiled':
            raise ImportError(f"backend='compiled' needs numba: {exc}") from exc
        return None
