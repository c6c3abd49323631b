# Jumps and hysteresis: speed swept up and down through the resonance with the state continued from
# one speed to the next, at a light load so the teeth separate (docs/model.md section 5: coexisting steady states).
schema: 1
name: hysteresis-sweep
gearset: paper2016
set: {torque_nm: 400}
factors:
  speed_rpm: {linspace: [9000, 13000, 41]}
design: full_factorial
sweep: {factor: speed_rpm, direction: both}
solver: {transient_periods: 200, record_periods: 48}
outputs: {poincare_points: 48}
record: {rerun: save}
