"""The table store (sdc_guidance.policy.store): its key, one solve however many processes ask,
damaged entries, ``sdc-guidance tables list / prune`` and ``solve`` sharing it."""
import ast
import dataclasses
import fcntl
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from sdc_guidance.app.resources import config_file
from sdc_guidance.models.observation_loss import ObservationLossParameters
from sdc_guidance.models.tracking import TrackingParameters
from sdc_guidance.models.wind import WindW1Parameters
from sdc_guidance.policy import store as store_module
from sdc_guidance.policy.defaults import DEFAULT_TRACKING, default_tracking_table_path
from sdc_guidance.policy.store import SOLVER_SOURCES, TableStore, solver_version
from sdc_guidance.policy.table import PolicyTable, PolicyTableError

#: A tracking problem that solves in well under a second.
SMALL = TrackingParameters(n_r=41, n_phi=32, n_controls=11, control_penalty=1.0)


def test_key_is_the_problem_and_the_solver_options(tmp_path):
    store = TableStore(str(tmp_path))
    path = store.path(SMALL)
    name = os.path.basename(path)
    assert name.startswith('tracking-') and name.endswith(f'-{solver_version()}.npz')
    # an int where a float is meant is the same problem
    assert store.path(dataclasses.replace(SMALL, speed=10)) == path
    assert store.path(dataclasses.replace(SMALL, speed=10.5)) != path
    assert store.path(SMALL, {'tolerance': 1e-8}) != path
    assert store.path(SMALL, {'tolerance': 1e-6}) == path        # the default, said
    with pytest.raises(ValueError, match='unknown solver option'):
        store.path(SMALL, {'tolerence': 1e-6})
    loss = ObservationLossParameters(tracking=SMALL, tau_max=5.0)
    assert os.path.basename(store.path(loss)).startswith('observation-loss-')
    assert os.path.basename(store.path(WindW1Parameters())).startswith('wind-w1-')


def test_solver_sources_cover_every_module_a_solve_imports():
    """The solver version hashes SOLVER_SOURCES: a module a solve imports (at any depth,
    also inside functions) but missing from the list could change tables without a new
    version."""
    root = Path(store_module.__file__).resolve().parent.parent
    # not solver code, and not followed: the error classes, and the store itself (wind_law
    # reads the shipped tables from it)
    exempt = {'errors.py', 'policy/store.py'}
    seen, todo = set(), ['policy/solve.py', 'policy/wind_law.py', 'models/tracking.py',
                         'models/observation_loss.py', 'models/wind.py']
    while todo:
        rel = todo.pop()
        if rel in seen or rel in exempt:
            continue
        seen.add(rel)
        for node in ast.walk(ast.parse((root / rel).read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or '').startswith(
                    'sdc_guidance'):
                base = node.module.split('.')[1:]
                for alias in node.names:
                    for parts in (base + [alias.name], base):
                        candidate = '/'.join(parts) + '.py'
                        if parts and (root / candidate).is_file():
                            todo.append(candidate)
                            break
    missing = sorted(seen - set(SOLVER_SOURCES) - exempt)
    assert not missing, f'SOLVER_SOURCES lacks {missing}'
    assert all((root / name).is_file() for name in SOLVER_SOURCES)


def test_get_solves_once_then_finds_and_a_damaged_entry_is_solved_again(tmp_path):
    store = TableStore(str(tmp_path))
    said = []
    table, path = store.get(SMALL, log=said.append)
    assert any('solving tracking table' in line for line in said)
    assert path == store.path(SMALL) and os.path.isfile(path)
    assert table.parameters['n_r'] == 41 and table.solver['converged']
    assert [p.name for p in tmp_path.iterdir() if 'tmp' in p.name] == []
    said.clear()
    again, again_path = store.get(SMALL, log=said.append)
    assert again_path == path and said == [] and again.checksum() == table.checksum()
    Path(path).write_bytes(b'not a table')
    with pytest.raises(PolicyTableError):
        store.get(SMALL)
    assert not os.path.exists(path)                          # removed: the next get solves
    solved = store.get(SMALL)[0]      # a new solve (its metadata says when): the same law
    assert np.array_equal(solved.control, table.control)


def test_the_shipped_table_is_served_from_the_package(tmp_path):
    store = TableStore(str(tmp_path))
    assert store.find(DEFAULT_TRACKING) == default_tracking_table_path()
    assert store.get(DEFAULT_TRACKING)[1] == default_tracking_table_path()
    # other solver options are another table, which the package does not have
    assert store.find(DEFAULT_TRACKING, {'tolerance': 1e-8}) is None
    assert not tmp_path.exists() or list(tmp_path.iterdir()) == []


_GET = """
import sys
from sdc_guidance.models.tracking import TrackingParameters
from sdc_guidance.policy.store import TableStore
store = TableStore(sys.argv[1])
table, path = store.get(TrackingParameters(n_r=41, n_phi=32, n_controls=11,
                                           control_penalty=1.0),
                        log=lambda line: print('LOG', line, flush=True))
print('PATH', path, table.checksum(), flush=True)
"""


def _getter(directory) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-c', _GET, str(directory)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_process_waits_for_the_one_solving_and_does_not_solve_again(tmp_path):
    """Deterministic: this test holds the entry's lock (another solver at work), a second
    process asking for the table waits, and once the entry is written and the lock let go
    it reads it instead of solving."""
    store = TableStore(str(tmp_path))
    path = store.path(SMALL)
    table = TableStore(str(tmp_path / 'elsewhere')).get(SMALL)[0]
    os.makedirs(tmp_path, exist_ok=True)
    with open(path + '.lock', 'a') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        child = _getter(tmp_path)
        first = child.stdout.readline()
        assert first.startswith('LOG waiting for another process'), first
        time.sleep(0.3)                       # not needed for correctness: it still waits
        assert child.poll() is None
        table.save(path)
        fcntl.flock(lock, fcntl.LOCK_UN)
    out, err = child.communicate(timeout=120)
    assert child.returncode == 0, err
    assert 'solving' not in out
    assert out.split()[:3] == ['PATH', path, table.checksum()]


def test_two_processes_asking_at_once_solve_the_table_once(tmp_path):
    children = [_getter(tmp_path) for _ in range(2)]
    outs = [c.communicate(timeout=300) for c in children]
    assert [c.returncode for c in children] == [0, 0], [e for _, e in outs]
    solved = [o for o, _ in outs if 'LOG solving tracking table' in o]
    assert len(solved) == 1, outs
    answers = {tuple(o.split('PATH', 1)[1].split()) for o, _ in outs}
    assert len(answers) == 1                              # one path, one checksum
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith('.lock')) == \
        [os.path.basename(TableStore(str(tmp_path)).path(SMALL))]


def test_prune_removes_other_solver_versions_and_keeps_current_ones(tmp_path):
    store = TableStore(str(tmp_path))
    _, path = store.get(SMALL)
    stale = path.replace(f'-{solver_version()}.npz', '-00000000.npz')
    PolicyTable.load(path).save(stale)
    entries = store.entries()
    assert [(e.path, e.current) for e in sorted(entries, key=lambda e: e.current)] == \
        [(stale, False), (path, True)]
    assert entries[0].parameters['nominal_distance'] == 50.0
    assert store.prune(older_than_days=1.0) == []            # written just now
    assert [e.path for e in store.prune()] == [stale]
    assert [e.path for e in store.entries()] == [path]
    assert [e.path for e in store.prune(everything=True)] == [path]
    assert store.entries() == []


def _cli(*args, store):
    return subprocess.run([sys.executable, '-m', 'sdc_guidance.app.cli', *args],
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, 'SDC_GUIDANCE_TABLE_STORE': str(store)})


def test_solve_stores_its_table_and_a_second_solve_is_instant(tmp_path):
    config = yaml.safe_load(open(config_file('tracking_solve.yaml')))
    config['parameters'].update(n_r=41, n_phi=32, n_controls=11, control_penalty=1.0)
    (tmp_path / 'small.yaml').write_text(yaml.safe_dump(config))
    store = tmp_path / 'store'
    first = _cli('solve', 'tracking', '--config', str(tmp_path / 'small.yaml'), '--output',
                 str(tmp_path / 'a.npz'), store=store)
    assert first.returncode == 0, first.stderr
    stored = TableStore(str(store)).path(SMALL)
    assert f'stored at {stored}' in first.stdout
    second = _cli('solve', 'tracking', '--config', str(tmp_path / 'small.yaml'), '--output',
                  str(tmp_path / 'b.npz'), store=store)
    assert second.returncode == 0, second.stderr
    assert f'the table store had it ({stored})' in second.stdout
    assert PolicyTable.load(tmp_path / 'b.npz').checksum() == \
        PolicyTable.load(tmp_path / 'a.npz').checksum()
    listed = _cli('tables', 'list', store=store)
    assert listed.returncode == 0, listed.stderr
    lines = listed.stdout.splitlines()
    assert lines[0] == f'table store {store}: 1 table(s), solver version {solver_version()}'
    assert os.path.basename(stored) in lines[1] and 'current' in lines[1]
    assert 'nominal_distance=50' in lines[1]
    kept = _cli('tables', 'prune', store=store)
    assert kept.stdout.startswith('removed 0 table(s)') and os.path.isfile(stored)
    gone = _cli('tables', 'prune', '--all', store=store)
    assert gone.stdout.startswith('removed 1 table(s)') and not os.path.exists(stored)
    bad = _cli('tables', 'prune', '--older-than', '-1', store=store)
    assert bad.returncode == 2 and 'Traceback' not in bad.stderr
