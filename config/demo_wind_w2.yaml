# `sdc-guidance demo --scenario config/demo_wind_w2.yaml` (dissertation ch. 5, model W2)
# A Dubins vehicle (1 m/s, rho_min = 1 m) flies to the goal disc (delta = 0.1 m) in wind of
# speed 0.5 m/s whose direction diffuses; wind_guidance uses the shipped W2 policy table.
kind: wind
duration: 30.0
simulator:
  wind_model: w2
  wind_speed: 0.5            # v_w, m/s
  direction_intensity: 0.1   # sigma_theta, rad/sqrt(s)
  wind_direction: 1.5707963  # blowing toward +y: a crosswind for the start below
  vehicle_x: -3.0
  vehicle_y: 1.0
  vehicle_heading: 0.0
  seed: 3
guidance:
  law: table                 # or gpn / opn for the deterministic-model laws
