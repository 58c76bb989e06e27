# `sdc-guidance solve tracking --config config/tracking_solve.yaml`
# Continuous-observation tracking problem, the dissertation's §4.3.2 (SI units).
problem: tracking
parameters:
  speed: 10.0             # v, m/s
  target_noise: 5.0       # sigma, m/sqrt(s)
  nominal_distance: 50.0  # d, m
  r_min: 10.0             # m; also sets u_max = v / r_min
  r_max: 90.0             # m
  discount: 1.0           # beta, 1/s
  control_penalty: 0.0    # epsilon; 1.0 gives the smooth policy of Fig. 4.3 (right)
  n_r: 161
  n_phi: 128
  n_controls: 21
solver:
  method: policy_iteration   # or value_iteration (the dissertation's method, much slower)
  tolerance: 1.0e-6          # max |T V - V|
  coarse_levels: 2
output: tracking_eps0.npz
