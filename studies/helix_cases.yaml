# All three helix cases: the helix angle through both self-consistent critical angles beta0_sp and
# beta0_rp (named levels put a variant exactly on case 2 of that mesh).
schema: 1
name: helix-cases
gearset: paper2016
set: {torque_nm: 800}
factors:
  speed_rpm: {linspace: [2000, 16000, 29]}
  helix_angle_deg: [10, 16, 25, 35, 42, beta0_sp, beta0_rp, 50, 55]
  waveform: [trapezoid]
design: full_factorial
solver: {record_periods: 48}
outputs: {poincare_points: 48, harmonics: 8, subharmonics: 4}
record: {rerun: save}
