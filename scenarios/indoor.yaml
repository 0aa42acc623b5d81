# Paper §VI-A: an industrial building, 123 x 40 cells of 0.5 m, 1126 free cells.
# The paper's map is unpublished; maps/indoor.* is a deterministic stand-in made by
# scenarios/make_maps.py (a 61.5 m x 20 m corridor building with rooms and pipe runs).
name: indoor
description: Industrial building (paper §VI-A stand-in), 123x40 cells of 0.5 m, 1126 free, pipes along walls
base: default.yaml
map:
  ros: maps/indoor.yaml
  ascii: null
  cell_size_m: 0.5
  unknown_blocks_beam: true
  obstacle_height_m: 2.5          # walls and machines taller than the beam
  pipes: maps/indoor_pipes.yaml
sensing:
  headings: 4                     # |Θ| (paper §VI)
  radius_m: 10.0                  # r (paper §VI)
  fov_deg: 90.0                   # φ (paper §VI)
  sweep_step_deg: 1.0             # pan step; 1° is 17 cm between beams at 10 m
  pan_rate_deg_s: 3.0             # a slow PTU sweep: 30 s per 90° sector
  sensor_height_m: 1.0            # beam origin above the floor (Husky + PTU)
  # Aim at the pipework: where a level probe meets a wall or machine within r, the beam is
  # tilted to meet it at the pipes' (and leaks') height, as an inspector aims the TDLAS;
  # elsewhere it meets the floor at r.  Without it, beams cross the pipe height only once.
  aim_height_m: 0.5
motion:
  move_time_s: 1.0                # t_c: 0.5 m at the Husky's 0.5 m/s
  rotate_time_s: 3.0              # t_r: 90° at ~0.5 rad/s
  start: [1.75, 10.25, 0.0]       # west end of the main corridor, facing east
gas:
  sources:
    count: 4                      # paper: 4 sources per run
    placement: near_walls
    pipes_only: true              # leaks sit on the pipe runs along the walls
    min_spacing_m: 4.0
    height_m: 0.5                 # pipes run at about knee height along the walls
    rate_g_s: [0.1, 0.5]          # a ~1 mm hole in a 1-3 bar(g) line: 0.1-0.5 g/s (9-46 L/min)
  wind:
    speed_m_s: [0.1, 0.5]         # indoor air movement in a ventilated hall
    direction_deg: [0.0, 360.0]
    # Indoor air at 0.1-0.5 m/s is highly turbulent relative to its mean speed (wind
    # direction fluctuations sigma_theta of 20-25 deg, from ventilation, machines and
    # wakes of equipment); by the sigma_theta method that is Pasquill-Gifford class A-B.
    stability: [A, B]
  min_wind_m_s: 0.1
  sigma0_m: 0.3                   # jet mixing of a pressurised leak: ~0.2x wide within 1.5 m
  line_of_sight: true             # walls stop the gas
  # gas.reflect_walls, unset, follows line_of_sight: the wall a leak sits on neither
  # absorbs its gas nor lets the wind through, so a wind into it turns along it and the
  # face reflects the gas (gas.py).  false zeroes the gas behind the face instead: a fifth
  # to two fifths of it in a wind along the wall, most of it in a wind into the wall.
  # Plume meander (AERMOD, gas.py) is off: AERMOD's random plume spreads a share
  # f_r = 2 sv^2 / (u^2 + 2 sv^2) of the gas evenly around the leak, which is right for
  # hour-long averages, but a TDLAS beam is a ~0.3 s snapshot of the instantaneous,
  # coherent plume.  Set it (AERMOD's floor is 0.2 m/s) to study averaged readings.
  sigma_v_m_s: 0.0
sensor:
  background_ppm_m: 100.0         # paper: ~100 ppm·m ambient + offset
  noise_std_ppm_m: 20.0
  threshold_ppm_m: 1000.0         # paper: 1000 ppm·m
  max_range_m: 30.0
trials:
  count: 10
  seed: 0
