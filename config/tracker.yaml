# ROS 2 parameter file for `ros2 run sdc_guidance tracker --ros-args --params-file ...`
/**:
  ros__parameters:
    policy_table: ''             # .npz file; '' = shipped table; builtin:observation_loss_0.01_0.1 or _0.05_0.5
    interpolation: linear        # linear | nearest (dissertation §3.4)
    speed: 10.0                  # m/s, must match the table
    nominal_distance: 50.0       # m, must match the table
    max_turn_rate: 1.0           # rad/s, must match the table
    frame_id: map                # frame of odom and target/observation
    stamped_cmd_vel: true        # false: publish geometry_msgs/Twist for older stacks
    transient_local: false       # true: cmd_vel transient-local (loss-free recording; see README)
    max_observation_age: 1.0     # s; older observations are stale and dropped
    max_odom_age: 0.5            # s; no command is computed from older odometry
    diagnostics_period: 1.0      # s
    tau_clock: stamps            # tau = odom stamp - sighting stamp; 'node' = node clock at arrival
    lost_after: 0.5              # s; diagnostics call the target lost past this age
    update_rule: every_sample    # or self_triggered: recompute only at the dissertation's §3.4 times
    trigger_tolerance: 100.0     # m^2 per s added to k in (3.21); 0 = the dissertation's rule as printed
    max_update_interval: 1.0     # s; self_triggered: longest hold
    pair_observations: false     # lockstep over DDS: hold odometry for the report of its stamp (needs observation_type pose_array)
