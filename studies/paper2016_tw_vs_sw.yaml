# The paper's comparison (its Figs. 8-10): TW against SW from 2000 to 16 000 r/min.
schema: 1
name: paper2016-tw-vs-sw
description: The paper's example set, trapezoid against sinusoidal stiffness, 57 speeds.
gearset: paper2016
factors:
  speed_rpm: {linspace: [2000, 16000, 57]}
  waveform: [trapezoid, sinusoid]
design: full_factorial
solver: {record_periods: 48}
outputs: {poincare_points: 48, harmonics: 8, subharmonics: 4,
          time_series: {rows: [32, 33], decimate: 2}}   # 6000 r/min, TW and SW (the paper's Fig. 8)
record: {rerun: save}
