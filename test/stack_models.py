"""Autopilot stacks as the tests meet them: what each publishes as the vehicle's state and how
it reads a velocity command, written from the stacks' code, not from this package's.

* MAVROS 2.x, plugin ``setpoint_velocity`` (mavros/src/plugins/setpoint_velocity.cpp):
  ``~/cmd_vel`` (TwistStamped, SensorDataQoS) with parameter ``mav_frame``, default
  ``LOCAL_NED``: ``linear`` is an ENU world velocity (``ftf::transform_frame_enu_ned``), the
  header frame is not read; ``BODY_NED``: ``linear`` is a body (base_link) velocity.  The yaw
  rate is ``angular.z`` (ENU: counter-clockwise about up) in both.  State: plugin
  ``local_position``, ``~/odom`` (nav_msgs/Odometry, frame ``map``, child ``base_link``,
  twist in the body frame).
* ArduPilot's DDS interface (libraries/AP_DDS/AP_DDS_ExternalControl.cpp,
  ``handle_velocity_control``): ``/ap/cmd_vel`` is read only when ``header.frame_id`` is
  exactly ``base_link`` (``linear`` in body FLU, rotated to the earth frame by
  ``ahrs.body_to_earth``: level flight here) or ``map`` (``linear`` ENU); any other frame is
  dropped.  ``angular.z`` is the yaw rate.  GUIDED stops the vehicle 3 s after the last
  command it took (Copter ``GUID_TIMEOUT``).  State: ``/ap/pose/filtered`` (PoseStamped: ENU
  position from home, orientation, header frame ``base_link``) and ``/ap/twist/filtered``
  (TwistStamped: ``linear`` the ENU world velocity, ``angular`` body, header ``base_link``).

The vehicle tracks the velocity set point it took and its yaw rate (an ideal velocity loop):
over a step the world velocity is held and the heading turns, where a unicycle (this
package's own simulators) would turn its velocity with the heading.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

#: ArduPilot Copter GUID_TIMEOUT: GUIDED stops this many s after the last command taken, s.
GUIDED_TIMEOUT = 3.0


def _rotate(x: float, y: float, yaw: float) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x - s * y, s * x + c * y


def mavros_reads(frame_id: str, linear: tuple[float, float], angular_z: float, yaw: float,
                 mav_frame: str = 'LOCAL_NED') -> tuple[float, float, float]:
    """(east, north velocity m/s, yaw rate rad/s) that MAVROS sends for a cmd_vel; it never
    drops a command, whatever its frame (``frame_id`` is not read)."""
    if mav_frame in ('BODY_NED', 'BODY_OFFSET_NED'):
        return (*_rotate(linear[0], linear[1], yaw), angular_z)
    return linear[0], linear[1], angular_z


def ardupilot_reads(frame_id: str, linear: tuple[float, float], angular_z: float,
                    yaw: float) -> Optional[tuple[float, float, float]]:
    """(east, north velocity m/s, yaw rate rad/s) that AP_DDS takes from /ap/cmd_vel, or None:
    a frame other than ``base_link`` or ``map`` is dropped."""
    if frame_id == 'base_link':
        return (*_rotate(linear[0], linear[1], yaw), angular_z)
    if frame_id == 'map':
        return linear[0], linear[1], angular_z
    return None


STACKS = {'mavros': mavros_reads, 'ardupilot_dds': ardupilot_reads}


@dataclass
class StackVehicle:
    """One vehicle behind a stack: takes commands as the stack reads them, holds the last one
    taken, and stops ``timeout`` s after it (ArduPilot GUIDED; MAVROS: the autopilot's own
    offboard timeout, the same rule).

    Attributes
    ----------
    x, y, yaw : float
        ENU position (m) and yaw (rad).
    """

    stack: str
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    t: float = 0.0
    timeout: float = GUIDED_TIMEOUT
    taken: int = 0
    dropped: int = 0
    _set_point: tuple = (0.0, 0.0, 0.0)
    _taken_at: float = -math.inf

    def command(self, frame_id: str, linear_x: float, linear_y: float, angular_z: float,
                **options) -> None:
        """A cmd_vel arrives now."""
        read = STACKS[self.stack](frame_id, (linear_x, linear_y), angular_z, self.yaw,
                                  **options)
        if read is None:
            self.dropped += 1
            return
        self._set_point, self._taken_at = read, self.t
        self.taken += 1

    def velocity(self) -> tuple[float, float, float]:
        """The set point in force: (east, north m/s, yaw rate rad/s), zero after the timeout."""
        if self.t - self._taken_at > self.timeout:
            return 0.0, 0.0, 0.0
        return self._set_point

    def step(self, dt: float) -> None:
        ve, vn, wz = self.velocity()
        self.x, self.y = self.x + ve * dt, self.y + vn * dt
        self.yaw = math.atan2(math.sin(self.yaw + wz * dt), math.cos(self.yaw + wz * dt))
        self.t += dt

    def body_twist(self) -> tuple[float, float, float]:
        """(forward, left m/s, yaw rate rad/s): MAVROS odometry's twist."""
        ve, vn, wz = self.velocity()
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return c * ve + s * vn, -s * ve + c * vn, wz
