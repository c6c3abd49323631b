# The backlash case of hysteresis_sweep.yaml followed by pseudo-arclength continuation of the periodic
# orbit in speed (batched shooting, Floquet multipliers): the fold pair that bounds the coexisting
# responses, the stability of every branch point, and the bifurcations between (docs/periodic_orbits.md).
schema: 1
name: hysteresis-continuation
gearset: paper2016
set: {torque_nm: 400}
factors:
  speed_rpm: {linspace: [9000, 13000, 21]}
design: full_factorial
sweep: {factor: speed_rpm, direction: up}
solver: {method: continuation, continuation_step_rpm: 100}
record: {rerun: save}
