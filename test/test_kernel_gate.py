"""The compiled Monte Carlo kernels need numba >= 0.59 (numba 0.58.1 compiles them for far
longer than any run). An older numba, or a kernel that fails to compile, makes 'auto' run the
NumPy path with one warning per process, from the same noise, and makes 'compiled' an error.
It never starts a compile that would not end."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from sdc_guidance.models.wind import WindW1Parameters
from sdc_guidance.policy.defaults import load_default_tracking_table
from sdc_guidance.policy.tracking_law import TrackingLaw
from sdc_guidance.policy.wind_law import TableWindLaw, load_default_wind_table
from sdc_guidance.sim import backend as mc_backend
from sdc_guidance.sim import tracking_run
from sdc_guidance.sim.targets import BrownianTarget
from sdc_guidance.sim.tracking_run import simulate_tracking, table_controller
from sdc_guidance.sim.wind_run import simulate_wind


@pytest.fixture
def fresh_gate(monkeypatch):
    """A process that has neither warned nor seen a compile fail yet."""
    monkeypatch.setattr(mc_backend, '_warned', False)
    monkeypatch.setattr(mc_backend, '_compile_failure', None)
    monkeypatch.setattr(mc_backend, 'DEFAULT', 'auto')


@pytest.fixture
def passing_numba(fresh_gate, monkeypatch):
    """numba installed and judged new enough, whatever its version here: the kernels below are
    replaced, so nothing is compiled."""
    pytest.importorskip('numba')
    monkeypatch.setattr(mc_backend.metadata, 'version', lambda name: '0.68.1')


def _tracking_args():
    law = TrackingLaw(load_default_tracking_table()[0])
    return (table_controller(law), BrownianTarget(5.0), 12, 3.0, 10.0, 1.0)


def _gate_warnings(record) -> list[str]:
    return [str(w.message) for w in record if issubclass(w.category,
                                                         mc_backend.CompiledKernelWarning)]


def _assert_same_runs(a, b):
    for name in ('vehicle_x', 'vehicle_y', 'heading', 'distance', 'turn_rate'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize('version, ok', [('0.58.1', False), ('0.56.4', False),
                                         ('0.59.1', True), ('0.60.0rc1', True),
                                         ('0.68.1', True), ('1.0.0', True)])
def test_the_version_rule(fresh_gate, version, ok):
    problem = mc_backend.numba_problem(version)
    assert (problem is None) == ok
    if not ok:
        assert problem.startswith(f'numba {version} is older than 0.59')


def test_an_old_numba_runs_numpy_with_one_warning_and_compiles_nothing(fresh_gate,
                                                                       monkeypatch):
    monkeypatch.setattr(mc_backend.metadata, 'version', lambda name: '0.58.1')
    monkeypatch.setattr(tracking_run, '_kernel', lambda: pytest.fail('kernel imported'))
    args = _tracking_args()
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter('always')
        first = simulate_tracking(*args, seed=2)
        simulate_tracking(*args, seed=3)
    reference = simulate_tracking(*args, seed=2, backend='numpy')
    _assert_same_runs(first, reference)
    said = _gate_warnings(record)
    assert len(said) == 1 and 'numba 0.58.1 is older than 0.59' in said[0] \
        and 'NumPy path' in said[0]
    with pytest.raises(ImportError, match=r'needs numba >= 0\.59: numba 0\.58\.1'):
        simulate_tracking(*args, backend='compiled')


def test_the_installed_numba_passes_the_rule(fresh_gate):
    pytest.importorskip('numba')
    import numba
    if mc_backend._version_tuple(numba.__version__) < mc_backend.MIN_NUMBA:
        pytest.skip(f'numba {numba.__version__} here: the NumPy path runs')
    assert mc_backend.numba_problem() is None


def _compile_error(*args, **kwargs):
    from numba.core.errors import TypingError
    raise TypingError('Failed in nopython mode pipeline (a stand-in for a numba that cannot '
                      'type the kernel)')


def test_a_tracking_kernel_that_fails_to_compile_falls_back_once(passing_numba, monkeypatch):
    from sdc_guidance.sim import tracking_kernel
    calls = []
    monkeypatch.setattr(tracking_kernel, 'simulate',
                        lambda *a, **k: calls.append(1) or _compile_error())
    args = _tracking_args()
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter('always')
        fallen = simulate_tracking(*args, seed=5)
        again = simulate_tracking(*args, seed=6)
    # the NumPy path from the noise the kernel would have used; later runs skip the kernel
    _assert_same_runs(fallen, simulate_tracking(*args, seed=5, backend='numpy'))
    _assert_same_runs(again, simulate_tracking(*args, seed=6, backend='numpy'))
    assert calls == [1]
    said = _gate_warnings(record)
    assert len(said) == 1 and 'failed to compile (TypingError)' in said[0]
    with pytest.raises(ImportError, match='failed to compile'):
        simulate_tracking(*args, backend='compiled')


def test_a_wind_kernel_that_fails_to_compile_falls_back(passing_numba, monkeypatch):
    from sdc_guidance.sim import wind_kernel
    monkeypatch.setattr(wind_kernel, 'simulate', _compile_error)
    law = TableWindLaw(load_default_wind_table('wind_w1')[0])
    args = (law, WindW1Parameters(), (20.0, 0.5), 16)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter('always')
        fallen = simulate_wind(*args, seed=1, horizon=4.0)
    reference = simulate_wind(*args, seed=1, horizon=4.0, backend='numpy')
    np.testing.assert_array_equal(fallen.hitting_time, reference.hitting_time)
    assert len(_gate_warnings(record)) == 1


def test_compiled_asked_for_raises_the_compile_error(passing_numba, monkeypatch):
    from numba.core.errors import TypingError

    from sdc_guidance.sim import tracking_kernel
    monkeypatch.setattr(tracking_kernel, 'simulate', _compile_error)
    with pytest.raises(TypingError):
        simulate_tracking(*_tracking_args(), backend='compiled')


def test_other_kernel_errors_are_not_taken_for_a_failed_compile(passing_numba, monkeypatch):
    from sdc_guidance.sim import tracking_kernel

    def broken(*args, **kwargs):
        raise ValueError('a bug in the kernel')
    monkeypatch.setattr(tracking_kernel, 'simulate', broken)
    with pytest.raises(ValueError, match='a bug'):
        simulate_tracking(*_tracking_args())
    assert mc_backend.numba_problem() is None
