# The single-mesh backlash oscillator (Kahraman & Singh 1990): a lightly loaded spur pair swept up and
# down through its mesh resonance (~14 400 r/min pinion). The frequency response bends to lower
# frequency (a softening nonlinearity: the teeth separate), with a jump up on the way down and a jump
# down on the way up, and coexisting responses between them.
schema: 1
name: pair-backlash-sweep
gearset: pair_spur
set: {waveform: sinusoid, sinusoid_ratio: 0.2, torque_nm: 20}
factors:
  speed_rpm: {linspace: [7000, 19000, 61]}
design: full_factorial
sweep: {factor: speed_rpm, direction: both}
solver: {transient_periods: 300, record_periods: 48}
outputs: {poincare_points: 48}
record: {rerun: save}
