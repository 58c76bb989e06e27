"""The shapes an autopilot stack gives the vehicle's state in and takes a velocity command in.

ROS-free: the frame arithmetic, and the stacks' topics that the shipped profiles remap to
(imported by the nodes' vehicle input and output, :mod:`sdc_guidance.nodes.vehicle_io`, by
``launch/vehicle.launch.py`` and by the tests, so it imports nothing but ``math``).

State in (``state_input``):

``odometry``
    ``nav_msgs/Odometry`` on ``odom``: pose in the world frame ``frame_id``, twist in the body
    frame (``child_frame_id``), REP 105; MAVROS's ``/mavros/local_position/odom`` is one.
``pose``
    ``geometry_msgs/PoseStamped`` on ``pose`` (the world pose) with an optional
    ``geometry_msgs/TwistStamped`` on ``twist``: ArduPilot's DDS interface
    (``/ap/pose/filtered``, ``/ap/twist/filtered``), whose twist holds the ENU *world*
    velocity (``twist_frame: world``) and whose headers both say ``base_link``, although the
    pose and the velocity are world-frame data.  ``world_frame_alias: base_link`` reads that
    label as ``frame_id`` on these two inputs, and nowhere else.

Command out (``command_frame``), in every case the table's speed along the heading and the
table's turn rate as ``angular.z``:

``body``
    ``linear.x`` = speed, in the vehicle's body frame (REP 103 FLU), stamped with that
    frame's name: the package's own contract, a ``diff_drive_controller``, ArduPilot with
    ``header.frame_id`` ``base_link``.
``world``
    ``linear`` = speed (cos yaw, sin yaw), the velocity in the world frame (ENU, REP 103),
    stamped ``frame_id``: MAVROS's ``setpoint_velocity`` with its default ``mav_frame``
    (``LOCAL_NED``: the ENU ``linear`` is sent as a local NED velocity), ArduPilot's
    ``/ap/cmd_vel`` with ``header.frame_id`` ``map``.

See Also
--------
sdc_guidance.nodes.vehicle_io : the ROS side (subscriptions, messages, parameters).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

#: Values of the ``state_input`` parameter (see the module docstring).
STATE_INPUTS = ('odometry', 'pose')
#: Values of the ``command_frame`` parameter.
COMMAND_FRAMES = ('body', 'world')
#: Values of the ``twist_frame`` parameter: the frame of a ``twist`` input's ``linear``.
TWIST_FRAMES = ('world', 'body')


def command_velocity(command_frame: str, speed: float, heading: float) -> tuple[float, float]:
    """The linear velocity of a command: ``speed`` along ``heading`` in ``command_frame``.

    Parameters
    ----------
    command_frame : {'body', 'world'}
        ``body``: forward (x) and left (y) in the body frame; ``world``: east (x) and north
        (y) in the world frame (ENU).
    speed : float
        Speed along the heading, m/s.
    heading : float
        Yaw of the vehicle in the world frame, rad (REP 103: counter-clockwise from x).

    Returns
    -------
    (float, float)
        ``linear.x``, ``linear.y``, m/s.

    See Also
    --------
    body_velocity : the inverse rotation, for a world-frame twist.
    """
    if command_frame == 'body':
        return float(speed), 0.0
    if command_frame == 'world':
        return speed * math.cos(heading), speed * math.sin(heading)
    raise ValueError(f'command_frame must be one of {COMMAND_FRAMES}, got {command_frame!r}')


def command_twist(command_frame: str, world_frame: str, body_frame: str, speed: float,
                  heading: float, turn_rate: float) -> tuple[str, float, float, float]:
    """A velocity command as a ``TwistStamped`` carries it, in ``command_frame``.

    Parameters
    ----------
    command_frame : {'body', 'world'}
        The node's parameter of that name.
    world_frame : str
        The world frame (parameter ``frame_id``), named by a world-frame command.
    body_frame : str
        The vehicle's body frame, named by a body-frame command.
    speed : float
        Speed along the heading, m/s.
    heading : float
        Yaw of the vehicle in the world frame, rad.
    turn_rate : float
        Yaw rate, rad/s (counter-clockwise about up, REP 103).

    Returns
    -------
    (str, float, float, float)
        ``header.frame_id``, ``linear.x``, ``linear.y`` (m/s) and ``angular.z`` (rad/s).
    """
    vx, vy = command_velocity(command_frame, speed, heading)
    return (body_frame if command_frame == 'body' else world_frame), vx, vy, float(turn_rate)


def body_velocity(vx: float, vy: float, heading: float) -> tuple[float, float]:
    """A world-frame (ENU) velocity in the body frame of a vehicle at ``heading``.

    Parameters
    ----------
    vx, vy : float
        East and north velocity, m/s.
    heading : float
        Yaw, rad.

    Returns
    -------
    (float, float)
        Forward and left velocity, m/s (forward is the speed a Dubins model reads).

    See Also
    --------
    command_velocity
    """
    c, s = math.cos(heading), math.sin(heading)
    return c * vx + s * vy, -s * vx + c * vy


def world_state_frame(header_frame: str, frame_id: str, alias: str) -> str:
    """The frame a world-frame state message (``pose``, a world ``twist``) is read in.

    Parameters
    ----------
    header_frame : str
        The message's ``header.frame_id``.
    frame_id : str
        The node's world frame (parameter ``frame_id``).
    alias : str
        ``world_frame_alias``: a label that means ``frame_id`` on these inputs (ArduPilot's
        ``base_link``); ``''`` = none.

    Returns
    -------
    str
        ``frame_id`` for the alias, else ``header_frame`` unchanged, so the input gate still
        drops any other frame as a wrong one.
    """
    return frame_id if alias and header_frame == alias else header_frame


@dataclass(frozen=True)
class VehicleProfile:
    """What ``launch/vehicle.launch.py vehicle:=<name>`` sets for tracker and wind_guidance.

    Attributes
    ----------
    name : str
        The ``vehicle`` launch argument's value.
    description : str
        The stack, in a few words.
    remaps : tuple of (str, str)
        (our relative topic, the stack's topic).
    """

    name: str
    description: str
    remaps: tuple[tuple[str, str], ...]

    @property
    def parameters_file(self) -> str:
        """The profile's parameter file, relative to the package's ``config`` directory."""
        return f'vehicles/{self.name}.yaml'


#: The stacks with a shipped profile (``config/vehicles/<name>.yaml``), by name.
VEHICLES = {
    'mavros': VehicleProfile(
        'mavros', 'MAVROS 2.x (PX4 or ArduPilot over MAVLink), default mav_frame LOCAL_NED',
        (('odom', '/mavros/local_position/odom'),
         ('cmd_vel', '/mavros/setpoint_velocity/cmd_vel'))),
    'ardupilot_dds': VehicleProfile(
        'ardupilot_dds', "ArduPilot's DDS interface (AP_DDS, Copter or Rover in GUIDED)",
        (('pose', '/ap/pose/filtered'), ('twist', '/ap/twist/filtered'),
         ('cmd_vel', '/ap/cmd_vel'))),
}

#: The nodes a profile is made for.
VEHICLE_NODES = ('tracker', 'wind_guidance')
