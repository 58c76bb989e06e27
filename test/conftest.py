"""Shared fixtures: every test session (every xdist worker) gets its own ROS domain,
discovery kept on localhost, its own cache directory, and one table store and one numba
kernel cache shared by every session on this machine (:func:`persistent_table_store`,
:func:`persistent_kernel_cache`)."""
import atexit
import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
import time

import pytest

# one colcon build per session, shared by the packaging test files
from packaging_helpers import colcon_install  # noqa: F401

#: Domains of test sessions (0 is left to the user's own stack).
TEST_DOMAINS = range(120, 220)


def _session_domains() -> range:
    """TEST_DOMAINS, or ``$SDC_TEST_DOMAINS`` ('FIRST-LAST'): scripts/test gives the two
    sessions it runs at once disjoint parts of it."""
    chosen = os.environ.get('SDC_TEST_DOMAINS')
    if not chosen:
        return TEST_DOMAINS
    first, _, last = chosen.partition('-')
    return range(int(first), int(last) + 1)


def _worker_domains() -> range:
    """The part of the session's domains it chooses from: all of them, or under pytest-xdist
    every n-th domain from the worker's index, so that two workers started together never
    choose the same one."""
    domains = _session_domains()
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    count = int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1') or 1)
    index = int(worker[2:]) if worker.startswith('gw') and worker[2:].isdigit() else 0
    return range(domains.start + index % count, domains.stop, count)


def _free_test_domain() -> int:
    """A domain of :func:`_worker_domains` on which no ROS node is seen (free_domain.py, in
    a subprocess so that this process creates no DDS participant before the tests do): other
    test sessions and ROS processes on this host may be on any domain."""
    domains = _worker_domains()
    code = ('import sys; sys.path.insert(0, %r); '
            'from free_domain import candidate_domains, choose_domain_id; '
            f'print(choose_domain_id(candidate_domains(range({domains.start}, '
            f'{domains.stop}, {domains.step})), log=lambda line: None))'
            ) % os.path.dirname(__file__)
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120, env={**os.environ,
                                              'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    if result.returncode != 0:
        raise RuntimeError('no free ROS domain for the test session: ' + result.stderr[-500:])
    return int(result.stdout.split()[-1])


def persistent_table_store() -> str:
    """The table store every test session on this machine shares: ``$SDC_TEST_TABLE_STORE``,
    else ``sdc_guidance-tests/tables`` in the user's cache directory -- never the user's own
    store.  Entries are keyed by the problem and the solver's source (policy/store.py), so a
    session of changed solver code solves its tables anew, and the store's lock makes two
    sessions asking at once solve a table once.  Tests of solving give themselves an empty
    store of their own (``SDC_GUIDANCE_TABLE_STORE`` in tmp)."""
    return os.environ.get('SDC_TEST_TABLE_STORE') or _machine_cache('tables')


def persistent_kernel_cache() -> str:
    """numba's cache for every test session on this machine: ``$SDC_TEST_KERNEL_CACHE``,
    ``$NUMBA_CACHE_DIR`` (scripts/check-floors gives its numba one of its own), else
    ``sdc_guidance-tests/numba`` in the user's cache directory.  The package's kernels are
    filed there by their path inside the package (sdc_guidance.kernel_cache), so a fresh
    clone loads what an earlier session of the same kernel sources compiled; numba checks
    each entry against the sources' content hash, the signature and its own version."""
    return (os.environ.get('SDC_TEST_KERNEL_CACHE') or os.environ.get('NUMBA_CACHE_DIR')
            or _machine_cache('numba'))


def _machine_cache(name: str) -> str:
    """``sdc_guidance-tests/<name>`` in the user's cache directory (read before this module
    points XDG_CACHE_HOME at the session's own)."""
    cache = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return os.path.join(cache, 'sdc_guidance-tests', name)


def _prune(folder: str, older_than_days: float) -> None:
    """Remove the files under ``folder`` not written for ``older_than_days`` (the kernels of
    earlier source versions: numba files each under its function's name and line)."""
    limit = time.time() - older_than_days * 86400.0
    for parent, _, names in os.walk(folder):
        for name in names:
            path = os.path.join(parent, name)
            with contextlib.suppress(OSError):
                if os.stat(path).st_mtime < limit:
                    os.remove(path)


# Set before any test imports numba (its configuration is read at import), in the test
# processes and the processes they start: nodes, CLI commands, Dask workers.
os.environ['NUMBA_CACHE_DIR'] = os.environ['SDC_TEST_KERNEL_CACHE'] = persistent_kernel_cache()
os.environ['NUMBA_CACHE_LOCATOR_CLASSES'] = \
    'sdc_guidance.kernel_cache.PackageCacheLocator,' \
    'UserProvidedCacheLocator,InTreeCacheLocator,UserWideCacheLocator'
# Set before any test imports rclpy: rmw reads these when a context is created.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# Node subprocesses inherit these: a tracker asked for a built-in table finds it in the shared
# store, whatever the user's environment names; other caches are the session's own.
# (SDC_TEST_TABLE_STORE too: xdist workers inherit this process's environment, whose
# XDG_CACHE_HOME is then the temporary one below)
os.environ['SDC_GUIDANCE_TABLE_STORE'] = os.environ['SDC_TEST_TABLE_STORE'] = \
    persistent_table_store()
os.environ['XDG_CACHE_HOME'] = tempfile.mkdtemp(prefix='sdc-test-cache-')
atexit.register(shutil.rmtree, os.environ['XDG_CACHE_HOME'], ignore_errors=True)


#: The session-start clean's report, for the header.
_SHM_REPORT = pytest.StashKey()


def pytest_configure(config):
    """The session's ROS domain, before any test module (or rclpy context) is imported;
    not for the pytest-xdist controller, which runs no test (its workers choose their own)."""
    if getattr(config.option, 'numprocesses', None) and not hasattr(config, 'workerinput'):
        return
    os.environ['ROS_DOMAIN_ID'] = str(_free_test_domain())


@pytest.hookimpl(tryfirst=True)
def pytest_sessionstart(session):
    """Remove the Fast DDS shared-memory files of dead processes (zombie segments and ports,
    test/fastdds_shm.py; never a live process's: the host is shared) before any test starts
    a participant.  With discovery on localhost the nodes use shared memory, processes killed
    by tests and by other sessions leave those files, and the ports keep numbers later
    participants of the same domain reuse."""
    from fastdds_shm import clean_zombies
    session.config.stash[_SHM_REPORT] = clean_zombies()
    # the shared table store keeps what sessions of the last week's solver versions solved
    from sdc_guidance.policy.store import TableStore
    TableStore(os.environ['SDC_GUIDANCE_TABLE_STORE']).prune(older_than_days=7.0)
    _prune(os.environ['SDC_TEST_KERNEL_CACHE'], older_than_days=7.0)


def pytest_report_header(config):
    report = config.stash.get(_SHM_REPORT, None)
    return [report.summary() + '; the zombies removed'] if report is not None else []


def pytest_sessionfinish(session):
    """Again at the end: what this session's killed processes left (older than the age
    guard) goes too."""
    from fastdds_shm import clean_zombies
    clean_zombies()


@pytest.fixture(scope='session')
def ros_domain_env():
    """Environment for node subprocesses: same isolated domain as this test session."""
    return dict(os.environ)


@pytest.fixture
def ros_domain() -> str:
    """The session's ROS domain (free when the session started), for a test and its
    subprocesses."""
    return os.environ['ROS_DOMAIN_ID']


@pytest.fixture
def ros_context(ros_domain):
    """A fresh rclpy context for an in-process node test, shut down afterwards; no rclpy
    signal handlers (pytest keeps its own SIGINT handling)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    context = rclpy.context.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def empty_table_store(tmp_path, monkeypatch):
    """An empty table store of the test's own (``SDC_GUIDANCE_TABLE_STORE``, inherited by the
    processes it starts): for a test of what a solve does and says, which the shared store
    would answer at once."""
    store = tmp_path / 'empty-table-store'
    monkeypatch.setenv('SDC_GUIDANCE_TABLE_STORE', str(store))
    return store


@pytest.fixture(scope='session')
def loss_tables():
    """The two built-in observation-loss tables, from the shared store (solved there on their
    first use on this machine and for this solver version): name -> table."""
    from sdc_guidance.policy.defaults import BUILTIN_LOSS_TABLES, load_builtin_table
    return {name: load_builtin_table(name)[0] for name in BUILTIN_LOSS_TABLES}


# Test modules that start formation_agent processes.  Each agent compiles the numba smoother
# (or loads it from numba's cache) before its ready signal; compiling it here first means the
# agents only load it, whichever tests run and in whatever order.
_STARTS_FORMATION_AGENTS = frozenset({'test_dds_formation', 'test_formation_agent_node',
                                      'test_lifecycle', 'test_parameters_live'})


@pytest.fixture(autouse=True, scope='module')
def _compiled_smoother_for_agents(request):
    if request.module.__name__.rpartition('.')[2] in _STARTS_FORMATION_AGENTS:
        from sdc_guidance.smoothing.path_integral import warm_up
        warm_up()
    yield
