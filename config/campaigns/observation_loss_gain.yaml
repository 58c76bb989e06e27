# Observation loss (seed section 4.4): true distance to the target while it is lost, against
# the recovery rate lambda_21, for the anticipating policy over (r, phi, tau) solved for each
# (lambda_12, lambda_21) against holding the last observation with the continuous-observation
# table.  differences.csv: holding - anticipating = the gain of anticipating (paired runs).
# Each new lambda_21 solves one table (20-30 s on two cores), cached for later campaigns;
# lambda_21 = 0.1 is the built-in observation_loss_0.01_0.1 table.
title: observation-loss gain against lambda_21
scenario: observation-loss
laws: [anticipating, holding]
runs: 200
chunk_runs: 50
duration: 630.0         # s: 30 s of approach, then 600 s scored (as the closed-loop test)
seed: 11
parameters:
  loss_rate: 0.01
  recovery_rate: [0.05, 0.1, 0.2, 0.5]
  target_noise: 5.0
