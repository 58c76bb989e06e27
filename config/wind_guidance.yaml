# ROS 2 parameter file for `ros2 run sdc_guidance wind_guidance --ros-args --params-file ...`
/**:
  ros__parameters:
    law: table                 # table | gpp | opp (W1 state) | gpn | opn (W2 state, need `wind`)
    wind_model: w1             # the table's model: w1 (Brownian wind) | w2 (known speed)
    policy_table: ''           # .npz file; '' = the table shipped for wind_model
    interpolation: nearest     # nearest keeps the bang-bang switching curves sharp
    speed: 1.0                 # m/s, must match the table
    min_turn_radius: 1.0       # m, must match the table
    target_radius: 0.1         # m, must match the table
    wind_intensity: 0.1        # W1 sigma_W of the table, m/sqrt(s)
    wind_speed: 0.5            # W2 v_w of the table, m/s
    direction_intensity: 0.1   # W2 sigma_theta of the table, rad/sqrt(s)
    command_rate: 0.0          # Hz; 0 = one command per odometry (lockstep simulators)
    frame_id: map
    stamped_cmd_vel: true
    transient_local: false
    max_odom_age: 0.5          # s
    max_wind_age: 5.0          # s; older wind estimates are not used (W2 laws fall back to GPP)
    diagnostics_period: 1.0    # s
