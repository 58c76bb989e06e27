# A target whose sigma switches from 1 to 5 m/sqrt(s) at t = 100 s: the adaptive tracker
# re-solves for 1 early, then back towards 5 once the estimate's interval leaves the band;
# fixed (shipped, sigma 5) and matched (an oracle switching with the target) on the same runs.
title: adaptive tracking, sigma switching 1 -> 5 at 100 s
scenario: adaptive-tracking
laws: [fixed, adaptive, matched]
runs: 20
chunk_runs: 10
duration: 200.0
seed: 2203
parameters:
  target_noise: 1.0
  switch_time: 100.0
  target_noise_after: 5.0
