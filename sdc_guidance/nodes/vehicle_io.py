"""The vehicle's state in and its velocity command out, in the shape the autopilot stack speaks.

A commanding node (tracker, wind_guidance, formation_agent) reads the vehicle's state through
a :class:`VehicleStateInput` and builds its command with :func:`velocity_command`; the
parameters of both come from :func:`vehicle_specs`.  The node itself keeps speaking
``nav_msgs/Odometry`` in: a ``pose`` (+ ``twist``) input reaches it as the Odometry message
those carry, so its admission rules (frame, age, order, finite values) are the same for
every input shape.  The frame arithmetic is ROS-free, in :mod:`sdc_guidance.vehicle_interface`.

See Also
--------
sdc_guidance.vehicle_interface : the shapes, the frames, the shipped vehicle profiles.
"""
from __future__ import annotations

import math
from typing import Callable, Optional

from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node

from sdc_guidance import contract
from sdc_guidance.input_gate import BACKWARD_JUMP, InputGate
from sdc_guidance.models.geometry import yaw_from_quaternion
from sdc_guidance.nodes.messages import make_velocity_command, stamp_to_seconds
from sdc_guidance.nodes.parameters import Spec
from sdc_guidance.nodes.qos import input_qos
from sdc_guidance.stamps import ns_to_seconds
from sdc_guidance.vehicle_interface import (COMMAND_FRAMES, STATE_INPUTS, TWIST_FRAMES,
                                            body_velocity, command_twist,
                                            world_state_frame)

#: The world pose of the ``pose`` state input (geometry_msgs/PoseStamped).
POSE = 'pose'
#: Its optional velocity (geometry_msgs/TwistStamped).
TWIST = 'twist'


def vehicle_specs() -> tuple[Spec, ...]:
    """The parameters of the state input and the command output, declared by every node that
    reads the vehicle's state and commands its velocity."""
    return (
        # it fixes the subscriptions and their types
        Spec('state_input', 'odometry', "vehicle state: 'odometry' = nav_msgs/Odometry on odom "
             '(pose in frame_id, twist in the body frame, REP 105; MAVROS publishes '
             "local_position/odom so); 'pose' = geometry_msgs/PoseStamped on pose (the world "
             'pose) with an optional geometry_msgs/TwistStamped on twist (ArduPilot: '
             '/ap/pose/filtered, /ap/twist/filtered)', choices=STATE_INPUTS, read_only=True),
        Spec('world_frame_alias', '', "state_input pose: a header.frame_id read as frame_id "
             "on pose and twist, 'base_link' for ArduPilot, which labels its world pose and "
             "world velocity so; '' = none; every other input still needs frame_id"),
        Spec('twist_frame', 'world', "state_input pose: the frame of twist.linear, 'world' "
             "(ENU in frame_id: ArduPilot's /ap/twist/filtered) or 'body' (in body_frame_id)",
             choices=TWIST_FRAMES),
        Spec('body_frame_id', 'base_link', "state_input pose: the vehicle's body frame, which "
             'body-frame commands name (odometry brings it as child_frame_id)'),
        Spec('command_frame', 'body', "frame of cmd_vel's linear velocity: 'body' = linear.x "
             "the speed, stamped with the body frame (this package's simulators, diff-drive "
             "controllers, ArduPilot's base_link); 'world' = the velocity speed (cos yaw, sin "
             "yaw) in frame_id (ENU), stamped frame_id (MAVROS's setpoint_velocity with its "
             "default mav_frame LOCAL_NED, ArduPilot's map); angular.z is the turn rate in "
             'both', choices=COMMAND_FRAMES),
    )


def state_topic(params: dict) -> str:
    """The topic a node answers for the parameters ``params``: ``odom`` or ``pose`` (also the
    name of its input gate and /diagnostics counters)."""
    return contract.ODOM if params['state_input'] == 'odometry' else POSE


def velocity_command(params: dict, stamp, body_frame: str, heading: float, speed: float,
                     turn_rate: float):
    """cmd_vel for ``speed`` (m/s) along ``heading`` (rad, world frame) and ``turn_rate``
    (rad/s), in the node's ``command_frame``.

    Parameters
    ----------
    params : dict
        The node's parameters: ``command_frame``, ``frame_id``, ``stamped_cmd_vel``.
    stamp : builtin_interfaces.msg.Time
        The command's stamp (the state's it answers).
    body_frame : str
        The vehicle's body frame (the odometry's ``child_frame_id``), named by a body-frame
        command.

    Returns
    -------
    geometry_msgs.msg.TwistStamped or Twist

    See Also
    --------
    sdc_guidance.vehicle_interface.command_twist : the frame and the velocity.
    """
    frame, vx, vy, wz = command_twist(params['command_frame'], params['frame_id'], body_frame,
                                      speed, heading, turn_rate)
    return make_velocity_command(params['stamped_cmd_vel'], stamp, frame, vx, wz, vy)


class VehicleStateInput:
    """Subscribes the vehicle's state in the node's ``state_input`` shape and hands every
    message to ``on_state`` as ``nav_msgs/Odometry``.

    ``odometry``: the Odometry on ``<prefix>odom``, untouched.  ``pose``: each PoseStamped on
    ``<prefix>pose`` becomes an Odometry with its stamp and pose, its header frame read
    through ``world_frame_alias`` (so ArduPilot's ``base_link`` means ``frame_id`` while any
    other frame still reaches the node's gate as itself, and is dropped there),
    ``child_frame_id`` ``body_frame_id`` and, from the latest admitted TwistStamped on
    ``<prefix>twist`` no more than ``max_odom_age`` s apart, the twist in the body frame
    (NaN without one: the tracker and wind_guidance do not read it; formation_agent needs the
    speed and drops such a state as not finite).  The twist has a gate of its own (counted
    as ``<name>twist_*``: finite, frame, age, order) and a clock that went back discards it.

    Parameters
    ----------
    node : Node
        The node; its ``params`` dict is read at each message, so the live parameters apply.
    on_state : callable
        ``on_state(odometry)``.
    qos : str
        The node's ``qos`` parameter.
    prefix : str
        Namespace of the topics, e.g. ``'/agent1/'`` for a formation neighbour.
    name : str
        Prefix of the twist gate's name, e.g. ``'agent1_'``.
    newest : bool
        The node answers this stream: keep only the newest samples
        (:func:`~sdc_guidance.nodes.qos.input_qos`).
    log : callable, optional
        The twist gate's drop log (:class:`~sdc_guidance.input_gate.DropLog`).

    Attributes
    ----------
    required : list of Subscription
        The subscriptions the node needs matched before it is ready (the twist is optional).
    """

    def __init__(self, node: Node, on_state: Callable[[Odometry], None], qos: str,
                 prefix: str = '', name: str = '', newest: bool = True,
                 log: Optional[Callable] = None):
        self._node, self._on_state = node, on_state
        self.twist_gate = None
        state_qos = input_qos(qos, newest=newest)
        if node.params['state_input'] == 'odometry':
            self.required = [node.create_subscription(Odometry, prefix + contract.ODOM,
                                                      on_state, state_qos)]
            return
        # the twist first: when a step's twist and pose are both waiting, the executor takes
        # the older subscription first, so the pose finds its own step's velocity
        self.twist_gate = InputGate(f'{name}{TWIST}', log=log)
        self.twist = None             # latest admitted: (stamp s, vx, vy, wz, frame)
        self.twist_sub = node.create_subscription(TwistStamped, prefix + TWIST, self.on_twist,
                                                  input_qos(qos))
        self.required = [node.create_subscription(PoseStamped, prefix + POSE, self.on_pose,
                                                  state_qos)]

    def report(self) -> dict[str, int]:
        """The twist gate's counters for /diagnostics (none for odometry)."""
        return self.twist_gate.report() if self.twist_gate is not None else {}

    def on_twist(self, msg: TwistStamped) -> None:
        p, gate = self._node.params, self.twist_gate
        now = ns_to_seconds(self._node.get_clock().now().nanoseconds)
        if gate.ahead_of(now):            # the clock went back: a new run
            gate.reset()
            self.twist = None
        world = p['twist_frame'] == 'world'
        frame = world_state_frame(msg.header.frame_id, p['frame_id'],
                                  p['world_frame_alias']) if world else msg.header.frame_id
        gate.frame_id = p['frame_id'] if world else p['body_frame_id']
        gate.max_age = p['max_odom_age']
        v, w = msg.twist.linear, msg.twist.angular
        stamp = stamp_to_seconds(msg.header.stamp)
        if gate.check(stamp, (v.x, v.y, w.z), now, frame) is None:
            self.twist = (stamp, v.x, v.y, w.z, p['twist_frame'])

    def on_pose(self, msg: PoseStamped) -> None:
        p = self._node.params
        odom = Odometry()
        odom.header.stamp = msg.header.stamp
        odom.header.frame_id = world_state_frame(msg.header.frame_id, p['frame_id'],
                                                 p['world_frame_alias'])
        odom.child_frame_id = p['body_frame_id']
        odom.pose.pose = msg.pose
        forward = left = turn = math.nan
        stamp = stamp_to_seconds(msg.header.stamp)
        if self.twist is not None and self.twist[0] > stamp + BACKWARD_JUMP:
            self.twist = None             # of a run before the clock went back
        if self.twist is not None and abs(stamp - self.twist[0]) <= p['max_odom_age']:
            _, vx, vy, turn, frame = self.twist
            if frame == 'world':
                q = msg.pose.orientation
                forward, left = body_velocity(vx, vy, yaw_from_quaternion(q.x, q.y, q.z, q.w))
            else:
                forward, left = vx, vy
        t = odom.twist.twist
        t.linear.x, t.linear.y, t.angular.z = forward, left, turn
        self._on_state(odom)
