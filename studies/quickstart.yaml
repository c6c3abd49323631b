# The README's first study: the paper's gear set, TW against SW over the speed range (30 variants).
schema: 1
name: quickstart
description: >
  Peak dynamic factor of the paper's double-helical planetary set against input speed, for the
  trapezoid (TW) and sinusoidal (SW) mesh stiffness, through the planet-mode resonance near 11 600 r/min.
gearset: paper2016
factors:
  speed_rpm: {linspace: [2000, 16000, 15]}
  waveform: [trapezoid, sinusoid]
design: full_factorial
solver: {record_periods: 48}
outputs: {poincare_points: 48, harmonics: 8, subharmonics: 4, time_series: {rows: [4, 5, 20, 21], decimate: 2}}
record: {rerun: save}
