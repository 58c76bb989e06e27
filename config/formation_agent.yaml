# formation_agent defaults (dissertation §6.5).  Per agent set neighbours and nominal_distances, e.g.
#   ros2 run sdc_guidance formation_agent --ros-args -r __ns:=/agent0 \
#     -p "neighbours:=[agent1,agent2,agent3,agent4]" -p "nominal_distances:=[5.0,8.09,8.09,5.0]"
/**:
  ros__parameters:
    mode: cuf
    dt: 0.1
    lam: 100.0
    sigma_theta: 0.1
    sigma_v: 0.1
    q: 100.0
    beta: 0.5
    horizon: 10.0
    cuf_horizons: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]
    eps_r: 0.1
    eps_theta_deg: 10.0
    eps_v: 0.1
    k_p: 1.0
    k_v: 1.0
    neighbour_timeout: 1.0
    pair_neighbours: false   # answer at once (wall time); lockstep over DDS: true (contract.py)
    frame_id: map
    publish_path: true
