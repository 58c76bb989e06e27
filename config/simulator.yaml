# ROS 2 parameter file for `ros2 run sdc_guidance simulator --ros-args --params-file ...`
/**:
  ros__parameters:
    speed: 10.0                  # m/s
    max_turn_rate: 1.0           # rad/s; commands are clipped to it
    step: 0.05                   # s of simulated time per step (command zero-order hold)
    duration: 200.0              # s of simulated time; 0 runs until stopped
    lockstep: true               # wait for the command to each observation before stepping
    lockstep_timeout: 2.0        # s of wall time to wait for that command
    real_time_factor: 1.0        # when lockstep is false: simulated seconds per wall second
    required_subscribers: ["odom=1"]  # start once each topic=count is met (tracker, recorder, ...)
    start_triggers: ['']         # e.g. [recorder/ready, tracker/ready]: wait until they hear every stream
    start_timeout: 30.0          # s of wall time to wait for them
    transient_local: false       # true: cmd_vel subscribed transient-local (with a transient-local controller)
    frame_id: map
    child_frame_id: base_link
    vehicle_x: -80.0             # m
    vehicle_y: 0.0               # m
    vehicle_heading: 1.5707963   # rad
    target_model: brownian       # brownian | sinusoidal | stationary
    target_noise: 5.0            # m/sqrt(s), brownian
    target_speed: 4.0            # m/s, sinusoidal
    observation: always          # always | exponential | alternating | once (t = 0 only)
    loss_rate: 0.01              # lambda_12, 1/s (exponential)
    recovery_rate: 0.1           # lambda_21, 1/s (exponential)
    seen_duration: 10.0          # s (alternating)
    unseen_duration: 5.0         # s (alternating)
    seed: 1
