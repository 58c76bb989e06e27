"""The tracker re-solves its table live (nodes/table_resolve.py) over real DDS: a parameter
that identifies the table is accepted, the node keeps answering every odometry with the table
in force while a child process solves, then swaps at the documented point (the first odometry
stamped at or after the moment the table was ready); a second change supersedes the first; a
failed solve keeps the table and puts the parameter back; and the target-noise estimate
re-solves for the target with ``adapt_to_target``.

Each test has a table store of its own (``SDC_GUIDANCE_TABLE_STORE``), so its solves happen.
"""
import math
import time
import os

import numpy as np
import pytest
from rcl_interfaces.msg import ParameterEvent
from rclpy.parameter import Parameter

from ros_helpers import spin_until
from sdc_guidance.models.geometry import relative_state
from sdc_guidance.policy.store import TableStore
from sdc_guidance.policy.table_problem import tracking_problem_for
from sdc_guidance.policy.tracking_law import TrackingLaw
from test_parameters_live import ParameterClient
from test_tracker_node import Harness

#: Generous: a child process imports numpy/scipy/numba and solves the 161 x 128 table
#: (about 0.6 s) at nice +10 on a shared machine.
SOLVE_TIMEOUT_S = 120.0
#: Odometry is stamped when sent: a child solving beside the test must not make a message
#: stale on arrival (0.5 s by default) by slowing its delivery; staleness is not under test.
LIFTED_ODOM_AGE = Parameter('max_odom_age', value=60.0)
#: 42 m from the target, tangent: the 50-m table turns out, the 35-m table in.
STATE = (-42.0, 0.0, math.pi / 2)


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.setenv('SDC_GUIDANCE_TABLE_STORE', str(tmp_path / 'store'))
    return TableStore(str(tmp_path / 'store'))


def _values(diagnostics):
    return {kv.key: kv.value for array in diagnostics[-1:] for status in array.status
            for kv in status.values}


def _see_target(h):
    """A sighting of the target at the origin, sent again until the tracker has it (a
    first message may go before the reader has matched the writer)."""
    for _ in range(10):
        h.send_observation(0.0, 0.0)
        if spin_until(h.executor, lambda: h.tracker.controller.target is not None, 1.0):
            return
    raise AssertionError('the tracker never saw the target')


def _command_of(law, x, y, yaw):
    r, phi = relative_state(x, y, yaw, 0.0, 0.0)
    return float(law.command(r, phi)[0])


def test_nominal_distance_resolves_in_the_background_and_swaps_at_the_next_odometry(
        ros_context, store):
    h = Harness(ros_context, [Parameter('diagnostics_period', value=0.1), LIFTED_ODOM_AGE])
    client = ParameterClient(ros_context, h.executor, 'tracker')
    try:
        _see_target(h)
        before, before_path = h.tracker.law, h.tracker.table_path
        result = client.set({'nominal_distance': 35.0})
        assert result.successful, result.reason
        assert client.get('nominal_distance').value == 35.0
        job = h.tracker.tables.job
        assert job is not None and job.background.pid is not None     # a child solves
        assert spin_until(h.executor, lambda: _values(h.diagnostics).get('table_state') in
                          ('solving', 'loading', 'ready'))
        v = _values(h.diagnostics)
        assert v['solving_for'] == 'nominal_distance=35.0'
        assert 'nominal_distance=50' in v['table_parameters']
        # every odometry answered with the 50-m table while the child solves
        answered = 0
        deadline = time.monotonic() + SOLVE_TIMEOUT_S     # wall time the child may take
        while h.tracker.tables.job is not None and h.tracker.tables.job.staged is None:
            assert time.monotonic() < deadline, 'not ready in time'
            h.send_odom(*STATE, stamp=h.now())
            answered += 1
            assert h.settle(answered), 'an odometry was not answered during the solve'
            assert h.commands[-1].twist.angular.z == pytest.approx(
                _command_of(before, *STATE), abs=1e-12)
        assert answered >= 1
        ready_at = h.tracker.tables.job.ready_at
        # the swap: the first odometry stamped at or after ready_at
        stamp = max(h.now(), ready_at)
        h.send_odom(*STATE, stamp=stamp)
        assert h.settle(answered + 1)
        law = h.tracker.law
        assert law is not before and law.table.parameters['nominal_distance'] == 35.0
        problem = tracking_problem_for('tracking', before.table.parameters, {
            'speed': 10.0, 'nominal_distance': 35.0, 'max_turn_rate': 1.0,
            'target_noise': 5.0, 'loss_rate': 0.0})
        assert h.tracker.table_path == store.path(problem)
        assert h.commands[-1].twist.angular.z == pytest.approx(
            _command_of(TrackingLaw(law.table, 'linear', 1.0), *STATE), abs=1e-12)
        assert h.commands[-1].twist.angular.z != pytest.approx(
            _command_of(before, *STATE), abs=1e-6)
        assert h.tracker.controller.waiting_turn_rate == pytest.approx(10.0 / 35.0)
        assert spin_until(h.executor, lambda: _values(h.diagnostics).get('table_swaps') == '1')
        v = _values(h.diagnostics)
        assert v['table_state'] == 'in force' and 'nominal_distance=35' in v['table_parameters']
        assert abs(int(v['table_since_ns']) - stamp * 1e9) < 2     # its stamp, ns
        # set back: the base (shipped) table answers at once, no solve
        assert client.set({'nominal_distance': 50.0}).successful
        assert h.tracker.tables.job is None and h.tracker.table_path == before_path
        assert h.tracker.law.table.checksum() == before.table.checksum()
        h.send_odom(*STATE, stamp=h.now())
        assert h.settle(answered + 2)
        assert h.commands[-1].twist.angular.z == pytest.approx(_command_of(before, *STATE),
                                                               abs=1e-12)
    finally:
        client.destroy()
        h.destroy()


def test_a_second_change_supersedes_the_first_and_commands_carry_speed_and_limit(
        ros_context, store):
    h = Harness(ros_context)
    client = ParameterClient(ros_context, h.executor, 'tracker')
    try:
        _see_target(h)
        assert client.set({'speed': 12.0}).successful
        first = h.tracker.tables.job.background
        assert first.pid is not None
        assert client.set({'max_turn_rate': 0.8}).successful
        second = h.tracker.tables.job
        assert second.background is not first and second.values['speed'] == 12.0 \
            and second.values['max_turn_rate'] == 0.8
        assert first._process.poll() is not None            # killed and reaped
        with pytest.raises(ProcessLookupError):
            os.kill(first.pid, 0)
        assert spin_until(h.executor, lambda: h.tracker.tables.job is not None and
                          h.tracker.tables.job.staged is not None, SOLVE_TIMEOUT_S)
        # set while the table waits for its swap point: it applies to the new table too
        assert client.set({'interpolation': 'nearest'}).successful
        assert h.tracker.tables.job is not None and h.tracker.tables.job.staged is not None
        # the commands until the swap carry the speed of the table in force
        h.send_odom(-60.0, 5.0, 1.2, stamp=h.tracker.tables.job.ready_at - 1e-3)
        assert h.settle(1) and h.commands[-1].twist.linear.x == 10.0
        for i, (x, y, yaw) in enumerate([(-60.0, 5.0, 1.2), (-20.0, 3.0, -2.0),
                                          (-14.0, 0.5, 2.9)]):
            h.send_odom(x, y, yaw, stamp=max(h.now(), h.tracker.tables.job.ready_at
                                             if h.tracker.tables.job else 0.0))
            assert h.settle(2 + i)
            assert h.commands[-1].twist.linear.x == 12.0
            assert abs(h.commands[-1].twist.angular.z) <= 0.8 + 1e-12
        table = h.tracker.law.table
        assert h.tracker.law.interpolation == 'nearest'
        assert table.parameters['speed'] == 12.0
        assert table.parameters['r_min'] == pytest.approx(15.0)     # v / u_max
    finally:
        client.destroy()
        h.destroy()


def test_a_failed_solve_keeps_the_table_and_puts_the_parameter_back(ros_context, tmp_path,
                                                                    monkeypatch):
    blocked = tmp_path / 'a_file'
    blocked.write_text('')
    # the store's directory cannot be made: the child's solve fails
    monkeypatch.setenv('SDC_GUIDANCE_TABLE_STORE', str(blocked / 'store'))
    h = Harness(ros_context, [Parameter('diagnostics_period', value=0.1), LIFTED_ODOM_AGE])
    events = []
    h.peer.create_subscription(ParameterEvent, '/parameter_events', events.append, 100)
    client = ParameterClient(ros_context, h.executor, 'tracker')
    try:
        before = h.tracker.law
        assert client.set({'target_noise': 2.0}).successful
        assert spin_until(h.executor, lambda: h.tracker.tables.job is None, SOLVE_TIMEOUT_S)
        assert h.tracker.law is before
        assert client.get('target_noise').value == 5.0
        assert 'the table was not made' in h.tracker.tables.failure

        def restored():
            return any(e.node == '/tracker' and any(
                p.name == 'target_noise' and p.value.double_value == 5.0
                for p in e.changed_parameters) for e in events)
        assert spin_until(h.executor, restored), 'no parameter event of the value in force'
        assert spin_until(h.executor, lambda: 'the table was not made' in
                          _values(h.diagnostics).get('table_failure', ''))
        # refused at once: no table can be solved for a standoff inside the smallest turn
        refused = client.set({'nominal_distance': 5.0})
        assert not refused.successful and "'nominal_distance'" in refused.reason
        assert h.tracker.tables.job is None
    finally:
        client.destroy()
        h.destroy()


def test_adapt_to_target_measures_a_calm_target_and_resolves_for_it(ros_context, store):
    """A sigma = 1 target at 20 Hz: once the estimate's interval is outside the band of the
    shipped table (sigma 5, band [4, 6.25]) the tracker sets target_noise to the estimate
    and re-solves.  300 triples give a standard error of 4.2 %: 25 % is 6 of them."""
    h = Harness(ros_context, [Parameter('adapt_to_target', value=True),
                              Parameter('max_observation_age', value=1000.0),
                              Parameter('diagnostics_period', value=0.1), LIFTED_ODOM_AGE])
    client = ParameterClient(ros_context, h.executor, 'tracker')
    try:
        rng = np.random.default_rng(11)
        t0 = h.now() - 40.0
        x = y = 0.0
        n = 600                                        # 30 s of sightings
        for i in range(n):
            x += rng.normal(0.0, math.sqrt(0.05))
            y += rng.normal(0.0, math.sqrt(0.05))
            # the first may go before the reader matched the writer: sent until taken
            for _ in range(10 if i == 0 else 1):
                h.send_observation(x, y, stamp=t0 + 0.05 * i)
                if spin_until(h.executor, lambda: h.tracker.noise.estimator.latest[0] >=
                              t0 + 0.05 * i - 1e-6, 1.0 if i == 0 else 10.0):
                    break
            else:
                raise AssertionError(f'sighting {i} not taken')
        assert client.get('target_noise').value == pytest.approx(
            float(h.tracker.params['target_noise']))
        assert h.tracker.noise.adaptations == 1
        sigma = h.tracker.params['target_noise']
        assert 0.75 <= sigma <= 1.25
        assert spin_until(h.executor, lambda: h.tracker.tables.job is None or
                          h.tracker.tables.job.staged is not None, SOLVE_TIMEOUT_S)
        e = h.tracker.noise.estimator.estimate()
        assert abs(e.sigma[0] - 1.0) < 0.25 and e.low[0] < 1.0 < e.high[0]
        v = _values(h.diagnostics)
        assert abs(float(v['target_noise_estimate']) - 1.0) < 0.25
        assert float(v['target_noise_low']) < float(v['target_noise_high'])
        assert v['target_noise_adaptations'] == '1'
    finally:
        client.destroy()
        h.destroy()


def test_the_loss_model_resolves_to_an_observation_loss_table(ros_context, loss_tables):
    """loss_rate 0.01 with recovery_rate 0.1 set on the shipped table asks for the
    observation-loss (r, phi, tau) problem -- exactly the built-in table's, which the
    session's store has (``loss_tables``), so the job only loads it; it commands from the
    swap, and setting loss_rate back to 0 puts the shipped table back at once."""
    h = Harness(ros_context)
    client = ParameterClient(ros_context, h.executor, 'tracker')
    try:
        _see_target(h)
        before, before_path = h.tracker.law, h.tracker.table_path
        assert before.table.grid.ndim == 2
        result = client.set({'loss_rate': 0.01, 'recovery_rate': 0.1})
        assert result.successful, result.reason
        assert h.tracker.tables.job is not None
        answered = 0
        deadline = time.monotonic() + SOLVE_TIMEOUT_S     # wall time the child may take
        while h.tracker.tables.job is not None and h.tracker.tables.job.staged is None:
            assert time.monotonic() < deadline, 'not ready in time'
            h.send_odom(*STATE, stamp=h.now())
            answered += 1
            assert h.settle(answered)
            assert h.tracker.law is before
        h.send_odom(*STATE, stamp=max(h.now(), h.tracker.tables.job.ready_at))
        assert h.settle(answered + 1)
        law = h.tracker.law
        expected = loss_tables['observation_loss_0.01_0.1']
        assert law.table.problem == 'tracking_observation_loss' and law.table.grid.ndim == 3
        assert law.table.checksum() == expected.checksum()
        assert h.tracker.tables.report()['table_parameters'].endswith(
            'loss_rate=0.01, recovery_rate=0.1')
        assert client.set({'loss_rate': 0.0}).successful
        assert h.tracker.tables.job is None and h.tracker.table_path == before_path
    finally:
        client.destroy()
        h.destroy()


def test_cleanup_ends_a_solve_and_its_child(ros_context, store):
    """A table being solved when the node is cleaned up: the child is killed and reaped,
    and the node configures again with the values asked for (solved at configure)."""
    h = Harness(ros_context)
    client = ParameterClient(ros_context, h.executor, 'tracker')
    try:
        assert client.set({'target_noise': 3.0}).successful
        job = h.tracker.tables.job
        assert job is not None and job.background.pid is not None
        h.tracker.trigger_deactivate()
        h.tracker.trigger_cleanup()
        assert h.tracker.tables is None and job.background._process.poll() is not None
        with pytest.raises(ProcessLookupError):
            os.kill(job.background.pid, 0)
        h.tracker.trigger_configure()
        assert h.tracker.law.table.parameters['target_noise'] == 3.0
        assert h.tracker.tables.job is None
    finally:
        client.destroy()
        h.destroy()
