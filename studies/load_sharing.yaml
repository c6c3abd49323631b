# Load sharing of the paper's set with real bearings (docs/model.md section 8; docs/validation.md,
# "Load sharing of the paper set"): a tangential pin error on planet 1 against a floating or a
# supported sun, three and four planets, through the speed range of the paper's resonance.
# N = 5 is not in it: five planets of these teeth collide (tip diameter 219.6 mm over a spacing of
# 189.6 mm), so the paper's set cannot carry them.
schema: 1
name: load-sharing
description: >
  Static and dynamic load-sharing factors (k_gamma, k_gamma_dyn), bearing forces and the sun orbit of
  paper2016 with model translational, for a tangential pin error of 0, 25 and 50 um on planet 1, a
  floating sun (no radial bearing) against one on a 1 GN/m bearing, and N = 3, 4 planets, 2000 to
  16 000 r/min (swept up, each point started from its neighbour's end state).
gearset: paper2016
set: {model: translational}
factors:
  planet_pin_error_tangential_um: {planet: 1, values: [0, 25, 50]}
  bearing_stiffness_sun_n_m: [0, 1.0e9]       # 0: floating; 1 GN/m: a rolling bearing of this size
  n_planets: [3, 4]
  speed_rpm: [2000, 4000, 6000, 8000, 9000, 9500, 10000, 10500, 11000, 11500, 12000, 12500, 13000,
              14000, 15000, 16000]
design: full_factorial
sweep: up
# steps per period from the highest mode (auto); 200 transient periods from the neighbour's state
# (the first point, 2000 r/min, from the static state: 200 periods there are 0.3 s, twelve time
# constants of the slowest mode)
solver: {transient_periods: 200, record_periods: 24}
outputs: {poincare_points: 24}
