# team_simulator defaults: five noisy unicycles agent0 … agent4 (dissertation §6.5, Fig. 6.4)
/**:
  ros__parameters:
    agents: 5
    namespace_prefix: agent
    step: 0.1
    duration: 40.0
    sigma_theta: 0.1
    sigma_v: 0.1
    speed: 2.5
    half_width: 10.0
    min_separation: 2.0
    heading_spread: 45.0
    seed: 1
    lockstep_timeout: 5.0
