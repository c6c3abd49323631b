# A gear-set file with a misspelt key (modul_mm), for the error-location tests.
topology: pair
halves: 1
z_pinion: 25
z_gear: 50
modul_mm: 3.0
pressure_angle_deg: 20.0
helix_angle_deg: 0.0
face_width_mm: 20.0
k_mean_gn_m: 0.4
inertia_pinion_kgm2: 0.001
inertia_gear_kgm2: 0.008
backlash_um: 10.0
torque_nm: 100.0
speed_rpm: 3000.0
