# Convergence of the fixed-step RK4: peak Kv against steps per mesh period at speeds below, at and
# above the planet-mode resonance, TW and SW (docs/validation.md).
schema: 1
name: convergence
gearset: paper2016
factors:
  speed_rpm: [4000, 8000, 11600, 14000]
  waveform: [trapezoid, sinusoid]
  steps_per_period: [48, 64, 96, 128, 192, 256, 384, 512, 1024]
design: full_factorial
solver: {transient_periods: 300, record_periods: 24}
outputs: {poincare_points: 24}
