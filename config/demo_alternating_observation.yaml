# `sdc-guidance demo --scenario config/demo_alternating_observation.yaml` (dissertation Fig. 4.10)
# Target on a sinusoidal path at 4 m/s, seen for 10 s then lost for 5 s, over and over; the
# tracker anticipates loss with the 0.01/0.1 table, as in the seed.
duration: 200.0
simulator:
  target_model: sinusoidal
  target_speed: 4.0
  observation: alternating
  seen_duration: 10.0
  unseen_duration: 5.0
tracker:
  policy_table: builtin:observation_loss_0.01_0.1
