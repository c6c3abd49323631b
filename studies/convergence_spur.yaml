# Convergence of the fixed-step RK4 on spur sets, whose stiffness jumps are split (docs/model.md (5.21)):
# peak and minimum Kv against steps per mesh period for the spur pair without impacts (6000 r/min) and
# with double-sided impacts (12 000 r/min, 10 um TE), and for the paper set with straight teeth
# (docs/validation.md).
schema: 1
name: convergence-spur
gearset: pair_spur
factors:
  speed_rpm: [6000, 12000]
  te_amplitude_um: [0, 10]
  steps_per_period: [64, 77, 128, 256, 616, 2464]
design: full_factorial
solver: {transient_periods: 300, record_periods: 24}
