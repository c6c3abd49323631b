# One external double-helical pair (herringbone), steel discs of the pitch diameters.
topology: pair
halves: 2
z_pinion: 31
z_gear: 67
module_mm: 4.0
pressure_angle_deg: 20.0
helix_angle_deg: 25.0
face_width_mm: 30.0            # one half
addendum_coef: 1.0
gap_mm: 30.0
k_mean_gn_m: 0.55              # one half-mesh, of the order of the ISO 6336-1 estimate for this width
twist_stiffness_pinion_nm_rad: 2.0e7   # steel body between the half centres (gap + B = 60 mm)
twist_stiffness_gear_nm_rad: 3.0e8
inertia_pinion_kgm2: 0.0087    # steel disc, r = 68.4 mm, 30 mm wide (one half)
inertia_gear_kgm2: 0.19        # steel disc, r = 147.9 mm, 30 mm wide (one half)
damping_ratio_mesh: 0.03
damping_ratio_twist: 0.02
mesh_damping: always
backlash_um: 15.0
torque_nm: 600.0
speed_rpm: 3000.0
waveform: trapezoid
stagger: 0.0
