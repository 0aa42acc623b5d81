# Paper Fig. 7 (§V-A): random n x n maps with 10% obstacles, 10 maps per size, sensing
# radius r in {15, 30} cells and field of view φ in {180°, 90°}; conv-SPP, the exact ILP
# with a time limit and greedy.  Random maps use 1 m cells, so sensing.radius_m = cells.
#
#   gasbench sweep experiments/fig7.yaml                  # all cores here
#   gasbench sweep experiments/fig7.yaml --scheduler tcp://HOST:8786   # a Dask cluster
#   gasbench report runs/sweeps/fig7                      # fig7a_configurations.png, fig7b_time.png
#
# 12 sizes x 10 maps x 4 (r, φ) x {conv-SPP, greedy} = 960 tasks, plus the exact ILP on the
# sizes up to 26 x 26 (7 x 10 x 4 = 280 tasks): as in the paper, whose brute force stopped
# there ("over an hour beyond 26 x 26"); ours stops at time_limit_s (status time_limit,
# counted in Fig. 7(b)'s legend).  Beyond 26 x 26 its 60 s limit would only add hours of
# incumbents that conv-SPP already matches.
name: fig7
description: Paper Fig. 7 - configurations and computation time vs map size (random maps, 10 per size)
kind: plan
scenarios: [random]
overrides:
  map.random.obstacle_fraction: 0.1
  map.random.connected: true
grid:
  - &maps
    map.random.n: [3, 5, 8, 10, 15, 20, 26, 30, 40, 50, 60, 70]
    map.random.seed: {start: 0, stop: 9}
    sensing.radius_m: [15, 30]
    sensing.fov_deg: [180, 90]
    planners: [conv-spp, greedy]
  - <<: *maps
    map.random.n: [3, 5, 8, 10, 15, 20, 26]
    planners: [exact]
planners: [conv-spp, exact, greedy]
tour: improved
time_limit_s: 60
timeout_s: 3600
