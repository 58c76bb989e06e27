# `sdc-guidance demo --scenario config/self_trigger_demo.yaml` (the dissertation's §7.5, cart)
# The cart (eq. 7.52) from |x(0)| = 5, sampled by self_trigger with the A/B rule of
# Theorem 7.4.1; sampled_plant owns sim time and steps in lockstep with the node.
kind: self_trigger
duration: 10.0
simulator:                   # sampled_plant
  system: cart
  initial_norm: 5.0
  seed: 1
guidance:                    # self_trigger
  rule: ab
  placement: outside
