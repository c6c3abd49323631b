# Which stagger, helix angle and planet count minimise the worst peak dynamic factor of the paper's set
# from 4000 to 16 000 r/min? An optimisation over Optuna (docs/optimization.md discusses the result
# against the phasing rules of docs/model.md and against the brute-force scan paper2016_phasing_scan.yaml).
schema: 1
name: paper2016-phasing-optimum
description: >
  Minimise the worst (over 13 speeds) peak dynamic factor of the sun-planet meshes over stagger,
  helix angle and planet count, with the worst ring-planet peak as a second objective (a Pareto front).
gearset: paper2016
solver: {record_periods: 48}
optimize:
  variables:
    stagger: {uniform: [0, 1]}
    helix_angle_deg: {uniform: [10, 30]}
    n_planets: [3, 4]
  evaluate:
    grid: {speed_rpm: {linspace: [4000, 16000, 13]}}
  objectives:
    - {column: kv_max_sp, reduce: max}
    - {column: kv_max_rp, reduce: max}
  constraints:
    - {column: sep_frac_sp, reduce: max, le: 0.0}     # no tooth separation on the sun meshes at any speed
  trials: 64
  trials_per_round: 8
  sampler: {kind: tpe, seed: 1, startup_trials: 16}
