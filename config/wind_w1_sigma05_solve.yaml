# `sdc-guidance solve wind-w1 --config config/wind_w1_sigma05_solve.yaml`
# Dubins vehicle to a target disc in Brownian wind, model W1 (dissertation §5.3.2, Fig. 5.4b). SI units.
problem: wind-w1
parameters:
  speed: 1.0              # v, m/s (airspeed)
  min_turn_radius: 1.0    # rho_min, m; turn rate u v / rho_min with |u| <= 1
  wind_intensity: 0.5     # sigma_W, m/sqrt(s): the policy becomes GPP (Fig. 5.4b)
  target_radius: 0.1      # delta, m (absorbing, V = 0)
  r_max: 5.0              # m, reflective (see sdc_guidance/models/wind.py for the choice)
  r_step: 0.02            # Delta r, m (seed)
  phi_step: 0.025         # Delta phi, rad (seed); 252 cells
  n_controls: 21          # u in {-1, -0.9, ..., 1}
solver:
  tolerance: 1.0e-6       # max |T V - V|, s; no table is written above it
  coarse_levels: 2        # policy iteration on grids coarsened by 2 and 4 first
  evaluation: auto        # direct (2-D) | iterative (BiCGSTAB) | auto
output: wind_w1_sigma05.npz
