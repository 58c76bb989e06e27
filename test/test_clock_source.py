"""ClockSource (nodes/clock_source.py): what the four lockstep sources share, checked on each."""
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from sdc_guidance.nodes.messages import DIAGNOSTICS_HISTORY
from sdc_guidance.nodes.parameters import ParameterError
from sdc_guidance.nodes.replay import ReplayNode
from sdc_guidance.nodes.sampled_plant import SampledPlantNode
from sdc_guidance.nodes.simulator import SimulatorNode
from sdc_guidance.nodes.team_simulator import TeamSimulatorNode
from test_replay import write_bag

#: each source, and how its refusal of use_sim_time names it
SOURCES = [(SimulatorNode, 'the simulator'), (TeamSimulatorNode, 'the simulator'),
           (SampledPlantNode, 'the plant'), (ReplayNode, 'replay')]


@pytest.mark.parametrize('cls, who', SOURCES, ids=[c.__name__ for c, _ in SOURCES])
def test_a_source_refuses_to_follow_clock(cls, who, ros_context):
    with pytest.raises(ParameterError, match=f"parameter 'use_sim_time' must be false: {who} "
                       'is the source of /clock$'):
        cls(context=ros_context, parameter_overrides=[Parameter('use_sim_time', value=True)])


@pytest.mark.parametrize('cls, who', SOURCES, ids=[c.__name__ for c, _ in SOURCES])
def test_a_source_publishes_clock_and_diagnostics_and_has_a_start_gate(cls, who, ros_context,
                                                                      tmp_path):
    overrides = [Parameter('start_timeout', value=7.5)]
    if cls is ReplayNode:
        write_bag(tmp_path / 'bag', steps=2)
        overrides.append(Parameter('bag', value=str(tmp_path / 'bag')))
    node = cls(context=ros_context, parameter_overrides=overrides)
    try:
        description = node.describe_parameter('use_sim_time')
        assert description.read_only
        assert f'{who} is the source of /clock' in description.description
        assert node.clock_pub.topic_name == '/clock'
        clock_qos = node.clock_pub.qos_profile
        assert (clock_qos.reliability, clock_qos.durability, clock_qos.depth) == \
            (ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, 200)
        assert node.diag_pub.topic_name == '/diagnostics'
        assert node.diag_pub.qos_profile.depth == DIAGNOSTICS_HISTORY
        assert node.start_gate.timeout == 7.5
    finally:
        node.destroy_node()


def test_replay_without_publish_clock_has_no_clock_publisher(ros_context, tmp_path):
    write_bag(tmp_path / 'bag', steps=2)
    node = ReplayNode(context=ros_context, parameter_overrides=[
        Parameter('bag', value=str(tmp_path / 'bag')), Parameter('publish_clock', value=False)])
    try:
        assert node.clock_pub is None
        assert node.diag_pub.topic_name == '/diagnostics'
    finally:
        node.destroy_node()
