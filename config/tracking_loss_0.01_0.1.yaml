# `sdc-guidance solve tracking-loss --config config/tracking_loss_0.01_0.1.yaml`
# Tracking under observation loss, the dissertation's §4.3.1 / §4.3.3 (SI units).  This is the built-in table
# 'builtin:observation_loss_0.01_0.1' of the tracker node.
problem: tracking-loss
parameters:
  speed: 10.0             # v, m/s
  target_noise: 5.0       # sigma, m/sqrt(s); also the spread of the recovery jump (A.1)
  nominal_distance: 50.0  # d, m
  r_min: 10.0             # m
  r_max: 90.0             # m
  discount: 1.0           # beta, 1/s
  control_penalty: 0.0    # epsilon
  loss_rate: 0.01          # lambda_12, 1/s
  recovery_rate: 0.1      # lambda_21, 1/s
  tau_max: 60.0           # s, reflective
  tau_step: 0.5           # s
  n_r: 81                 # dr = 1 m; finer (r, phi) grids gave worse closed loops (README)
  n_phi: 64
  n_controls: 21
solver:
  tolerance: 1.0e-6          # max |T V - V| over every (r, phi, tau) point
  max_sweeps: 50             # outer tau sweeps before giving up (no table is written then)
  max_plane_iterations: 100  # policy improvements per plane solve before giving up
output: tracking_loss_0.01_0.1.npz
