# Adaptive against fixed (the shipped table, sigma 5) and matched tables over the target's
# sigma, and a target whose sigma switches 1 -> 5 at t = 100 s, through the off-line twin of
# the node (sim/adaptive_twin.py).  Each run is one twin run (about 3-6 s of CPU here), so
# the run count is modest (20 per point; docs/adaptive_tracking.md).
title: adaptive tracking over sigma
scenario: adaptive-tracking
laws: [fixed, adaptive, matched]
runs: 20
chunk_runs: 10
duration: 200.0
seed: 2202
parameters:
  target_noise: [1.0, 2.5, 10.0]
