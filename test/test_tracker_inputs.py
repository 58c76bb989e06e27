"""The tracker's detector-style target inputs (observation_type pose / pose_array) over DDS."""
import pytest
import rclpy
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from ros_helpers import spin_until
from sdc_guidance.nodes.messages import seconds_to_stamp
from sdc_guidance.nodes.tracker import TrackerNode


def _pose(x, y):
    pose = Pose()
    pose.position.x, pose.position.y = x, y
    return pose


@pytest.mark.parametrize('kind', ['pose', 'pose_array'])
def test_detector_style_observations(kind, ros_context):
    tracker = TrackerNode(context=ros_context, parameter_overrides=[
        Parameter('use_sim_time', value=False), Parameter('observation_type', value=kind)])
    peer = rclpy.create_node('detector', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(tracker)
    executor.add_node(peer)
    try:
        pub = peer.create_publisher(PoseStamped if kind == 'pose' else PoseArray,
                                    'target/observation', 10)
        assert spin_until(executor, lambda: pub.get_subscription_count() >= 1)
        now = peer.get_clock().now().nanoseconds * 1e-9

        def send(stamp, *positions):
            if kind == 'pose':
                msg = PoseStamped(pose=_pose(*positions[0]))
            else:
                msg = PoseArray(poses=[_pose(*p) for p in positions])
            msg.header.stamp, msg.header.frame_id = seconds_to_stamp(stamp), 'map'
            pub.publish(msg)
        if kind == 'pose':
            send(now, (3.0, 4.0))
            assert spin_until(executor, lambda: tracker.controller.target == (3.0, 4.0))
            return
        send(now, (3.0, 4.0), (7.0, 8.0))          # several: the first is taken
        assert spin_until(executor, lambda: tracker.controller.target == (3.0, 4.0))
        # seconds since 1970 as a float: 2.4e-7 s apart, so the round trip through a stamp
        # (whole ns) is exact only to within that
        assert tracker.announced == pytest.approx(now, abs=1e-6)
        send(now + 0.05)                           # none: not seen at this stamp
        assert spin_until(executor, lambda: tracker.announced > now)
        assert tracker.controller.target == (3.0, 4.0)     # the last sighting stays
        assert tracker.controller.seen_at == pytest.approx(now, abs=1e-6)
        assert sum(tracker.observation_gate.rejected.values()) == 0
    finally:
        executor.shutdown()
        tracker.destroy_node()
        peer.destroy_node()
