# A conv-SPP parameter study in one sweep: its patience (LP rounds without progress
# before it stops) swept as a grid axis, greedy alongside as the reference.  The axis
# multiplies conv-SPP's tasks only: 2 sizes x 2 maps x (3 patience values + greedy once)
# = 16 tasks.  `gasbench report` gives the summary a row per patience value (greedy's
# rows leave the column empty, `·`) and draws Fig. 7 with a panel per value.
#
#   gasbench sweep experiments/convspp_params.yaml && gasbench report runs/sweeps/convspp_params
#   # another option, from the command line (write small floats with a dot: 1.0e-3, 0.001):
#   gasbench sweep experiments/convspp_params.yaml --grid planner_options.conv-spp.tau=0.001,0.01,0.1
name: convspp_params
description: conv-SPP patience 3 / 5 / 10 vs greedy on random 10x10 and 20x20 maps (2 maps per size)
kind: plan
scenarios: [random]
overrides:
  map.random.obstacle_fraction: 0.1
  map.random.connected: true
  sensing.radius_m: 15
grid:
  map.random.n: [10, 20]
  map.random.seed: {start: 0, stop: 1}
  planner_options.conv-spp.patience: [3, 5, 10]
planners: [conv-spp, greedy]
planner_options:
  conv-spp: {max_iterations: 50}
timeout_s: 600
