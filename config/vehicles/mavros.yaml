# Vehicle profile: MAVROS 2.x (PX4 or ArduPilot over MAVLink), for tracker and wind_guidance.
#   ros2 launch sdc_guidance vehicle.launch.py vehicle:=mavros node:=tracker
# or: ros2 run sdc_guidance tracker --ros-args --params-file <share>/config/tracker.yaml \
#       --params-file <share>/config/vehicles/mavros.yaml \
#       -r odom:=/mavros/local_position/odom -r cmd_vel:=/mavros/setpoint_velocity/cmd_vel
# Wiring, mode, arming and the command timeout: docs/robot.md (MAVROS).
/**:
  ros__parameters:
    state_input: odometry      # /mavros/local_position/odom: frame map (ENU), child base_link
    frame_id: map              # MAVROS local_position frame_id (its default)
    command_frame: world       # setpoint_velocity reads linear as the ENU velocity (mav_frame LOCAL_NED)
    stamped_cmd_vel: true      # /mavros/setpoint_velocity/cmd_vel is TwistStamped
    qos: auto                  # best effort: matches MAVROS's SensorDataQoS publishers
