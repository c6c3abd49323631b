# The example of Lin, Wang, Dowell et al. (J. Harbin Inst. Tech. 23(4), 2016), docs/model.md section 6.
# Values the paper gives are marked "paper". Its Table 1 (module, inertias, torque, twist stiffness,
# stagger) is missing; each assumed value says why it was chosen.
topology: planetary
halves: 2                      # paper: double-helical
n_planets: 3                   # paper
z_sun: 23                      # paper
z_planet: 43                   # paper
z_ring: 109                    # paper
pressure_angle_deg: 20.0       # paper (normal)
helix_angle_deg: 16.0          # paper
face_width_mm: 20.0            # paper, one helix half
addendum_coef: 1.0             # standard full-depth teeth, no profile shift
# Assumed: with m_n = 4.70 mm the paper's own criterion (P17) on the S-P mesh gives its beta0 = 48.5 deg
# (the R-P mesh would need 4.09 mm); this is the module that makes the paper's numbers consistent.
module_mm: 4.70
# Assumed: gap between the helix halves (tool run-out for hobbing herringbones); drawing only.
gap_mm: 40.0
k_mean_sp_gn_m: 0.32           # paper (mean stiffness of one half-mesh)
k_mean_rp_gn_m: 0.45           # paper
# Assumed: the gear bodies between the halves as torsion tubes of steel (G = 79 GPa) over the distance
# between half centres (gap + B = 60 mm): sun solid to its root radius (50.4 mm), J = 1.0e-5 m^4;
# planet a rim of 91-99 mm radius, J = 4.3e-5 m^4. Stagger 0 keeps them out of the fundamental response.
twist_stiffness_sun_nm_rad: 1.3e7
twist_stiffness_planet_nm_rad: 5.7e7
# Assumed: planet inertia per half chosen so that the in-phase planet mode
# sqrt((k_sp + k_rp) cos^2(beta_b) / m_p,half) / 2 pi equals the mesh frequency at the paper's global
# resonance, 11 600 r/min (3672 Hz): 0.01304 kg m^2 per half, a thin-rimmed steel planet (bore ~182 mm).
inertia_planet_kgm2: 0.01304
mass_planet_kg: 2.70           # assumed: the whole planet of that rim, 1.35 kg per half, steel
# Assumed: steel disc of the sun's pitch radius (56.2 mm), 20 mm wide, per half.
inertia_sun_kgm2: 0.00247
# Assumed: two steel carrier plates of 200 mm radius, 15 mm thick, without the planets.
inertia_carrier_kgm2: 0.0592
damping_ratio_mesh: 0.02       # paper (xi)
damping_ratio_twist: 0.02      # paper (zeta)
mesh_damping: always           # the paper's Kelvin-Voigt mesh: the damper acts in the gap too
backlash_um: 10.0              # paper: b_n = 10 um on each flank (half of the total backlash)
# Assumed: input torque. Chosen so the set runs loaded (static deflection about twice the backlash
# gap left to close), as the paper's Kv levels suggest, with no tooth separation at 6000 r/min.
torque_nm: 1500.0
speed_rpm: 6000.0              # paper's example speed
te_amplitude_um: 0.0           # paper: errors enter only as "tooth space errors"; none given
te_phase_deg: 0.0
waveform: trapezoid            # the paper's TW (compare: waveform: sinusoid)
sinusoid_phase: aligned        # SW shares mean, range and fundamental phase with the TW (docs/model.md section 2)
stagger: 0.0                   # assumed: aligned apex
# --- translational model (docs/model.md, "Translational model"). The paper's model is rotational, and
# so is this preset's default; the values below are used only with `--set model=translational`.
model: rotational
# Assumed: the floating sun of a herringbone planetary set: no radial bearing (it centres itself on the
# planets, which is what equalises the load of three planets) and no axial bearing (it finds its axial
# position between the opposite thrusts of its two helix halves).
bearing_stiffness_sun_n_m: 0.0
axial_stiffness_sun_n_m: 0.0
# Assumed: rolling bearings of this size (bores of 80-180 mm) are 0.5-2 GN/m radially. The planet
# bearing, two roller rows in the 182 mm planet bore, 1 GN/m radially and tangentially on the pin; the
# carrier's two support bearings 0.5 GN/m; axial stiffness of the planet bearings (ribs or thrust
# washers) lower, 0.2 GN/m.
bearing_stiffness_planet_n_m: 1.0e9
bearing_stiffness_carrier_n_m: 5.0e8
axial_stiffness_planet_n_m: 2.0e8
# Assumed: the ring is bolted into the housing: rigid laterally, axially and in rotation (as in the
# rotational model). Its mass and inertia are given for studies that free it.
bearing_stiffness_ring_n_m: rigid
axial_stiffness_ring_n_m: rigid
torsional_stiffness_ring_nm_rad: rigid
mass_ring_kg: 25.8             # assumed: steel rim, 266.5-290 mm radius, 80 mm wide (two halves and the gap)
inertia_ring_kgm2: 2.0         # assumed: the same rim, whole ring
damping_ratio_bearing: 0.02    # assumed: as the paper's mesh and twist damping
mass_sun_kg: 3.12              # assumed: the two steel discs of inertia_sun_kgm2 (1.56 kg per half)
mass_carrier_kg: 29.6          # assumed: two steel plates, 200 mm radius, 15 mm thick (as inertia_carrier_kgm2's note)
