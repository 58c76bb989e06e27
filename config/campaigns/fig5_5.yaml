# The dissertation's Fig. 5.5: P(hit the target within 10 s) from (r, phi) = (1, 0) against the wind
# intensity sigma_W, each sigma_W flown with its own optimal (stochastic) policy table, pure
# pursuit (GPP) beside it on the same noise.  docs/wind.md's values (bench/wind_monte_carlo.py,
# 10000 runs each, its own random seeds) are at these sigma_W.  A probability from 10000 runs
# has a binomial SE <= 0.005; the whole campaign takes about 10 s on one core.
#   sdc-guidance campaign config/campaigns/fig5_5.yaml      # -> plots/hit_within.png
title: Fig. 5.5, W1 from (1, 0)
scenario: wind-w1
laws: [table, gpp]
runs: 10000
chunk_runs: 1000
duration: 10.0          # s: the horizon is the 10 s of P(hit <= 10 s)
seed: 55
parameters:
  wind_intensity: [0.1, 0.3, 0.5, 0.8, 1.2, 2.0]
  initial_r: 1.0
  initial_phi: 0.0
  within: 10.0
