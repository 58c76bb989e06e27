# `sdc-guidance demo --scenario config/demo_observation_loss.yaml` (dissertation §4.4)
# Brownian target lost at rate lambda_12 and found at rate lambda_21; the tracker uses the
# built-in table that anticipates exactly this loss process (solved and cached on first use).
duration: 300.0
simulator:
  target_model: brownian
  observation: exponential
  loss_rate: 0.05          # lambda_12, 1/s
  recovery_rate: 0.5       # lambda_21, 1/s
  seed: 4
tracker:
  policy_table: builtin:observation_loss_0.05_0.5
