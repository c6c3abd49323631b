# Thousands of variants: peak Kv and contact regime over backlash and speed (4096 variants).
schema: 1
name: backlash-speed-map
gearset: paper2016
set: {torque_nm: 600}
factors:
  backlash_um: {linspace: [0, 60, 32]}
  speed_rpm: {linspace: [2000, 16000, 128]}
design: full_factorial
solver: {transient_periods: 300, record_periods: 24}
outputs: {poincare_points: 24, harmonics: 4, subharmonics: 2}
record: {rerun: save}
