# `sdc-guidance solve wind-w2 --config config/wind_w2_solve.yaml`
# Wind of known speed whose direction diffuses, model W2 (dissertation §5.4.2, Fig. 5.9). SI units.
problem: wind-w2
parameters:
  speed: 1.0                 # v, m/s (airspeed)
  min_turn_radius: 1.0       # rho_min, m
  wind_speed: 0.5            # v_w, m/s (< v)
  direction_intensity: 0.1   # sigma_theta, rad/sqrt(s)
  target_radius: 0.1         # delta, m
  r_max: 5.0                 # m, reflective
  r_step: 0.1                # Delta r, m (seed)
  phi_step: 0.08             # Delta phi, rad (seed); 78 cells
  gamma_step: 0.12           # Delta gamma, rad (seed); 52 cells
  n_controls: 21             # u in {-1, -0.9, ..., 1}, as for W1
solver:
  tolerance: 1.0e-6
  coarse_levels: 2
  evaluation: auto           # 3-D: BiCGSTAB (LU fill-in is prohibitive)
output: wind_w2.npz
