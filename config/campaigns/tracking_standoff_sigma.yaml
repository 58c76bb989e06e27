# Target tracking (dissertation ch. 4): standoff error against the target's noise sigma, with the
# table solved for each sigma ("table") against the shipped table solved for sigma = 5
# ("shipped"), on the same runs.  Each sigma solves one table (about a second).
title: standoff error against the target's sigma
scenario: tracking
laws: [shipped, table]
runs: 200
chunk_runs: 100
duration: 200.0
seed: 401
parameters:
  target_noise: [1.0, 2.5, 5.0, 7.5, 10.0]
  initial_distance: 80.0
  steady_start: 30.0
