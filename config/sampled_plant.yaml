# ROS 2 parameter file for `ros2 run sdc_guidance sampled_plant --ros-args --params-file ...`
# The §7.5 plants, sampled on request, owning sim time (/clock); lockstep with self_trigger.
/**:
  ros__parameters:
    system: cart                 # cart (eq. 7.52) | linear (Tabuada's system, §7.5.1)
    sigma: -1.0                  # -1 = the dissertation's (linear 0.1, cart 0.4)
    sigma_x: -1.0                # linear only; -1 = 0.1
    initial_state: [0.0]         # x(0); one value = random direction of norm initial_norm
    initial_norm: 5.0            # |x(0)|
    step: 0.001                  # s; Euler-Maruyama step (linear system: use ~2e-5)
    clock_period: 0.01           # s of sim time between /clock messages
    duration: 10.0               # s of sim time
    lockstep_timeout: 2.0        # s of wall time to wait for an answer
    timeout_hold: 0.1            # s; after a timeout, hold the input this long and sample again
    required_subscribers: ['state=1']
    start_triggers: ['self_trigger/ready']
    start_timeout: 30.0          # s of wall time
    transient_local: false       # must match self_trigger's transient_local
    frame_id: ''
    seed: 1
