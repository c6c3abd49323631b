# The example set of Lin & Parker (1999), "Analytical characterization of the unique properties of
# planetary gear free vibration", J. Vib. Acoust. 121, 316-321, Table 1: a spur planetary set given by
# lumped values, not by teeth (docs/model.md, "Translational model"). Values from the paper are marked
# "LP99". LP99 gives I / r^2 of every body; the inertias below are those values times the base radius
# squared (carrier: times the carrier radius squared), so the model's I / r^2 are LP99's exactly.
model: translational
topology: planetary
halves: 1                          # LP99: one mesh per planet and kind
helix_angle_deg: 0.0               # LP99: spur
n_planets: 3                       # LP99's first example (also run with 4 and 5 planets)
# Tooth numbers only set the mesh phases (Campbell excitation) and pass the tooth checks; the radii
# the equations use are the lumped ones below. 41 / 49 / 139: z_s + z_r = 180 allows 3, 4 and 5 equally
# spaced planets, and the tooth ratios are close to LP99's base-radius ratios (sun/ring 0.295 vs 0.281).
z_sun: 41
z_planet: 49
z_ring: 139
module_mm: 2.1                     # with these teeth: sun base radius 39.1 mm, near LP99's 38.7 mm
pressure_angle_deg: 24.6           # the teeth's transverse angle equals LP99's operating angle
face_width_mm: 20.0                # not in LP99; unused with constant stiffness
addendum_coef: 1.0
# Lumped geometry (LP99). Note r_bs + r_bp = 88.85 mm exceeds r_c cos(alpha) = 80.4 mm: LP99's values
# are not one consistent tooth geometry; the carrier torque follows from them (docs/model.md T8).
base_radius_sun_mm: 38.7           # LP99: base diameter 77.4 mm
base_radius_planet_mm: 50.15       # LP99: 100.3 mm
base_radius_ring_mm: 137.5         # LP99: 275.0 mm
carrier_radius_mm: 88.4            # LP99: carrier diameter 176.8 mm
operating_pressure_angle_deg: 24.6 # LP99
waveform: constant                 # LP99: constant mesh stiffness
k_mean_sp_gn_m: 0.5                # LP99: 5e8 N/m
k_mean_rp_gn_m: 0.5                # LP99: 5e8 N/m
mass_sun_kg: 0.4                   # LP99
mass_ring_kg: 2.35                 # LP99
mass_carrier_kg: 5.43              # LP99
mass_planet_kg: 0.66               # LP99
inertia_sun_kgm2: 0.0005840991     # LP99: I/r^2 = 0.39 kg at r = 38.7 mm
inertia_planet_kgm2: 0.001534163725  # LP99: 0.61 kg at r = 50.15 mm
inertia_carrier_kgm2: 0.0491535824 # LP99: 6.29 kg at r = 88.4 mm (carrier alone)
inertia_ring_kgm2: 0.05671875      # LP99: 3.0 kg at r = 137.5 mm
bearing_stiffness_sun_n_m: 1.0e8       # LP99
bearing_stiffness_carrier_n_m: 1.0e8   # LP99
bearing_stiffness_ring_n_m: 1.0e8      # LP99
bearing_stiffness_planet_n_m: 1.0e8    # LP99 (radial and tangential)
torsional_stiffness_ring_nm_rad: 1.890625e7  # LP99: 1e9 N/m on u_r = r_br theta_r, i.e. 1e9 r_br^2
# LP99 has no damping (free vibration); for dynamics: 2 % on meshes and bearings, as the paper2016 set.
damping_ratio_mesh: 0.02
damping_ratio_bearing: 0.02
backlash_um: 0.0
# Not in LP99; chosen so the set can be run: 500 N m gives 4.3 kN per mesh (8.6 um at 5e8 N/m), and
# 3000 r/min gives a mesh frequency of 1583 Hz, clear of the natural frequencies (nearest 1475.7, 1896.0 Hz).
torque_nm: 500.0
speed_rpm: 3000.0
