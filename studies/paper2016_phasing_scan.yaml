# The brute-force reference of studies/paper2016_phasing_optimum.yaml: the same gear set, solver and speed
# grid, every combination of stagger (0.05 apart), helix angle (5 deg apart) and planet count (2730 variants).
schema: 1
name: paper2016-phasing-scan
description: >
  Peak dynamic factor of the paper's set over 4000-16 000 r/min on a grid of stagger, helix angle and
  planet count: the landscape the optimisation study searches (docs/optimization.md).
gearset: paper2016
factors:
  n_planets: [3, 4]
  helix_angle_deg: {linspace: [10, 30, 5]}
  stagger: {linspace: [0, 1, 21]}
  speed_rpm: {linspace: [4000, 16000, 13]}
design: full_factorial
solver: {record_periods: 48}
