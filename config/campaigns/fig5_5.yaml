# The dissertation's Fig. 5.5: P(hit the target within 10 s) from (r, phi) = (1, 0) against the wind
# intensity sigma_W, each sigma_W flown with its own optimal (stochastic) policy table, pure
# pursuit (GPP) beside it on the same noise.  The README's values (2000 runs each) are at
# these sigma_W.  A probability from 2000 runs has a binomial SE <= 0.011.
#   sdc-guidance campaign config/campaigns/fig5_5.yaml      # -> plots/hit_within.png
title: Fig. 5.5, W1 from (1, 0)
scenario: wind-w1
laws: [table, gpp]
runs: 2000
chunk_runs: 500
duration: 10.0          # s: the horizon is the 10 s of P(hit <= 10 s)
seed: 55
parameters:
  wind_intensity: [0.1, 0.3, 0.5, 0.8, 1.2, 2.0]
  initial_r: 1.0
  initial_phi: 0.0
  within: 10.0
