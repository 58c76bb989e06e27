# Vehicle profile: ArduPilot's DDS interface (AP_DDS; Copter or Rover in GUIDED), for tracker
# and wind_guidance.
#   ros2 launch sdc_guidance vehicle.launch.py vehicle:=ardupilot_dds node:=tracker
# or: ros2 run sdc_guidance tracker --ros-args --params-file <share>/config/tracker.yaml \
#       --params-file <share>/config/vehicles/ardupilot_dds.yaml \
#       -r pose:=/ap/pose/filtered -r twist:=/ap/twist/filtered -r cmd_vel:=/ap/cmd_vel
# Wiring, mode, arming and the 3-s GUIDED command timeout: docs/robot.md (ArduPilot).
/**:
  ros__parameters:
    state_input: pose          # /ap/pose/filtered (PoseStamped) + /ap/twist/filtered (TwistStamped)
    frame_id: map              # the world frame /ap/cmd_vel accepts (ENU, relative to home)
    world_frame_alias: base_link  # ArduPilot labels its world pose and velocity base_link
    twist_frame: world         # /ap/twist/filtered: linear is the ENU world velocity
    body_frame_id: base_link
    command_frame: world       # header.frame_id map, linear ENU (base_link would be rotated by roll and pitch too)
    stamped_cmd_vel: true      # /ap/cmd_vel is TwistStamped
    qos: auto                  # best effort: matches AP_DDS's best-effort, keep-last-5 topics
