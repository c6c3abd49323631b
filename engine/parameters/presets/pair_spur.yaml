# One external spur pair: the classic single-mesh backlash oscillator of the gear-dynamics literature
# (Kahraman & Singh 1990; Ozguven & Houser 1988). Steel discs of the pitch diameters, 20 mm wide.
topology: pair
halves: 1                      # single mesh
z_pinion: 25
z_gear: 40
module_mm: 3.0
pressure_angle_deg: 20.0
helix_angle_deg: 0.0           # spur: a rectangular stiffness wave between one and two tooth pairs
face_width_mm: 20.0
addendum_coef: 1.0
k_mean_gn_m: 0.40              # ISO 6336-1 estimate c' (0.75 eps_alpha + 0.25) B with c' = 14 N/(mm um): 0.41
inertia_pinion_kgm2: 4.88e-4   # steel disc, r = 37.5 mm, 20 mm wide
inertia_gear_kgm2: 3.20e-3     # steel disc, r = 60 mm, 20 mm wide
damping_ratio_mesh: 0.05       # a typical mesh damping ratio of the literature's oscillator
mesh_damping: always
backlash_um: 20.0              # half of the total backlash
torque_nm: 40.0                # lightly loaded, so that impacts appear near resonance (about 14 400 r/min)
speed_rpm: 6000.0              # pinion speed
waveform: trapezoid
