# Paper §VI-B: a forest area of about 900 m² at 0.5 m, trees as obstacles, 3494 free cells.
# The paper's "81 x 33 cells" cannot hold 3494 free cells; maps/outdoor.* is a 60 x 60
# stand-in (30 m x 30 m, 106 tree cells) made by scenarios/make_maps.py.
name: outdoor
description: Forest area (paper §VI-B stand-in), 60x60 cells of 0.5 m (900 m²), 3494 free, trees as obstacles
base: default.yaml
map:
  ros: maps/outdoor.yaml
  ascii: null
  cell_size_m: 0.5
  unknown_blocks_beam: true
  obstacle_height_m: 6.0          # tree trunks
sensing:
  headings: 4
  radius_m: 10.0
  fov_deg: 90.0
  sweep_step_deg: 1.0
  pan_rate_deg_s: 3.0
  sensor_height_m: 1.0
motion:
  move_time_s: 1.0
  rotate_time_s: 3.0
  start: [0.25, 0.25, 0.0]
gas:
  sources:
    count: 4
    placement: uniform
    min_spacing_m: 5.0
    height_m: 0.3                 # leaks near the ground (buried line, valve)
    rate_g_s: [0.1, 0.4]
  wind:
    speed_m_s: [0.5, 2.0]         # light air under a canopy
    direction_deg: [0.0, 360.0]
    stability: [C, D]             # slightly unstable to neutral daytime conditions
  min_wind_m_s: 0.3
  sigma0_m: 0.15
  line_of_sight: false            # gas passes between trunks
  # Plume meander (AERMOD, gas.py) is off: AERMOD's random plume spreads a share
  # f_r = 2 sv^2 / (u^2 + 2 sv^2) of the gas evenly around the leak, which is right for
  # hour-long averages, but a TDLAS beam is a ~0.3 s snapshot of the instantaneous,
  # coherent plume.  Set it (AERMOD's floor is 0.2 m/s) to study averaged readings.
  sigma_v_m_s: 0.0
sensor:
  background_ppm_m: 100.0
  noise_std_ppm_m: 20.0
  threshold_ppm_m: 1000.0
  max_range_m: 30.0
trials:
  count: 1
  seed: 0
