"""wind_guidance hears a goal from any publisher with the default ``qos: auto``.

Its goal reader is transient-local (our simulator latches the goal), and a transient-local
reader matches only transient-local writers: a goal from RViz, a planner or a sensor-data
bridge (volatile, reliable or best effort) never arrived and the node flew straight,
'waiting for goal', with only an incompatible-QoS warning in its log.
"""
import pytest
import rclpy
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from std_msgs.msg import Bool

from ros_helpers import spin_until
from sdc_guidance import contract
from sdc_guidance.nodes.messages import make_odometry, ready_signal_qos, seconds_to_stamp
from sdc_guidance.nodes.wind_guidance import WindGuidanceNode

GOAL_QOS = {
    'sensor_data': qos_profile_sensor_data,
    'reliable_volatile': QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                    durability=DurabilityPolicy.VOLATILE),
    'latched': QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL),
}


@pytest.mark.parametrize('writer', sorted(GOAL_QOS))
def test_goal_from_any_writer_is_received_once(writer, ros_context):
    node = WindGuidanceNode(context=ros_context, parameter_overrides=[
        Parameter('use_sim_time', value=False)])
    peer = rclpy.create_node('goal_peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(peer)
    try:
        goal = peer.create_publisher(PointStamped, contract.GOAL, GOAL_QOS[writer])
        odom = peer.create_publisher(Odometry, contract.ODOM, qos_profile_sensor_data)
        ready = []
        peer.create_subscription(Bool, contract.WIND_GUIDANCE_READY,
                                 lambda m: ready.append(m.data), ready_signal_qos())
        # the node's ready signal also holds for a goal writer it can only hear volatile
        assert spin_until(executor, lambda: goal.get_subscription_count() >= 1 and
                          odom.get_subscription_count() >= 1 and ready == [True])
        g = PointStamped()
        g.header.stamp = seconds_to_stamp(peer.get_clock().now().nanoseconds * 1e-9)
        g.header.frame_id = 'map'
        g.point.x, g.point.y = 3.0, -2.0
        goal.publish(g)
        assert spin_until(executor, lambda: node.goal == (3.0, -2.0))
        odom.publish(make_odometry(g.header.stamp, 'map', 'base_link', 0.0, 0.0, 0.0, 1.0,
                                   0.0))
        assert spin_until(executor, lambda: node.pose is not None)
        assert node.regime != 'waiting for goal'
        for _ in range(5):      # a latched writer matches both readers: the copy is no drop
            executor.spin_once(timeout_sec=0.05)
        assert node.goal_gate.accepted == 1
        assert sum(node.goal_gate.rejected.values()) == 0
    finally:
        executor.shutdown()
        node.destroy_node()
        peer.destroy_node()
