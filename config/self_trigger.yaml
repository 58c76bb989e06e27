# ROS 2 parameter file for `ros2 run sdc_guidance self_trigger --ros-args --params-file ...`
# Self-triggered sample-and-hold feedback of the dissertation's ch. 7 (see README, "Self-triggered sampling").
/**:
  ros__parameters:
    system: cart                 # cart (eq. 7.52) | linear (Tabuada's system, §7.5.1)
    rule: ab                     # ab = Theorem 7.4.1 | cd = Theorem 7.4.2 | periodic (§7.5.1)
    placement: outside           # d_alpha outside alpha_v (eq. 7.50, reproduces §7.5) | inside (7.39)
    K: -1.0                      # 1/s; -1 = the example's (linear 7.5025, cart 0.25)
    L_m: -1.0                    # 1/s^2; -1 = the example's (linear 34; unused by rule ab)
    theta: -1.0                  # -1 = the example's (linear 0.0028, cart 0.009)
    d_alpha: -1.0                # -1 = the example's (1 for both)
    k1: -1.0                     # cart gains, 1/s; -1 = 0.5
    k2: -1.0
    max_interval: 10.0           # s; cap on tau_i (rule cd never samples again at x = 0)
    frame_id: ''                 # required frame of state samples; '' = any
    max_sample_age: 1.0          # s; older samples are dropped (and a new one requested)
    transient_local: false       # true: control, ~/next_update, sample_request transient-local (recording)
    diagnostics_period: 1.0      # s
