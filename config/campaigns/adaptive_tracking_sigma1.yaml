# Issue 22's check, through the off-line twin of the node (sim/adaptive_twin.py): a sigma = 1
# target, the tracker adapting (adapt_to_target: true, band 25 %, window 30 s, the new table
# 5 s of run time after the decision) against the shipped table (sigma 5) and the table of
# the true sigma, on the same 100 targets.  About 1 CPU-minute per 10 runs of one law.
title: adaptive tracking, sigma = 1
scenario: adaptive-tracking
laws: [fixed, adaptive, matched]
runs: 100
chunk_runs: 25
duration: 200.0
seed: 2201
parameters:
  target_noise: 1.0
