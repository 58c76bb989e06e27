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
import sys

import pytest
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterValue
from rcl_interfaces.srv import (DescribeParameters, GetParameters, ListParameters,
                                SetParametersAtomically)
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from ros_helpers import spin_until
from sdc_guidance.nodes.managed import AUTOSTART, ManagedNode
from sdc_guidance.policy.defaults import load_default_tracking_table

MS = 1_000_000
#: Parameters rclpy declares on every node itself.
RCLPY_PARAMETERS = {'use_sim_time', 'start_type_description_service'}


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
        self.node = rclpy.create_node(f"param_client_{target.replace('/', '_')}",
                                      context=context)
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
        # a service is "ready" once its request topic matched; a response sent before the
        # response topic matched is lost, so ask again (every call here may be repeated)
        for _ in range(4):
            future = self.clients[name].call_async(request)
            if spin_until(self.executor, future.done, 5.0):
                return future.result()
        raise AssertionError(f'{name}: no response')

    def names(self) -> list[str]:
        return list(self.call('list_parameters', ListParameters.Request()).result.names)

    def describe(self, names):
        return self.call('describe_parameters', DescribeParameters.Request(names=names)).descriptors

    def get(self, name):
        value = self.call('get_parameters', GetParameters.Request(names=[name])).values[0]
        return Parameter.from_parameter_msg(ParameterMsg(name=name, value=value))

    def set(self, values: dict):
        msgs = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        return self.call('set_parameters_atomically',
                         SetParametersAtomically.Request(parameters=msgs)).result

    def set_same(self, name, type_):
        """Set ``name`` to its current value (whatever its type; one declared with a type but
        no value, e.g. an empty string array, to an empty value of that type ``type_``)."""
        values = self.call('get_parameters', GetParameters.Request(names=[name])).values
        value = values[0] if values else ParameterValue(type=type_)
        return self.call('set_parameters_atomically', SetParametersAtomically.Request(
            parameters=[ParameterMsg(name=name, value=value)])).result

    def destroy(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()


# ---------------------------------------------------------------------------- the nodes
# Each case: factory(context, tmp_path) -> node, and {parameter: (request, effect)} for the
# live parameters, applied in this order; effect(node) must hold after the request.

def _vehicle_io():
    """Live parameters of the state input and the command output
    (:mod:`sdc_guidance.nodes.vehicle_io` reads them at each message), probed through the
    functions that read them."""
    from builtin_interfaces.msg import Time
    from sdc_guidance.nodes.vehicle_io import velocity_command
    from sdc_guidance.vehicle_interface import world_state_frame

    def command(n):
        return velocity_command(n.params, Time(), 'body_frame', 0.0, 1.0, 0.0)
    return {
        'command_frame': ({'command_frame': 'world'},
                          lambda n: command(n).header.frame_id == n.params['frame_id']),
        'world_frame_alias': ({'world_frame_alias': 'base_link'}, lambda n: world_state_frame(
            'base_link', n.params['frame_id'], n.params['world_frame_alias'])
            == n.params['frame_id']),
        'twist_frame': ({'twist_frame': 'body'}, lambda n: n.params['twist_frame'] == 'body'),
        'body_frame_id': ({'body_frame_id': 'base_footprint'},
                          lambda n: n.params['body_frame_id'] == 'base_footprint'),
    }


def _solving(**values):
    """A tracker effect: a table for ``values`` is being made in the background."""
    def effect(node):
        job = node.tables.job
        return job is not None and all(job.values[k] == v for k, v in values.items())
    return effect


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
        # the parameters that identify the table: accepted, the table of the values asked
        # for is being made (test_tracker_resolve.py follows a solve to its swap); a request
        # naming a table solved for them puts it in force at once
        'speed': ({'speed': 12.0}, _solving(speed=12.0)),
        'nominal_distance': ({'nominal_distance': 60.0},
                             _solving(speed=12.0, nominal_distance=60.0)),
        'max_turn_rate': ({'max_turn_rate': 0.8},
                          _solving(speed=12.0, nominal_distance=60.0, max_turn_rate=0.8)),
        'target_noise': ({'target_noise': 2.0}, _solving(target_noise=2.0, speed=12.0)),
        'loss_rate': ({'loss_rate': 0.05}, _solving(loss_rate=0.05, target_noise=2.0)),
        'recovery_rate': ({'recovery_rate': 0.5}, _solving(loss_rate=0.05, recovery_rate=0.5)),
        'adapt_to_target': ({'adapt_to_target': True},
                            lambda n: n.params['adapt_to_target'] is True),
        'adapt_band': ({'adapt_band': 0.4}, lambda n: n.noise.report()['target_noise_band']
                       == '[{:.4g}, {:.4g}]'.format(
                           n.tables.in_force.values['target_noise'] / 1.4,
                           n.tables.in_force.values['target_noise'] * 1.4)),
        'noise_window': ({'noise_window': 10.0}, lambda n: n.noise.estimator.window == 10.0),
        # a table solved for the values: in force at once, no solve
        'speed (a table for it)': ({'policy_table': fast, 'speed': 12.0},
                                   lambda n: n.law.table.parameters['speed'] == 12.0
                                   and n.tables.job is None
                                   and n.controller.waiting_turn_rate == pytest.approx(0.24)),
        'nominal_distance (a table for it)': (
            {'policy_table': far, 'nominal_distance': 60.0, 'speed': 10.0},
            lambda n: n.controller.waiting_turn_rate == pytest.approx(10 / 60)
            and n.tables.job is None),
        'max_turn_rate (a table for it)': (
            {'policy_table': slow_turn, 'max_turn_rate': 0.8, 'nominal_distance': 50.0},
            lambda n: n.controller.law.max_turn_rate == 0.8 and n.tables.job is None),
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
        'pair_observations': ({'pair_observations': True},
                              lambda n: n.params['pair_observations'] is True),
        'use_sim_time': ({'use_sim_time': True}, lambda n: n.get_clock().ros_time_is_active),
    }
    live.update(_vehicle_io())
    # a detector's reports, so that pairing can be switched on
    return TrackerNode, [Parameter('observation_type', value='pose_array')], live


def _wind_copy(path, model, **parameters) -> str:
    """The shipped wind table of ``model`` saved again, claiming ``parameters``."""
    from sdc_guidance.nodes.wind_guidance import default_wind_table_path
    from sdc_guidance.policy.table import PolicyTable
    table = PolicyTable.load(default_wind_table_path(model))
    return dataclasses.replace(table, parameters={**table.parameters, **parameters}).save(path)


def _wind_guidance(tmp_path):
    from sdc_guidance.nodes.wind_guidance import WindGuidanceNode
    from sdc_guidance.policy.wind_law import AnalyticWindLaw
    marked = _wind_copy(tmp_path / 'marked.npz', 'wind_w2', copy=1.0)

    def w2(name, value):
        return _wind_copy(tmp_path / f'{name}.npz', 'wind_w2', **{name: value})

    def table(name, value):
        return lambda n: n.law.table.parameters[name] == value
    live = {
        'law': ({'law': 'gpp'}, lambda n: isinstance(n.law, AnalyticWindLaw)
                and n.law.name == 'gpp'),
        'wind_model': ({'law': 'table', 'wind_model': 'w2'},
                       lambda n: n.law.table.problem == 'wind_w2' and n.needs_wind
                       and n.wind_sub is not None),
        'policy_table': ({'policy_table': marked}, table('copy', 1.0)),
        'interpolation': ({'interpolation': 'linear'},
                          lambda n: n.law.interpolation == 'linear'),
        'speed': ({'policy_table': w2('speed', 2.0), 'speed': 2.0}, table('speed', 2.0)),
        'min_turn_radius': ({'policy_table': w2('min_turn_radius', 2.0), 'speed': 1.0,
                             'min_turn_radius': 2.0}, table('min_turn_radius', 2.0)),
        'target_radius': ({'policy_table': w2('target_radius', 0.2), 'min_turn_radius': 1.0,
                           'target_radius': 0.2}, table('target_radius', 0.2)),
        'wind_speed': ({'policy_table': w2('wind_speed', 0.7), 'target_radius': 0.1,
                        'wind_speed': 0.7}, table('wind_speed', 0.7)),
        'direction_intensity': ({'policy_table': w2('direction_intensity', 0.2),
                                 'wind_speed': 0.5, 'direction_intensity': 0.2},
                                table('direction_intensity', 0.2)),
        'wind_intensity': ({'wind_model': 'w1', 'direction_intensity': 0.1,
                            'policy_table': _wind_copy(tmp_path / 'w1.npz', 'wind_w1',
                                                       wind_intensity=0.2),
                            'wind_intensity': 0.2},
                           lambda n: n.law.table.problem == 'wind_w1'
                           and n.law.table.parameters['wind_intensity'] == 0.2),
        # alone, each re-solves in the background (test_wind_resolve.py follows a swap)
        'speed (re-solve)': ({'speed': 1.5}, _solving(speed=1.5)),
        'min_turn_radius (re-solve)': ({'min_turn_radius': 1.2}, _solving(min_turn_radius=1.2)),
        'target_radius (re-solve)': ({'target_radius': 0.15}, _solving(target_radius=0.15)),
        'wind_intensity (re-solve)': ({'wind_intensity': 0.15}, _solving(wind_intensity=0.15)),
        'wind_speed (re-solve)': ({'wind_model': 'w2', 'policy_table': '', 'wind_speed': 0.6},
                                  _solving(wind_speed=0.6, wind_model='w2')),
        'direction_intensity (re-solve)': ({'direction_intensity': 0.2},
                                           _solving(direction_intensity=0.2, wind_speed=0.6)),
        'adapt_to_wind': ({'adapt_to_wind': True}, lambda n: n.params['adapt_to_wind']),
        'adapt_band': ({'adapt_band': 0.4}, lambda n: n.wind_watch.rule().band == 0.4),
        'wind_window': ({'wind_window': 10.0}, lambda n: n.wind_watch.estimator.window == 10.0),
        'command_rate': ({'command_rate': 5.0},
                         lambda n: _period_s(n.command_timer) == pytest.approx(0.2)),
        'frame_id': ({'frame_id': 'odom'}, lambda n: {g.frame_id for g in (
            n.odom_gate, n.goal_gate, n.wind_gate)} == {'odom'}),
        'max_odom_age': ({'max_odom_age': 0.25}, lambda n: n.odom_gate.max_age == 0.25),
        'max_wind_age': ({'max_wind_age': 2.0}, lambda n: n.wind_gate.max_age == 2.0),
        'diagnostics_period': ({'diagnostics_period': 0.25},
                               lambda n: _period_s(n.diag_timer) == pytest.approx(0.25)),
        'use_sim_time': ({'use_sim_time': True}, lambda n: n.get_clock().ros_time_is_active),
    }
    live.update(_vehicle_io())
    return WindGuidanceNode, [], live


def _self_trigger(tmp_path):
    from sdc_guidance.nodes.self_trigger import SelfTriggerNode

    def constant(name, value):
        return lambda n: getattr(n.rule_params, name) == value and n.rule.params is n.rule_params
    live = {
        'rule': ({'rule': 'cd'}, lambda n: n.rule.theorem == 'cd'),
        'placement': ({'placement': 'inside'}, constant('placement', 'inside')),
        'K': ({'K': 0.5}, constant('K', 0.5)),
        'L_m': ({'L_m': 2.0}, constant('L_m', 2.0)),
        'theta': ({'theta': 0.01}, constant('theta', 0.01)),
        'd_alpha': ({'d_alpha': 0.5}, constant('d_alpha', 0.5)),
        'k1': ({'k1': 0.6}, lambda n: n.example.system.k1 == 0.6),
        'k2': ({'k2': 0.7}, lambda n: n.example.system.k2 == 0.7),
        'max_interval': ({'max_interval': 5.0}, lambda n: n.params['max_interval'] == 5.0),
        'frame_id': ({'frame_id': 'plant'}, lambda n: n.gate.frame_id == 'plant'),
        'max_sample_age': ({'max_sample_age': 2.0}, lambda n: n.gate.max_age == 2.0),
        'diagnostics_period': ({'diagnostics_period': 0.25},
                               lambda n: _period_s(n.diag_timer) == pytest.approx(0.25)),
    }
    return SelfTriggerNode, [], live


def _formation_agent(tmp_path):
    import numpy as np
    from sdc_guidance.nodes.formation_agent import FormationAgentNode

    def core(name, value):
        return lambda n: getattr(n.core, name) == value
    live = {
        'mode': ({'mode': 'ih'}, lambda n: n.params['mode'] == 'ih'),
        'nominal_distances': ({'nominal_distances': [6.0]},
                              lambda n: np.array_equal(n.delta, [6.0])),
        'lam': ({'lam': 50.0}, core('lam', 50.0)),
        'sigma_theta': ({'sigma_theta': 0.2}, core('sigma_theta', 0.2)),
        'sigma_v': ({'sigma_v': 0.2}, core('sigma_v', 0.2)),
        'q': ({'q': 50.0}, core('q', 50.0)),
        'beta': ({'beta': 1.0}, core('beta', 1.0)),
        'horizon': ({'horizon': 5.0}, core('horizon', 5.0)),
        'cuf_horizons': ({'cuf_horizons': [1.0, 2.0]}, core('cuf_horizons', (1.0, 2.0))),
        'eps_r': ({'eps_r': 0.2}, core('eps_r', 0.2)),
        'eps_theta_deg': ({'eps_theta_deg': 20.0}, core('eps_theta', math.radians(20.0))),
        'eps_v': ({'eps_v': 0.2}, core('eps_v', 0.2)),
        'k_p': ({'k_p': 0.5}, lambda n: n.core.gains.k_p == 0.5),
        'k_v': ({'k_v': 0.4}, lambda n: n.core.gains.k_v == 0.4),
        'neighbour_timeout': ({'neighbour_timeout': 2.0},
                              lambda n: n.params['neighbour_timeout'] == 2.0),
        'pair_neighbours': ({'pair_neighbours': True},
                            lambda n: n.params['pair_neighbours'] is True),
        'max_odom_age': ({'max_odom_age': 2.0}, lambda n: n.own_gate.max_age == 2.0
                         and n.gates['a1'].max_age == 2.0),
        'frame_id': ({'frame_id': 'odom'}, lambda n: n.own_gate.frame_id == 'odom'
                     and n.gates['a1'].frame_id == 'odom'),
        'publish_path': ({'publish_path': False}, lambda n: n.params['publish_path'] is False),
        'diagnostics_period': ({'diagnostics_period': 0.25},
                               lambda n: _period_s(n.diag_timer) == pytest.approx(0.25)),
        'use_sim_time': ({'use_sim_time': True}, lambda n: n.get_clock().ros_time_is_active),
    }
    overrides = [Parameter('mode', value='reference'), Parameter('neighbours', value=['a1']),
                 Parameter('nominal_distances', value=[5.0])]
    live.update(_vehicle_io())
    return FormationAgentNode, overrides, live


def _lockstep_wait(**extra):
    """Live parameters the clock sources read at use time (their lockstep waits)."""
    live = {'lockstep_timeout': ({'lockstep_timeout': 3.0},
                                 lambda n: n.params['lockstep_timeout'] == 3.0)}
    live.update({k: ({k: v}, lambda n, k=k, v=v: n.params[k] == v) for k, v in extra.items()})
    return live


def _simulator(tmp_path):
    from sdc_guidance.nodes.simulator import SimulatorNode
    return SimulatorNode, [], _lockstep_wait()


def _sampled_plant(tmp_path):
    from sdc_guidance.nodes.sampled_plant import SampledPlantNode
    return SampledPlantNode, [], _lockstep_wait(timeout_hold=0.2)


def _team_simulator(tmp_path):
    from sdc_guidance.nodes.team_simulator import TeamSimulatorNode
    return TeamSimulatorNode, [Parameter('agents', value=2)], _lockstep_wait()


def _replay(tmp_path):
    import time
    from sdc_guidance.bag.playback_clock import PlaybackClock
    from sdc_guidance.nodes.replay import ReplayNode
    from test_replay import write_bag
    write_bag(tmp_path / 'bag', steps=4)

    def playing(**kwargs):
        node = ReplayNode(**kwargs)
        node.clock = PlaybackClock(1.0, time.monotonic())   # as play() has it
        return node
    live = _lockstep_wait()
    live['rate'] = ({'rate': 2.0}, lambda n: n.params['rate'] == 2.0 and n.clock.rate == 2.0)
    # read when used: delay at the start of a pass, clock_frequency between messages, the
    # service arguments at the call (test_replay_controls drives each of them)
    live.update({k: ({k: v}, lambda n, k=k, v=v: n.params[k] == v)
                 for k, v in (('delay', 0.5), ('clock_frequency', 40.0),
                              ('burst.num_messages', 3), ('seek.time', 1.5),
                              ('set_rate.rate', 4.0))})
    return playing, [Parameter('bag', value=str(tmp_path / 'bag'))], live


def _recorder(tmp_path):
    from sdc_guidance.nodes.recorder import Recorder
    live = {'use_sim_time': ({'use_sim_time': True},
                             lambda n: n.get_clock().ros_time_is_active)}
    return Recorder, [Parameter('output', value=str(tmp_path / 'recorded')),
                      Parameter('topics', value=['odom'])], live


CASES = {'tracker': _tracker, 'wind_guidance': _wind_guidance,
         'self_trigger': _self_trigger, 'formation_agent': _formation_agent,
         'simulator': _simulator, 'sampled_plant': _sampled_plant,
         'team_simulator': _team_simulator, 'replay': _replay, 'recorder': _recorder}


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
        # what the node lists is its module's PARAMETERS (the Specs the CLI, the docs and
        # this test read), a managed node's autostart, and rclpy's own: nothing declared
        # outside a Spec
        specs = {spec.name for spec in sys.modules[type(node).__module__].PARAMETERS}
        if isinstance(node, ManagedNode):
            specs.add(AUTOSTART.name)
        assert sorted(set(names) - RCLPY_PARAMETERS) == sorted(specs), \
            f'{name}: listed {sorted(names)}, PARAMETERS has {sorted(specs)}'
        descriptors = dict(zip(names, client.describe(names)))
        read_only = sorted(n for n, d in descriptors.items() if d.read_only)
        # a probe 'name (case)' is one more probe of the parameter 'name'
        probed = {key.split(' (')[0] for key in live}
        unclassified = sorted(set(names) - set(read_only) - probed)
        assert not unclassified, f'{name}: neither read-only nor live (no probe): {unclassified}'
        both = sorted(set(read_only) & probed)
        assert not both, f'{name}: read-only but listed as live: {both}'
        assert not probed - set(names), f'{name}: probes for undeclared {probed - set(names)}'
        for parameter in read_only:
            result = client.set_same(parameter, descriptors[parameter].type)
            assert not result.successful, f'{name}: read-only {parameter} was accepted'
            assert 'read-only' in result.reason and parameter in result.reason, result.reason
        for parameter, (request, effect) in live.items():
            result = client.set(request)
            assert result.successful, f'{name}: {parameter} {request} refused: {result.reason}'
            for key, value in request.items():
                got = client.get(key).value
                assert (list(got) if isinstance(value, list) else got) == value
            assert effect(node), f'{name}: {parameter} {request} accepted without effect'
    finally:
        client.destroy()
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()


def test_tracker_table_swap_moves_speed_and_an_unsolvable_value_is_refused(ros_context,
                                                                          tmp_path):
    """Observable over DDS: a speed the table was not solved for is accepted and re-solves
    in the background while the commands keep the speed of the table in force; a live table
    swap puts a table solved for it in force at once (cancelling the solve) and moves the
    speed, and the commanded speed follows; a standoff distance no table can be solved for
    is refused naming the parameter and changes nothing."""
    from test_tracker_node import Harness
    h = Harness(ros_context)
    client = ParameterClient(ros_context, h.executor, 'tracker')
    try:
        h.send_observation(0.0, 0.0)
        assert spin_until(h.executor, lambda: h.tracker.controller.target is not None)
        h.send_odom(-60.0, 5.0, 1.2, stamp=h.now())
        assert h.settle(1)
        assert h.commands[-1].twist.linear.x == 10.0
        law = h.tracker.law
        assert client.set({'speed': 12.0}).successful
        assert client.get('speed').value == 12.0 and h.tracker.tables.job is not None
        h.send_odom(-60.0, 5.0, 1.2, stamp=h.now())
        assert h.settle(2)
        assert h.commands[-1].twist.linear.x == 10.0 and h.tracker.law is law   # meanwhile
        refused = client.set({'nominal_distance': 8.0})      # inside the 10-m smallest turn
        assert not refused.successful and "'nominal_distance'" in refused.reason, \
            refused.reason
        assert client.get('nominal_distance').value == 50.0
        fast = _table_copy(tmp_path / 'fast.npz', speed=12.0)
        assert client.set({'policy_table': fast}).successful   # solved for speed 12
        assert client.get('speed').value == 12.0 and h.tracker.law is not law
        assert h.tracker.tables.job is None and h.tracker.table_path == fast
        h.send_odom(-60.0, 5.0, 1.2, stamp=h.now())
        assert h.settle(3)
        assert h.commands[-1].twist.linear.x == 12.0
        nearest = client.set({'interpolation': 'nearest'})
        assert nearest.successful
        bad = client.set({'diagnostics_period': -1.0})
        assert not bad.successful and 'diagnostics_period' in bad.reason
        assert _period_s(h.tracker.diag_timer) == pytest.approx(1.0)
    finally:
        client.destroy()
        h.destroy()


def test_wind_table_swap_moves_the_model_and_what_the_table_was_solved_for(ros_context,
                                                                           tmp_path):
    from sdc_guidance.nodes.wind_guidance import WindGuidanceNode
    node = WindGuidanceNode(context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    client = ParameterClient(ros_context, executor, 'wind_guidance')
    try:
        assert node.law.table.problem == 'wind_w1' and not node.needs_wind
        law = node.law
        fast = _wind_copy(tmp_path / 'fast_w2.npz', 'wind_w2', speed=2.0, wind_speed=0.7)
        assert client.set({'speed': 2.0}).successful          # re-solves in the background
        assert node.tables.job is not None and node.law is law
        assert client.set({'policy_table': fast}).successful   # solved for it: at once
        assert node.tables.job is None
        assert client.get('wind_model').value == 'w2' and client.get('speed').value == 2.0
        assert client.get('wind_speed').value == 0.7
        assert node.law.table.problem == 'wind_w2' and node.needs_wind
        assert node.wind_sub is not None and node.params['speed'] == 2.0
        refused = client.set({'wind_speed': 3.0})              # a wind faster than the vehicle
        assert not refused.successful and "'wind_speed'" in refused.reason, refused.reason
        assert client.get('wind_speed').value == 0.7
    finally:
        client.destroy()
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()


def test_wind_command_rate_and_tracker_diagnostics_period_are_live_over_dds(ros_context):
    """Two knobs observed from outside: wind_guidance starts and stops its fixed-rate
    commands as ``command_rate`` is set; the tracker's /diagnostics follow
    ``diagnostics_period``."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, TwistStamped
    from nav_msgs.msg import Odometry

    from sdc_guidance.nodes.messages import (contract_qos, make_odometry, ready_signal_qos,
                                             seconds_to_stamp)
    from sdc_guidance.nodes.tracker import TrackerNode
    from sdc_guidance.nodes.wind_guidance import WindGuidanceNode
    # its fixed-rate commands stop max_odom_age after the last odometry; one message here
    wind = WindGuidanceNode(context=ros_context, parameter_overrides=[
        Parameter('max_odom_age', value=60.0)])
    tracker = TrackerNode(context=ros_context, parameter_overrides=[
        Parameter('diagnostics_period', value=1.0)])
    executor = SingleThreadedExecutor(context=ros_context)
    for node in (wind, tracker):
        executor.add_node(node)
    wind_client = ParameterClient(ros_context, executor, 'wind_guidance')
    peer = rclpy.create_node('knob_peer', context=ros_context)
    executor.add_node(peer)
    try:
        commands, diagnostics = [], []
        peer.create_subscription(TwistStamped, 'cmd_vel', commands.append, contract_qos())
        peer.create_subscription(DiagnosticArray, '/diagnostics', lambda m: diagnostics.extend(
            s for s in m.status if s.hardware_id == '/tracker'), 50)
        goal = peer.create_publisher(PointStamped, 'goal', ready_signal_qos())
        odom = peer.create_publisher(Odometry, 'odom', contract_qos())
        assert spin_until(executor, lambda: odom.get_subscription_count() >= 2
                          and goal.get_subscription_count() >= 1
                          and peer.count_publishers('/cmd_vel') >= 2, 15.0)
        msg = PointStamped()
        msg.header.frame_id, msg.point.x = 'map', 5.0
        goal.publish(msg)
        assert spin_until(executor, lambda: wind.goal is not None, 10.0)
        odom.publish(make_odometry(seconds_to_stamp(wind.now_seconds()), 'map', 'base_link',
                                   0.0, 0.0, 0.0, 1.0, 0.0))
        assert spin_until(executor, lambda: wind.pose is not None, 10.0)
        # (the tracker answers that odometry too; only wind's timer commands come later)
        spin_until(executor, lambda: False, 0.3)
        before = len(commands)
        assert wind_client.set({'command_rate': 20.0}).successful
        assert spin_until(executor, lambda: len(commands) >= before + 10, 10.0)
        assert wind_client.set({'command_rate': 0.0}).successful
        spin_until(executor, lambda: False, 0.3)
        stopped = len(commands)
        spin_until(executor, lambda: False, 0.5)
        assert len(commands) == stopped, 'commands went on at command_rate 0'

        tracker_client = ParameterClient(ros_context, executor, 'tracker')
        try:
            assert tracker_client.set({'diagnostics_period': 0.05}).successful
            start = len(diagnostics)
            spin_until(executor, lambda: False, 1.0)
            # 20 expected in 1 s; >= 8 leaves room for a loaded machine, and at the old
            # period of 1 s at most 2 could come
            assert len(diagnostics) - start >= 8
        finally:
            tracker_client.destroy()
    finally:
        wind_client.destroy()
        for node in (wind, tracker, peer):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
