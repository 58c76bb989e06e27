"""The compiled (numba) smoother against the NumPy one, pass by pass, and its set-up.

* the compiled model (drift, measurement) equals :mod:`sdc_guidance.models.team`'s (≤ 1e-12):
  the NumPy functions stay the one definition of the model;
* every pass — forward, RTS gains, IH and CUF backward passes — equals the NumPy path
  (≤ 1e-10) on random problems, batched, including the singular start (P₀ = 0);
* the square root takes the NumPy path's branch (Cholesky / eigen-root) on singular and
  definite matrices;
* the implementation is chosen once at import (``$SDC_GUIDANCE_SMOOTHER``), the NumPy path
  runs where numba cannot be imported, and the compiled code is cached, also when the
  package directory is not writable.

The comparisons with filterpy (≤ 1e-8) run for both implementations in test_urts.py.
"""
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from sdc_guidance.laws.flocking import FlockingGains
from sdc_guidance.models.team import (FormationParameters, agent_views, complete_neighbours,
                                      drift, measurement)
from sdc_guidance.smoothing import compiled, urts
from sdc_guidance.smoothing import path_integral as pi

REPO = Path(__file__).resolve().parents[1]
SHORT = FormationParameters(horizon=3.0, cuf_horizons=(1.0, 2.0, 3.0))


def _views(rng, m, count, speed=(0.5, 3.0)):
    out = []
    for _ in range(count):
        team = np.column_stack([rng.uniform(-10, 10, m + 1), rng.uniform(-10, 10, m + 1),
                                rng.uniform(-np.pi, np.pi, m + 1), rng.uniform(*speed, m + 1)])
        out.append(agent_views(team, complete_neighbours(m + 1))[0])
    return np.stack(out), rng.uniform(2.0, 8.0, (count, m))


@pytest.mark.parametrize('gains', [FlockingGains(), FlockingGains(k_p=3.0, k_v=0.5, v0=0.2),
                                   FlockingGains(fixed_speed=True)])
@pytest.mark.parametrize('m', [1, 2, 4, 8])
def test_compiled_model_equals_the_numpy_model(m, gains):
    rng = np.random.default_rng(m)
    X, delta = _views(rng, m, 200, speed=(0.0, 3.0))
    X[:5, 1] = 0.0                                   # standing agents (the v₀ regularisation)
    f = compiled.drift_batch(X, delta, gains.k_p, gains.k_v, gains.v0, gains.fixed_speed)
    np.testing.assert_allclose(f, drift(X, delta, gains), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(compiled.measurement_batch(X), measurement(X), rtol=1e-12,
                               atol=1e-12)


def _problem(seed, m, batch, params, beta, steps):
    rng = np.random.default_rng(seed)
    x0, delta = _views(rng, m, batch)
    prob = pi.FormationProblem(params, delta)
    Q, R = prob.noise(steps, beta)
    return prob, x0, Q, R


FIELDS = ('xf', 'Pf', 'xp', 'Pp', 'D', 'zp', 'Sh', 'Pxz')


@pytest.mark.parametrize('update_last', [True, False])
@pytest.mark.parametrize('seed, m, batch', [(0, 1, 1), (1, 3, 1), (2, 4, 3), (3, 6, 2)])
def test_every_pass_equals_the_numpy_path(seed, m, batch, update_last):
    # in a fresh install of 2026-12-17 (NumPy 2.4.6) the six-agent CUF trajectories (a
    # 24-state filter over 30 steps) differ by up to 1.8e-10 (1.3e-10 relative): round-off
    # grown by the conditioning, so the bound grows with the team
    tol = 1e-9 if m >= 6 else 1e-10
    beta = SHORT.beta if update_last else 0.0
    prob, x0, Q, R = _problem(seed, m, batch, SHORT, beta, 30)
    fast = prob.forward_pass(x0, Q, R, update_last, 'numba')
    ref = prob.forward_pass(x0, Q, R, update_last, 'numpy')
    for name in FIELDS:
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), rtol=0, atol=tol,
                                   err_msg=name)
    np.testing.assert_allclose(compiled.gains(fast), ref.gains(), rtol=0, atol=tol)
    if update_last:
        xs, Ps = compiled.smooth_pass(fast, with_covariance=True)
        xs_ref, Ps_ref = urts.smooth(ref, with_covariance=True)
        np.testing.assert_allclose(xs, xs_ref, rtol=0, atol=tol)
        np.testing.assert_allclose(Ps, Ps_ref, rtol=0, atol=tol)
        np.testing.assert_allclose(compiled.smooth_pass(fast), xs_ref, rtol=0, atol=tol)
    else:
        steps = [5, 17, 30, 2]     # (N = 1 is ill-posed: positions are exact at t_1)
        first, traj = compiled.smooth_all_horizons(fast, steps, trajectories=True)
        first_ref, traj_ref = urts.smooth_horizons(ref, steps, trajectories=True)
        np.testing.assert_allclose(first, first_ref, rtol=0, atol=tol)
        np.testing.assert_allclose(traj, traj_ref, rtol=0, atol=tol)
        np.testing.assert_allclose(compiled.smooth_all_horizons(fast, steps), first_ref,
                                   rtol=0, atol=tol)


@pytest.mark.parametrize('mode', ['cuf', 'ih'])
def test_full_controls_equal_the_numpy_path_at_the_default_horizons(mode):
    # the problem: M = 4, T = 10 s, ten CUF horizons, with trajectories (the node's call)
    rng = np.random.default_rng(9)
    x0, delta = _views(rng, 4, 3)
    p = FormationParameters()
    fast = pi.control(mode, x0, delta, p, trajectories=True, backend='numba')
    ref = pi.control(mode, x0, delta, p, trajectories=True, backend='numpy')
    np.testing.assert_allclose(fast.u, ref.u, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.trajectory, ref.trajectory, rtol=0, atol=1e-10)
    if mode == 'cuf':
        np.testing.assert_array_equal(fast.horizon, ref.horizon)
    assert np.abs(fast.u).max() > 1e-3


def test_singular_start_takes_the_eigen_branch_and_stays_exact():
    # P₀ = 0: the first sigma points come from the eigen-root of 0, the first posterior is
    # singular in the relative positions (no noise on them over one step)
    prob, x0, Q, R = _problem(6, 2, 1, SHORT, 0.0, 10)
    fp = prob.forward_pass(x0, Q, R, True, 'numba')
    pos = np.r_[2, 3, 6, 7]
    assert np.abs(fp.Pf[0, 1][np.ix_(pos, pos)]).max() < 1e-25
    assert np.all(np.linalg.eigvalsh(fp.Pf[0, 1]) > -1e-15)
    assert np.all(np.isfinite(fp.xf)) and np.all(np.isfinite(compiled.gains(fp)))


def _compiled_sqrt(P):
    n = P.shape[0]
    U = np.empty((n, n))
    compiled._psd_sqrt_into(np.ascontiguousarray(P), np.empty((n, n)), U)
    return U


def test_psd_sqrt_takes_the_numpy_branch():
    rng = np.random.default_rng(7)
    A = rng.standard_normal((6, 3))
    singular = A @ A.T                          # rank 3: eigen-root
    definite = singular + np.eye(6)             # Cholesky
    nearly = singular + 1e-13 * np.eye(6)       # Cholesky succeeds, pivots below the tolerance
    # the eigen-root of a (nearly) singular P takes square roots of round-off eigenvalues
    # (~eps |P|): two LAPACK builds (numba's and NumPy's, e.g. scipy 1.11.4's and numpy
    # 1.26.4's: 6.4e-9 apart) agree there to sqrt(eps |P|) only
    root_of_round_off = 4.0 * np.sqrt(np.finfo(float).eps * np.linalg.norm(singular, 2))
    for P, atol in ((singular, root_of_round_off), (definite, 1e-12),
                    (nearly, root_of_round_off), (np.zeros((6, 6)), 1e-12),
                    (np.diag([1.0, 0, 2.0, 0, 0, 3.0]), 1e-12)):
        U = _compiled_sqrt(P)
        np.testing.assert_allclose(U.T @ U, P, atol=1e-12)
        np.testing.assert_allclose(U, urts.psd_sqrt(P), atol=atol)
    assert np.allclose(np.tril(_compiled_sqrt(definite), -1), 0.0)     # the triangular factor
    np.testing.assert_allclose(_compiled_sqrt(nearly), _compiled_sqrt(nearly).T, atol=1e-12)


@pytest.mark.parametrize('backend', pi.BACKENDS)
def test_a_state_the_model_cannot_map_gives_nan_not_an_error(backend):
    # a neighbour at distance 0: the drift is infinite; both paths return NaN controls (the
    # node suppresses non-finite commands) instead of raising from LAPACK
    x0 = np.array([[0.0, 2.0, 0.0, 0.0, 0.0, 2.0]])
    with np.errstate(divide='ignore', invalid='ignore'):
        for mode in ('ih', 'cuf'):
            u = pi.control(mode, x0, [[5.0]], SHORT, backend=backend).u
            assert np.all(np.isnan(u))


def test_inputs_of_any_layout_reuse_the_compiled_kernels():
    # read-only broadcast views, Fortran order, other dtypes: the one compiled signature
    pi.warm_up()
    before = {f: len(f.signatures) for f in (compiled.forward_pass, compiled.rts_gains,
                                             compiled.smooth, compiled.smooth_horizons)}
    rng = np.random.default_rng(8)
    x0, delta = _views(rng, 2, 2)
    p = FormationParameters(horizon=1.0, cuf_horizons=(0.5, 1.0))
    pi.ih_control(np.asfortranarray(x0), np.broadcast_to(delta[:1], (2, 2)), p)
    pi.cuf_control(x0[:, :], delta.astype(np.float32), p, trajectories=True)
    pi.cuf_control(x0[0], delta[0], p)
    assert {f: len(f.signatures) for f in before} == before


# --------------------------------------------------------------------------- choice and set-up
def _python(code, cwd=None, **env):
    environ = {k: v for k, v in os.environ.items() if k != pi.BACKEND_ENV}
    environ.update(env)
    return subprocess.run([sys.executable, '-c', textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=300, env=environ, cwd=cwd)


def test_default_is_the_compiled_smoother():
    if os.environ.get(pi.BACKEND_ENV, 'auto') not in ('', 'auto'):
        pytest.skip(f'{pi.BACKEND_ENV} is set')
    assert pi.BACKEND == 'numba'     # numba is in requirements.txt


@pytest.mark.parametrize('setting, expected', [('', 'numba'), ('auto', 'numba'),
                                               ('numpy', 'numpy'), ('NumBa', 'numba')])
def test_environment_variable_chooses_the_smoother(setting, expected):
    r = _python('from sdc_guidance.smoothing import path_integral as pi; print(pi.BACKEND)',
                SDC_GUIDANCE_SMOOTHER=setting)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == expected


def test_bad_environment_variable_is_an_error():
    r = _python('import sdc_guidance.smoothing.path_integral', SDC_GUIDANCE_SMOOTHER='fortran')
    assert r.returncode != 0 and 'SDC_GUIDANCE_SMOOTHER' in r.stderr


def test_without_numba_the_numpy_path_runs():
    code = """
        import sys
        sys.modules['numba'] = None            # numba not importable
        import numpy as np
        from sdc_guidance.models.team import FormationParameters
        from sdc_guidance.smoothing import path_integral as pi
        p = FormationParameters(horizon=1.0, cuf_horizons=(0.5, 1.0))
        x = np.array([[0.1, 2.0, 4.0, 1.0, 0.2, 2.0]])
        print(pi.BACKEND, pi.warm_up(), np.isfinite(pi.control('cuf', x, [[5.0]], p).u).all())
        try:
            pi.control('ih', x, [[5.0]], p, backend='numba')
        except ImportError:
            print('numba refused')
    """
    r = _python(code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ['numpy', '0.0', 'True', 'numba', 'refused']
    r = _python(code, SDC_GUIDANCE_SMOOTHER='numba')   # asked for explicitly: an error
    assert r.returncode != 0 and 'SDC_GUIDANCE_SMOOTHER=numba' in r.stderr


def _package_copy(tmp_path):
    """The package in a directory numba cannot write its in-tree cache to (a file stands where
    ``__pycache__`` would be: permission bits do not stop root, which CI runs as)."""
    root = tmp_path / 'site'
    shutil.copytree(REPO / 'sdc_guidance', root / 'sdc_guidance',
                    ignore=shutil.ignore_patterns('__pycache__', 'data'))
    (root / 'sdc_guidance' / 'smoothing' / '__pycache__').write_text('not a directory')
    return root


# compiles only the model kernels: enough to see where the cache goes, in seconds
_COMPILE_ONE = """
    import warnings
    warnings.simplefilter('always')
    import numpy as np
    from sdc_guidance.smoothing import compiled
    x = np.array([[0.1, 2.0, 4.0, 1.0, 0.2, 2.0]])
    print(compiled.disk_cached(), compiled.cache_dir())
    print(compiled.measurement_batch(x)[0, 0])
"""


def test_read_only_install_caches_in_the_user_cache(tmp_path):
    root = _package_copy(tmp_path)
    cache = tmp_path / 'user-cache'
    r = _python(_COMPILE_ONE, root, PYTHONPATH=str(root), XDG_CACHE_HOME=str(cache),
                NUMBA_CACHE_DIR='')
    assert r.returncode == 0, r.stderr
    cached, where = r.stdout.split()[:2]
    assert cached == 'True' and Path(where).is_relative_to(cache / 'numba')
    assert list(Path(where).glob('compiled.measurement_batch-*.nbi'))
    # NUMBA_CACHE_DIR, where set, wins
    r = _python(_COMPILE_ONE, root, PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(tmp_path / 'nb'))
    assert r.returncode == 0, r.stderr
    assert Path(r.stdout.split()[1]).is_relative_to(tmp_path / 'nb')


def test_no_writable_cache_still_compiles(tmp_path):
    root = _package_copy(tmp_path)
    (tmp_path / 'cache-file').write_text('')             # ~/.cache is not a directory
    r = _python(_COMPILE_ONE, root, PYTHONPATH=str(root),
                XDG_CACHE_HOME=str(tmp_path / 'cache-file'), NUMBA_CACHE_DIR='')
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[:3] == ['False', 'None', '4.123105625617661']
    assert 'NUMBA_CACHE_DIR' in r.stderr                 # the warning says what to do


_LOAD_OR_COMPILE = _COMPILE_ONE + """
    stats = compiled.measurement_batch.stats
    print(stats.cache_hits.get(compiled.measurement_batch.signatures[0], 0))
"""


@pytest.mark.parametrize('locators, second_copy_loads', [
    ('sdc_guidance.kernel_cache.PackageCacheLocator,UserProvidedCacheLocator', True),
    ('UserProvidedCacheLocator', False)])
def test_copies_of_the_package_share_kernels_through_the_package_locator(
        tmp_path, locators, second_copy_loads):
    """sdc_guidance.kernel_cache: two copies of the package at different paths, one
    NUMBA_CACHE_DIR: the second loads what the first compiled (numba's own locator files
    each copy under its absolute path, so the second compiles again)."""
    shared = tmp_path / 'nb'
    where, hits = [], []
    for copy in ('a', 'b'):
        root = _package_copy(tmp_path / copy)
        r = _python(_LOAD_OR_COMPILE, root, PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(shared),
                    NUMBA_CACHE_LOCATOR_CLASSES=locators)
        assert r.returncode == 0, r.stderr
        cached, directory, value, hit = r.stdout.split()
        assert cached == 'True' and value == '4.123105625617661'
        where.append(Path(directory))
        hits.append(int(hit))
    assert all(path.is_relative_to(shared) for path in where)
    assert hits[0] == 0
    assert (hits[1] == 1) == second_copy_loads
    assert (where[0] == where[1] == shared / 'sdc_guidance' / 'smoothing') == second_copy_loads


def test_processes_that_miss_the_cache_at_once_compile_a_kernel_once(tmp_path):
    """sdc_guidance.jit: two processes started together on an empty cache: one compiles the
    kernel, the other waits for its lock and loads what the first saved."""
    env = {k: v for k, v in os.environ.items() if k != pi.BACKEND_ENV}
    env['NUMBA_CACHE_DIR'] = str(tmp_path / 'nb')
    procs = [subprocess.Popen([sys.executable, '-c', textwrap.dedent(_LOAD_OR_COMPILE)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env) for _ in range(2)]
    outputs = [proc.communicate(timeout=300) for proc in procs]
    assert all(proc.returncode == 0 for proc in procs), [err for _, err in outputs]
    hits = sorted(int(out.split()[-1]) for out, _ in outputs)
    assert hits == [0, 1], outputs
    where = Path(outputs[0][0].split()[1])
    assert (where / 'compiled.measurement_batch.lock').is_file()
