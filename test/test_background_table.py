"""A table made in the background (policy/background.py) and the problem a node's parameters
ask for (policy/table_problem.py); ROS-free."""
import dataclasses
import os
import subprocess
import sys
import time

import pytest

from sdc_guidance.errors import ParameterError
from sdc_guidance.models.tracking import TrackingParameters
from sdc_guidance.policy.background import BackgroundTable, SolveFailed
from sdc_guidance.policy.defaults import BUILTIN_LOSS_TABLES, DEFAULT_TRACKING
from sdc_guidance.policy.store import TableStore
from sdc_guidance.policy.table_problem import (base_problem, identified_values,
                                               tracking_problem_for, wind_problem_for)

SMALL = TrackingParameters(n_r=41, n_phi=32, n_controls=11, control_penalty=1.0)
TIMEOUT_S = 120.0


def _wait(job):
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline:
        done = job.poll()
        if done is not None:
            return done
        time.sleep(0.02)
    raise AssertionError('the background table did not come')


def _gone(pid, timeout=10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.02)
    return False


def test_a_missing_table_is_solved_in_a_child_and_a_stored_one_read_without(tmp_path):
    store = TableStore(str(tmp_path))
    job = BackgroundTable(SMALL, store)
    assert job.pid is not None and job.pid != os.getpid()
    done = _wait(job)
    assert done.solved and done.path == store.path(SMALL)
    assert done.table.parameters['n_r'] == 41
    assert job._process.returncode == 0 and not job.solving        # reaped
    again = BackgroundTable(SMALL, store)
    assert again.pid is None                                        # no child
    found = _wait(again)
    assert not found.solved and found.path == done.path


def test_cancel_kills_the_child_and_a_failure_says_why(tmp_path):
    job = BackgroundTable(dataclasses.replace(SMALL, n_r=161, n_phi=128), TableStore(
        str(tmp_path)))
    pid = job.pid
    job.cancel()
    assert job._process.returncode is not None and _gone(pid)
    assert job.poll() is None
    assert not os.path.exists(job.store.path(job.params))
    blocked = tmp_path / 'a_file'
    blocked.write_text('')
    failing = BackgroundTable(SMALL, TableStore(str(blocked / 'store')))
    with pytest.raises(SolveFailed, match='a_file'):
        _wait(failing)


_PARENT = """
import dataclasses, sys
from sdc_guidance.models.tracking import TrackingParameters
from sdc_guidance.policy.background import BackgroundTable
from sdc_guidance.policy.store import TableStore
job = BackgroundTable(TrackingParameters(target_noise=4.0), TableStore(sys.argv[1]))
print(job.pid, flush=True)
sys.stdin.readline()
"""


def test_the_child_ends_with_its_parent(tmp_path):
    """A parent killed without any clean-up (SIGKILL) leaves no solver behind."""
    parent = subprocess.Popen([sys.executable, '-c', _PARENT, str(tmp_path / 'store')],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    child = int(parent.stdout.readline())
    assert not _gone(child, timeout=0.5)                       # solving
    parent.kill()
    parent.wait(timeout=10)
    assert _gone(child), 'the solver outlived its parent'


def test_the_problem_of_the_base_tables_own_values_is_the_base_tables():
    base = DEFAULT_TRACKING.to_dict()
    own = identified_values('tracking', base)
    assert own == {'speed': 10.0, 'nominal_distance': 50.0, 'max_turn_rate': 1.0,
                   'target_noise': 5.0, 'loss_rate': 0.0}
    assert tracking_problem_for('tracking', base, own) == DEFAULT_TRACKING
    assert base_problem('tracking', base) == DEFAULT_TRACKING


def test_the_problem_follows_the_parameters():
    base = DEFAULT_TRACKING.to_dict()
    own = identified_values('tracking', base)
    closer = tracking_problem_for('tracking', base, {**own, 'nominal_distance': 35.0})
    assert (closer.nominal_distance, closer.r_min, closer.r_max, closer.n_r) == \
        (35.0, 10.0, 90.0, 161)
    farther = tracking_problem_for('tracking', base, {**own, 'nominal_distance': 70.0})
    assert farther.r_max == 110.0 and farther.n_r == 201            # the 40-m margin, 0.5 m
    fast = tracking_problem_for('tracking', base, {**own, 'speed': 12.0,
                                                   'max_turn_rate': 0.8})
    assert fast.r_min == pytest.approx(15.0) and fast.n_r == 151
    assert fast.max_turn_rate == pytest.approx(0.8)
    calm = tracking_problem_for('tracking', base, {**own, 'target_noise': 1.0})
    assert calm == dataclasses.replace(DEFAULT_TRACKING, target_noise=1.0)
    # the shipped table with the built-in's loss model asks for exactly the built-in table
    lossy = tracking_problem_for('tracking', base, {**own, 'loss_rate': 0.01,
                                                    'recovery_rate': 0.1})
    assert lossy == BUILTIN_LOSS_TABLES['observation_loss_0.01_0.1']
    with pytest.raises(ParameterError, match="'nominal_distance'.*smallest turn"):
        tracking_problem_for('tracking', base, {**own, 'nominal_distance': 8.0})


def test_the_wind_problem_follows_the_parameters():
    from sdc_guidance.models.wind import WindW1Parameters
    base = dataclasses.asdict(WindW1Parameters())
    values = identified_values('wind_w1', base)
    assert wind_problem_for('wind_w1', base, values) == WindW1Parameters()
    gusty = wind_problem_for('wind_w1', base, {**values, 'wind_intensity': 0.3})
    assert gusty == WindW1Parameters(wind_intensity=0.3)
    with pytest.raises(ParameterError, match="parameter '"):
        wind_problem_for('wind_w1', base, {**values, 'speed': -1.0})
