# ROS 2 parameter file for `ros2 run sdc_guidance tracker --ros-args --params-file ...`
/**:
  ros__parameters:
    policy_table: ''             # path to a .npz table; '' = the table shipped with the package
    interpolation: linear        # linear | nearest (seed §3.4)
    speed: 10.0                  # m/s, must match the table
    nominal_distance: 50.0       # m, must match the table
    max_turn_rate: 1.0           # rad/s, must match the table
    frame_id: map                # frame of odom and target/observation
    stamped_cmd_vel: true        # false: publish geometry_msgs/Twist for older stacks
    transient_local: false       # true: cmd_vel transient-local (loss-free recording; see README)
    max_observation_age: 1.0     # s; older observations are stale and dropped
    max_odom_age: 0.5            # s; no command is computed from older odometry
    diagnostics_period: 1.0      # s
