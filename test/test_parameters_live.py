"""Every parameter of every node applies live or is read-only; none is accepted and ignored.

Each node runs in this process under an executor; a separate client node reaches it only
through its parameter services (``~/list_parameters``, ``~/describe_parameters``,
``~/get_parameters``, ``~/set_parameters_atomically``), as ``ros2 param set`` does.  For every
parameter the node lists: a read-only one must be refused with a reason; any other must have
a probe below, and its set must succeed and show its effect on the object that uses it
(the law, a gate, a timer's period, the clock, or the parameter dict the code reads at use
time).  A parameter added to a node without either fails this test.
"""
import dataclasses
import math

import pytest
import rclpy
from rcl_interfaces.srv import (DescribeParameters, GetParameters, ListParameters,
                                SetParametersAtomically)
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from ros_helpers import spin_until
from sdc_guidance.policy.defaults import load_default_tracking_table

MS = 1_000_000


def _period_s(timer) -> float:
    return timer.timer_period_ns * 1e-9


def _table_copy(path, **parameters) -> str:
    """The default tracking table saved again, claiming to be solved for ``parameters``: a
    table that "matches" other speeds etc. (the controls are the default's)."""
    table, _ = load_default_tracking_table()
    copy = dataclasses.replace(table, parameters={**table.parameters, **parameters})
    return copy.save(path)


class ParameterClient:
    """Talks to one node through its parameter services only."""

    def __init__(self, context, executor, target: str):
        self.node = rclpy.create_node('param_client', context=context)
        self.executor = executor
        executor.add_node(self.node)
        self.clients = {name: self.node.create_client(srv, f'/{target}/{name}') for name, srv in
                        (('list_parameters', ListParameters),
                         ('describe_parameters', DescribeParameters),
                         ('get_parameters', GetParameters),
                         ('set_parameters_atomically', SetParametersAtomically))}
        assert spin_until(executor, lambda: all(c.service_is_ready()
                                                for c in self.clients.values()), 15.0), \
            f'parameter services of {target} not discovered'

    def call(self, name, request):
        future = self.clients[name].call_async(request)
        assert spin_until(self.executor, future.done, 30.0), f'{name} timed out'
        return future.result()

    def names(self) -> list[str]:
        return list(self.call('list_parameters', ListParameters.Request()).result.names)

    def describe(self, names):
        return self.call('describe_parameters', DescribeParameters.Request(names=names)).descriptors

    def get(self, name):
        value = self.call('get_parameters', GetParameters.Request(names=[name])).values[0]
        return Parameter.from_parameter_msg(
            rclpy.parameter.ParameterMsg(name=name, value=value))

    def set(self, values: dict):
        msgs = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        return self.call('set_parameters_atomically',
                         SetParametersAtomically.Request(parameters=msgs)).result

    def set_same(self, name):
        """Set ``name`` to its current value (whatever its type)."""
        return self.call('set_parameters_atomically', SetParametersAtomically.Request(
            parameters=[self.get(name).to_parameter_msg()])).result

    def destroy(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()


# ---------------------------------------------------------------------------- the nodes
# Each case: factory(context, tmp_path) -> node, and {parameter: (request, effect)} for the
# live parameters, applied in this order; effect(node) must hold after the request.

def _tracker(tmp_path):
    from sdc_guidance.nodes.tracker import TrackerNode
    copy = _table_copy(tmp_path / 'copy.npz')
    fast = _table_copy(tmp_path / 'fast.npz', speed=12.0)
    far = _table_copy(tmp_path / 'far.npz', nominal_distance=60.0)
    slow_turn = _table_copy(tmp_path / 'slow_turn.npz', max_turn_rate=0.8)
    live = {
        'policy_table': ({'policy_table': copy}, lambda n: n.table_path == copy
                         and n.controller.law is n.law and n.law.table.checksum() is not None),
        'interpolation': ({'interpolation': 'nearest'},
                          lambda n: n.controller.law.interpolation == 'nearest'),
        'speed': ({'policy_table': fast, 'speed': 12.0},
                  lambda n: n.law.table.parameters['speed'] == 12.0
                  and n.controller.waiting_turn_rate == pytest.approx(12.0 / 50.0)),
        'nominal_distance': ({'policy_table': far, 'nominal_distance': 60.0, 'speed': 10.0},
                             lambda n: n.controller.waiting_turn_rate == pytest.approx(10 / 60)),
        'max_turn_rate': ({'policy_table': slow_turn, 'max_turn_rate': 0.8,
                           'nominal_distance': 50.0},
                          lambda n: n.controller.law.max_turn_rate == 0.8),
        'frame_id': ({'frame_id': 'odom'}, lambda n: n.odom_gate.frame_id == 'odom'
                     and n.observation_gate.frame_id == 'odom'),
        'max_observation_age': ({'max_observation_age': 2.5},
                                lambda n: n.observation_gate.max_age == 2.5),
        'max_odom_age': ({'max_odom_age': 0.25}, lambda n: n.odom_gate.max_age == 0.25),
        'diagnostics_period': ({'diagnostics_period': 0.25},
                               lambda n: _period_s(n.diag_timer) == pytest.approx(0.25)),
        'lost_after': ({'lost_after': 2.0}, lambda n: n.params['lost_after'] == 2.0),
        'update_rule': ({'update_rule': 'self_triggered', 'policy_table': '',
                         'max_turn_rate': 1.0},
                        lambda n: n.controller.trigger is not None),
        'trigger_tolerance': ({'trigger_tolerance': 50.0},
                              lambda n: n.controller.trigger.tolerance == 50.0),
        'max_update_interval': ({'max_update_interval': 2.0},
                                lambda n: n.controller.max_update_interval == 2.0
                                and n.controller.trigger.horizon == 2.0),
        'observation_wait': ({'observation_wait': 0.2},
                             lambda n: _period_s(n.wait_timer) == pytest.approx(0.2)),
        'use_sim_time': ({'use_sim_time': True}, lambda n: n.get_clock().ros_time_is_active),
    }
    return TrackerNode, [], live


CASES = {'tracker': _tracker}


@pytest.mark.parametrize('name', sorted(CASES))
def test_every_parameter_is_live_or_read_only(ros_context, tmp_path, name):
    factory, overrides, live = CASES[name](tmp_path)
    node = factory(context=ros_context, parameter_overrides=overrides)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    client = ParameterClient(ros_context, executor, node.get_fully_qualified_name().lstrip('/'))
    try:
        names = client.names()
        assert names, 'no parameters listed'
        descriptors = dict(zip(names, client.describe(names)))
        read_only = sorted(n for n, d in descriptors.items() if d.read_only)
        unclassified = sorted(set(names) - set(read_only) - set(live))
        assert not unclassified, f'{name}: neither read-only nor live (no probe): {unclassified}'
        both = sorted(set(read_only) & set(live))
        assert not both, f'{name}: read-only but listed as live: {both}'
        assert not set(live) - set(names), f'{name}: probes for undeclared {set(live) - set(names)}'
        for parameter in read_only:
            result = client.set_same(parameter)
            assert not result.successful, f'{name}: read-only {parameter} was accepted'
            assert 'read-only' in result.reason and parameter in result.reason, result.reason
        for parameter, (request, effect) in live.items():
            result = client.set(request)
            assert result.successful, f'{name}: {parameter} {request} refused: {result.reason}'
            for key, value in request.items():
                assert client.get(key).value == value
            assert effect(node), f'{name}: {parameter} {request} accepted without effect'
    finally:
        client.destroy()
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()


def test_tracker_table_swap_moves_speed_and_a_mismatch_is_refused(ros_context, tmp_path):
    """Observable over DDS: the commanded speed follows a live table swap; a speed that no
    table matches, or a table for another problem, is refused naming the parameter and
    changes nothing."""
    from test_tracker_node import Harness
    h = Harness(ros_context)
    client = ParameterClient(ros_context, h.executor, 'tracker')
    try:
        h.send_observation(0.0, 0.0)
        assert spin_until(h.executor, lambda: h.tracker.controller.target is not None)
        h.send_odom(-60.0, 5.0, 1.2, stamp=h.now())
        assert h.settle(1)
        assert h.commands[-1].twist.linear.x == 10.0
        refused = client.set({'speed': 12.0})
        assert not refused.successful and "'policy_table'" in refused.reason \
            and 'speed' in refused.reason, refused.reason
        assert client.get('speed').value == 10.0 and h.tracker.params['speed'] == 10.0
        law = h.tracker.law
        fast = _table_copy(tmp_path / 'fast.npz', speed=12.0)
        assert client.set({'policy_table': fast, 'speed': 12.0}).successful
        assert h.tracker.law is not law
        h.send_odom(-60.0, 5.0, 1.2, stamp=h.now())
        assert h.settle(2)
        assert h.commands[-1].twist.linear.x == 12.0
        nearest = client.set({'interpolation': 'nearest'})
        assert nearest.successful
        bad = client.set({'diagnostics_period': -1.0})
        assert not bad.successful and 'diagnostics_period' in bad.reason
        assert _period_s(h.tracker.diag_timer) == pytest.approx(1.0)
    finally:
        client.destroy()
        h.destroy()
