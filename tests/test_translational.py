"""The translational model (docs/model.md, "Translational model"): Lin & Parker (1999)'s natural
frequencies and modal structure, the rigid-support limit (the rotational model of section 3), static load
sharing with pin position errors against an independent static solve, the single-helical thrust, the
rigid-body modes, Parker's excitation rule from the eigenspaces, and bad input through the CLI."""

from __future__ import annotations

import json
import math
import subprocess
from collections import Counter

import numpy as np
import pytest
from conftest import herringbone_exe

from herringbone.model.assembly import assemble, static_solution
from herringbone.model.modes import campbell, modal_analysis, mode_groups
from herringbone.model.translational import load_sharing_factor, static_load_sharing, static_mesh_forces
from herringbone.parameters.gearset import SUPPORT_STIFFNESS_NAMES
from herringbone.parameters.loading import load_gearset

# Lin & Parker (1999), Table 1 set with three planets: natural frequencies (Hz) by mode type.
LP99_ROTATIONAL_HZ = (1475.7, 1930.3, 2658.3, 7462.8, 11775.3)        # and the 0 Hz rigid rotation
LP99_TRANSLATIONAL_HZ = (743.2, 1102.4, 1896.0, 2276.4, 6986.3, 9647.9)  # each of multiplicity 2


def cli(*args):
    return subprocess.run([herringbone_exe(), *args], capture_output=True, text=True, timeout=120)


def modes_json(*sets):
    argv = ["modes", "lin_parker_1999", "--json"]
    for s in sets:
        argv += ["--set", s]
    p = cli(*argv)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


# ------------------------------------------------------------------------------ LP99 frequencies
def test_lp99_three_planets_natural_frequencies_within_0_05_percent():
    """LP99's published N = 3 frequencies: 5 rotational modes (multiplicity 1) besides the rigid
    rotation and 6 translational modes (multiplicity 2), no planet modes, 17 vibratory DOF."""
    d = modes_json()
    assert d["dof"] == 17 and d["n_coords"] == 18 and d["rigid_modes"] == ["rotation"]
    rot = [m for m in d["modes"] if m["kind"] == "rotational"]
    tra = [m for m in d["modes"] if m["kind"] == "translational"]
    assert not [m for m in d["modes"] if m["kind"] == "planet"]
    assert [m["multiplicity"] for m in rot] == [1] * 5
    assert [m["multiplicity"] for m in tra] == [2] * 6
    for ours, ref in zip([m["frequency_hz"] for m in rot], LP99_ROTATIONAL_HZ):
        assert abs(ours / ref - 1.0) < 5e-4, (ours, ref)
    for ours, ref in zip([m["frequency_hz"] for m in tra], LP99_TRANSLATIONAL_HZ):
        assert abs(ours / ref - 1.0) < 5e-4, (ours, ref)
    assert all(m["family"] == "in_phase" for m in d["modes"])


@pytest.mark.parametrize("n_planets", [4, 5])
def test_lp99_four_and_five_planets_modal_structure(n_planets):
    """LP99's structure for N equally spaced planets: 5 rotational modes (multiplicity 1), 6
    translational pairs (2) and 3 planet modes of multiplicity N - 3; 3 (N + 3) - 1 vibratory DOF."""
    d = modes_json(f"n_planets={n_planets}")
    assert d["dof"] == 3 * (n_planets + 3) - 1
    count = Counter((m["kind"], m["multiplicity"]) for m in d["modes"])
    assert count == {("rotational", 1): 5, ("translational", 2): 6, ("planet", n_planets - 3): 3}


def test_lp99_planet_mode_frequencies_do_not_depend_on_the_number_of_planets():
    """In a planet mode the central members are at rest and each planet moves on its own springs, so
    the planet-mode frequencies are the same for N = 4 and N = 5 (LP99)."""
    f4 = [m["frequency_hz"] for m in modes_json("n_planets=4")["modes"] if m["kind"] == "planet"]
    f5 = [m["frequency_hz"] for m in modes_json("n_planets=5")["modes"] if m["kind"] == "planet"]
    assert len(f4) == 3 and np.allclose(f4, f5, rtol=1e-9)


def test_paper_set_translational_modal_families():
    """Double-helical paper set with a floating sun: 23 coordinates, 22 DOF; in-phase family 4
    rotational modes (plus the rigid rotation) and 5 translational pairs, twist/axial family 4
    rotational-type modes and 2 planet pairs (multiplicity N - 1 = 2), no translational twist modes."""
    m = assemble(load_gearset("paper2016", {"model": "translational"}))
    assert m.n_coords == 23 and m.n_dof == 22
    count = Counter((g[0].family, g[0].kind, g[0].multiplicity) for g in mode_groups(modal_analysis(m)))
    assert count == {("in_phase", "rotational", 1): 4, ("in_phase", "translational", 2): 5,
                     ("twist", "rotational", 1): 4, ("twist", "planet", 2): 2}


# ------------------------------------------------------------------------------ rigid-support limit
def _all_supports(value, **extra):
    return load_gearset("paper2016", {"model": "translational", **{k: value for k in SUPPORT_STIFFNESS_NAMES},
                                      **extra})


def test_every_support_rigid_is_the_rotational_model():
    """Every support rigid removes every translation: the coordinates, M, G, F_ext and the natural
    frequencies are the rotational model's (section 3) to round-off."""
    rot = assemble(load_gearset("paper2016"))
    tr = assemble(_all_supports("rigid"))
    assert tr.coord_names == rot.coord_names
    assert np.allclose(tr.M, np.diag(rot.mass), rtol=1e-13, atol=0)
    assert np.allclose(tr.G, rot.G, rtol=0, atol=1e-14)
    assert np.allclose(tr.G_coast, rot.G, rtol=0, atol=1e-14)
    assert np.allclose(tr.f_ext, rot.f_ext, rtol=1e-12, atol=1e-9)
    f_rot = np.array([x.frequency_hz for x in modal_analysis(rot)])
    f_tr = np.array([x.frequency_hz for x in modal_analysis(tr)])
    assert np.abs(f_tr / f_rot - 1.0).max() < 1e-9


def test_supports_of_1e14_n_per_m_give_the_rotational_frequencies_to_1e_5():
    """Stiff but elastic supports (1e14 N/m, 1e14 N m/rad for the ring): each rotational frequency is
    matched by one of the translational model to 1e-5 (the error scales as k_mesh / k_support)."""
    f_rot = np.array([x.frequency_hz for x in modal_analysis(assemble(load_gearset("paper2016")))])
    f_tr = np.array([x.frequency_hz for x in modal_analysis(assemble(_all_supports(1e14)))])
    nearest = np.array([f_tr[np.argmin(np.abs(f_tr - f))] for f in f_rot])
    assert np.abs(nearest / f_rot - 1.0).max() < 1e-5


# ------------------------------------------------------------------------------ static load sharing
@pytest.mark.parametrize("pins", [1e9, "rigid"])
@pytest.mark.parametrize("planet,error_um", [(0, 20.0), (1, -35.0), (2, 7.5)])
def test_three_planets_floating_sun_share_equally_whatever_one_tangential_pin_error(pins, planet, error_um):
    """N = 3, floating sun: the sun's two force balances and its torque fix the three planets' sun-mesh
    forces (statically determinate), so a tangential pin error cannot change the sharing: k_gamma = 1."""
    errors = [0.0, 0.0, 0.0]
    errors[planet] = error_um
    gs = load_gearset("paper2016", {"model": "translational", "bearing_stiffness_planet_n_m": pins,
                                    "planet_pin_error_tangential_um": errors})
    kg = static_load_sharing(assemble(gs))
    assert abs(kg["sp"] - 1.0) < 1e-6 and abs(kg["rp"] - 1.0) < 1e-6


def _independent_lp_static_forces(gs):
    """Sun-mesh forces of a spur, one-half set from LP99's deflection formulas, written apart from the
    engine: LP99's coordinates and signs (planet u^LP99 = -u of section 3), every coordinate kept, every
    support a spring, and the singular stiffness solved by least squares (the rigid rotation carries
    no force). The carrier torque is the one that leaves that rotation unloaded."""
    N = gs.n_planets
    rbs, rbr, rc = gs.base_radius_sun_mm * 1e-3, gs.base_radius_ring_mm * 1e-3, gs.carrier_radius_mm * 1e-3
    al = math.radians(gs.operating_pressure_angle_deg)
    # coordinates: sun x y u, ring x y u, carrier x y u, planet n: zeta eta u (LP99 sign)
    S, R, C = 0, 3, 6
    P = lambda n: 9 + 3 * n  # noqa: E731
    dim = 9 + 3 * N
    springs = []                          # (row, k, offset)
    ks, kr = gs.k_mean_sp_gn_m * 1e9, gs.k_mean_rp_gn_m * 1e9
    e_r = np.array(gs.planet_pin_error_radial_um or [0.0] * N) * 1e-6
    e_t = np.array(gs.planet_pin_error_tangential_um or [0.0] * N) * 1e-6
    sun_rows = []
    for n in range(N):
        psi = 2 * math.pi * n / N
        r = np.zeros(dim)
        r[S:S + 3] = [-math.sin(psi - al), math.cos(psi - al), 1.0]
        r[P(n):P(n) + 3] = [-math.sin(al), -math.cos(al), 1.0]
        springs.append((r, ks, 0.0))
        sun_rows.append(r)
        r = np.zeros(dim)
        r[R:R + 3] = [-math.sin(psi + al), math.cos(psi + al), 1.0]
        r[P(n):P(n) + 3] = [math.sin(al), -math.cos(al), -1.0]
        springs.append((r, kr, 0.0))
        kp = gs.bearing_stiffness_planet_n_m
        r = np.zeros(dim)
        r[C:C + 2] = [math.cos(psi), math.sin(psi)]
        r[P(n)] = -1.0
        springs.append((r, kp, e_r[n]))
        r = np.zeros(dim)
        r[C:C + 3] = [-math.sin(psi), math.cos(psi), 1.0]
        r[P(n) + 1] = -1.0
        springs.append((r, kp, e_t[n]))
    for i, k in ((S, gs.bearing_stiffness_sun_n_m), (S + 1, gs.bearing_stiffness_sun_n_m),
                 (R, gs.bearing_stiffness_ring_n_m), (R + 1, gs.bearing_stiffness_ring_n_m),
                 (R + 2, gs.torsional_stiffness_ring_nm_rad / rbr ** 2),
                 (C, gs.bearing_stiffness_carrier_n_m), (C + 1, gs.bearing_stiffness_carrier_n_m)):
        r = np.zeros(dim)
        r[i] = 1.0
        springs.append((r, float(k), 0.0))
    K = sum(k * np.outer(r, r) for r, k, _ in springs)
    f = -sum(k * off * r for r, k, off in springs)
    _, sv, Vt = np.linalg.svd(K)
    rigid = Vt[-1]
    assert sv[-1] < 1e-9 * sv[0] < sv[-2]
    load = np.zeros(dim)
    load[S + 2] = gs.torque_nm / rbs
    load[C + 2] = -(load @ rigid) / rigid[C + 2]     # the carrier torque that balances the set
    assert abs(load[C + 2] * rc + 2 * gs.torque_nm * rc * math.cos(al) / rbs) < 1e-9 * gs.torque_nm
    q = np.linalg.lstsq(K, f + load, rcond=1e-12)[0]
    forces = np.array([ks * (r @ q) for r in sun_rows])
    return forces


@pytest.mark.parametrize("n_planets,sun", [(3, 1e8), (4, 0.0), (5, 0.0), (4, 1e8)])
def test_supported_sun_or_more_planets_share_as_an_independent_static_solve(n_planets, sun):
    """A supported sun (N = 3), or a floating sun with N = 4 or 5, leaves the sharing statically
    indeterminate: one tangential pin error of 20 um gives a k_gamma > 1, the same as an independent
    linear static solve of LP99's equations."""
    errors = [20.0] + [0.0] * (n_planets - 1)
    gs = load_gearset("lin_parker_1999", {"n_planets": n_planets, "bearing_stiffness_sun_n_m": sun,
                                          "planet_pin_error_tangential_um": errors})
    model = assemble(gs)
    F_ref = _independent_lp_static_forces(gs)
    kg_ref = n_planets * F_ref.max() / F_ref.sum()
    F = static_mesh_forces(model)
    assert np.allclose(F[model.kind_index == 0], F_ref, rtol=1e-8)
    assert abs(load_sharing_factor(model, F) - kg_ref) < 1e-9
    assert kg_ref > 1.01


def test_positive_tangential_pin_error_unloads_its_planet():
    """e_t > 0 puts the pin ahead in the sense of rotation, so that planet carries less (supported sun)."""
    gs = load_gearset("lin_parker_1999", {"planet_pin_error_tangential_um": [10.0, 0.0, 0.0]})
    model = assemble(gs)
    F = static_mesh_forces(model)[model.kind_index == 0]
    assert F[0] < F[1] and abs(F[1] - F[2]) < 1e-9 * F[1]


@pytest.mark.parametrize("spec,extra", [
    ("lin_parker_1999", {"n_planets": 4}),
    ("lin_parker_1999", {"n_planets": 5, "bearing_stiffness_sun_n_m": 0.0}),
    ("paper2016", {"model": "translational", "bearing_stiffness_sun_n_m": 5e8}),
])
def test_radial_pin_errors_leave_the_sharing_equal(spec, extra):
    """A radial pin error moves the planet along its carrier radius; one pressure angle for both meshes
    lets a planet rotation absorb it in both meshes, so k_gamma = 1 whatever the supports."""
    n = extra.get("n_planets", 3)
    errors = [10.0, -5.0, 20.0, 0.0, 3.0][:n]
    model = assemble(load_gearset(spec, {**extra, "planet_pin_error_radial_um": errors}))
    kg = static_load_sharing(model)
    assert abs(kg["sp"] - 1.0) < 1e-9 and abs(kg["rp"] - 1.0) < 1e-9


def test_static_state_with_equal_sharing_gives_every_half_mesh_F0():
    """Without pin errors and with equally spaced planets every half-mesh carries
    F_0 = T_0 / (H N r_bs cos(beta_b)), as in the rotational model."""
    model = assemble(load_gearset("paper2016", {"model": "translational"}))
    F = static_mesh_forces(model)
    assert np.allclose(F[model.kind_index == 0], model.F0, rtol=1e-9)


# ------------------------------------------------------------------------------ axial coupling
@pytest.mark.parametrize("sun_axial", [1e9, "rigid"])
def test_single_helical_thrust_goes_to_the_sun_not_the_planets(sun_axial):
    """Single-helical set: each planet's sun and ring mesh forces are equal with opposite axial
    components, so the planets carry no net axial mesh force; the sun's is T_0 tan(beta_b) / r_bs."""
    gs = load_gearset("paper2016", {"model": "translational", "halves": 1, "axial_stiffness_sun_n_m": sun_axial})
    model = assemble(gs)
    F = static_mesh_forces(model)
    gen = -model.G_full.T @ F                  # mesh forces on every (full) coordinate
    idx = {nm: i for i, nm in enumerate(model.full_names)}
    bb = math.radians(model.geometry.beta_b_deg)
    thrust = gs.torque_nm * math.tan(bb) / model.lumped.r_bs
    assert abs(abs(gen[idx["sun_z"]]) / thrust - 1.0) < 1e-9
    for n in range(1, gs.n_planets + 1):
        assert abs(gen[idx[f"p{n}_z"]]) < 1e-9 * thrust


def test_axial_shift_enters_the_meshes_as_a_rotation():
    """An axial shift z of a body of hand h changes each of its mesh deflections exactly as the rotation
    u = -h tan(beta_b) z would (the axial coupling's sign convention)."""
    model = assemble(load_gearset("paper2016", {"model": "translational", "halves": 1,
                                                "axial_stiffness_sun_n_m": 1e9}))
    idx = {nm: i for i, nm in enumerate(model.full_names)}
    tb = math.tan(math.radians(model.geometry.beta_b_deg))
    G = model.G_full
    # sun: right hand (h = +1) for its single half
    assert np.allclose(G[:, idx["sun_z"]], -tb * G[:, idx["sun_L"]], atol=1e-15)
    # a planet mates a right-hand sun, so it is left-hand (h = -1); its u here is section 3's (-u^LP99)
    assert np.allclose(G[:, idx["p1_z"]], -tb * G[:, idx["p1_L"]], atol=1e-15)


# ------------------------------------------------------------------------------ flanks, rigid modes
def test_drive_and_coast_deflections_differ_by_the_radial_approach():
    """Moving centres: the coast line of action mirrors the drive one, and d_drive - d_coast =
    2 sin(alpha) cos(beta_b) (approach of sun and planet centres) on every sun mesh."""
    model = assemble(load_gearset("paper2016", {"model": "translational"}))
    rng = np.random.default_rng(1)
    q = rng.normal(size=model.n_coords) * 1e-5
    qf = model.T @ q
    idx = {nm: i for i, nm in enumerate(model.full_names)}
    lp = model.lumped
    cb = math.cos(math.radians(model.geometry.beta_b_deg))
    diff = (model.G - model.G_coast) @ q
    for m, (kind, p) in enumerate(zip(model.phasing.kinds, model.phasing.planets)):
        if kind != "sp":
            continue
        psi = model.phasing.psi_rad[p - 1]
        approach = qf[idx["sun_x"]] * math.cos(psi) + qf[idx["sun_y"]] * math.sin(psi) - qf[idx[f"p{p}_zeta"]]
        assert abs(diff[m] - 2 * math.sin(lp.alpha) * cb * approach) < 1e-12 * np.abs(q).max()


def test_no_axial_support_anywhere_adds_the_axial_rigid_mode():
    """With no axial support on any body (sun, planets and ring float axially) the set has, besides the
    rotation, one axial rigid-body mode; each carries no spring or mesh force and no external load, and
    the static state and the modes have no content along them."""
    free = {k: 0.0 for k in ("axial_stiffness_sun_n_m", "axial_stiffness_planet_n_m", "axial_stiffness_ring_n_m")}
    model = assemble(load_gearset("paper2016", {"model": "translational", **free}))
    assert model.rigid_mode_names == ("rotation", "axial")
    R = model.rigid_modes
    assert np.abs(model.K_mean @ R).max() < 1e-9 * np.abs(model.K_mean).max()
    assert np.abs(model.f_ext @ R).max() < 1e-9 * np.abs(model.f_ext).max()
    assert model.n_dof == model.n_coords - 2 == 22
    q = static_solution(model)
    assert np.abs(R.T @ model.M @ q).max() < 1e-12 * np.abs(model.M @ q).max()
    modes = modal_analysis(model)
    assert len(modes) == model.n_dof and min(m.frequency_hz for m in modes) > 1.0


@pytest.mark.parametrize("spec,n_planets", [("lin_parker_1999", 3), ("lin_parker_1999", 5)])
def test_two_laterally_floating_central_members_are_a_mechanism(spec, n_planets):
    """Sun and carrier both floating: each planet's meshes constrain their relative lateral position only
    through first harmonics of its angle, so whatever N two zero-stiffness mechanisms remain (the
    stiffness matrix has them: checked here without the input check), and the input is refused."""
    from herringbone.errors import InputError
    from herringbone.model.translational import assemble_translational
    from herringbone.parameters.loading import gearset_from_mapping, gearset_mapping

    data = gearset_mapping(spec)[0]
    data.update(n_planets=n_planets, bearing_stiffness_sun_n_m=0.0, bearing_stiffness_carrier_n_m=0.0)
    with pytest.raises(InputError, match="only one central member may float"):
        gearset_from_mapping(data)
    gs = gearset_from_mapping(data, check_physics=False)
    with pytest.raises(InputError, match="2 mechanism"):
        assemble_translational(gs)


# ------------------------------------------------------------------------------ Parker's rule
def _expected(kind, family, l, z_s, N, s):
    if family == "in_phase" and abs(math.cos(math.pi * l * s)) < 1e-9:
        return False
    if family == "twist" and abs(math.sin(math.pi * l * s)) < 1e-9:
        return False
    r = (l * z_s) % N
    if kind == "rotational":
        return r == 0
    if kind == "translational":
        return r in (1, N - 1)
    return r != 0 and (family == "twist" or r not in (1, N - 1))


@pytest.mark.parametrize("z_sun", [29, 31, 33, 37])
@pytest.mark.parametrize("n_planets", [3, 4, 5])
@pytest.mark.parametrize("stagger", [0.0, 0.25, 0.5])
def test_parker_excitation_rule_from_the_eigenspaces(z_sun, n_planets, stagger):
    """Mesh harmonic l excites, in the in-phase family (cos(pi l s) != 0), rotational modes iff l z_s / N
    is an integer, translational ones iff (l z_s +- 1) / N is, planet modes otherwise; in the twist/axial
    family (sin(pi l s) != 0) rotational modes iff l z_s / N is an integer, planet modes otherwise."""
    z_p = 60 - z_sun
    gs = load_gearset("paper2016", {"model": "translational", "z_sun": z_sun, "z_planet": z_p,
                                    "z_ring": z_sun + 2 * z_p, "module_mm": 3.0, "n_planets": n_planets,
                                    "stagger": stagger})
    model = assemble(gs)
    seen = set()
    for c in campbell(model, harmonics=8):
        seen.add((c.kind, c.family))
        assert c.excited == _expected(c.kind, c.family, c.harmonic, z_sun, n_planets, stagger), c
    assert {("rotational", "in_phase"), ("translational", "in_phase"), ("rotational", "twist"),
            ("planet", "twist")} <= seen


# ------------------------------------------------------------------------------ bad input
BAD = [
    (["inspect", "lin_parker_1999", "--set", "bearing_stiffness_sun_n_m=-1e8"], "bearing_stiffness_sun_n_m"),
    (["inspect", "lin_parker_1999", "--set", "axial_stiffness_planet_n_m=stiff"], "axial_stiffness_planet_n_m"),
    (["inspect", "lin_parker_1999", "--set", "planet_pin_error_tangential_um=[5, 0]"],
     "planet_pin_error_tangential_um"),
    (["modes", "lin_parker_1999", "--set", "n_planets=4"] + ["--set", "planet_pin_error_radial_um=[1, 2, 3]"],
     "planet_pin_error_radial_um"),
    (["inspect", "lin_parker_1999", "--set", "base_radius_sun_mm=150"], "base_radius_sun_mm"),
    (["inspect", "lin_parker_1999", "--set", "base_radius_ring_mm=40"], "base_radius_ring_mm"),
    (["inspect", "lin_parker_1999", "--set", "carrier_radius_mm=45"], "carrier_radius_mm"),
    (["inspect", "paper2016", "--set", "carrier_radius_mm=170"], "carrier_radius_mm"),
    (["inspect", "paper2016", "--set", "planet_pin_error_tangential_um=[1, 0, 0]"],
     "planet_pin_error_tangential_um"),
    (["inspect", "pair_helical", "--set", "model=translational", "--set", "mass_sun_kg=3"], "mass_sun_kg"),
    (["inspect", "paper2016", "--set", "mass_pinion_kg=3"], "mass_pinion_kg"),
    (["inspect", "paper2016", "--set", "model=translational", "--set", "halves=1"], "axial_stiffness_sun_n_m"),
    (["inspect", "paper2016", "--set", "model=translational", "--set", "mass_sun_kg=0"], "mass_sun_kg"),
    (["inspect", "paper2016", "--set", "model=transitional"], "model"),
]


@pytest.mark.slow
@pytest.mark.parametrize("argv,key", BAD, ids=[b[1] + str(i) for i, b in enumerate(BAD)])
def test_bad_translational_input_is_one_line_naming_the_key(argv, key):
    """Negative or non-numeric stiffness, a pin-error list of the wrong length, contradicting lumped
    radii, rotational-only parameters or those of the other topology, a single-helical sun left
    axially floating: exit 2, one line on stderr naming the key, no traceback."""
    p = cli(*argv)
    assert p.returncode == 2, (p.returncode, p.stdout[-500:], p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in p.stderr, p.stderr


# ------------------------------------------------------------------------------ neglected rotating-frame terms
def test_rotating_frame_terms_split_translational_pairs_in_proportion_to_carrier_speed():
    """The neglected Coriolis terms are skew: at zero carrier speed they change nothing, and at small
    speed each translational pair splits by an amount proportional to the speed (first order), while the
    single rotational modes move only at second order."""
    from herringbone.model.translational import rotating_frame_frequencies_hz

    model = assemble(load_gearset("lin_parker_1999"))
    f0 = np.array([m.frequency_hz for m in modal_analysis(model)])
    assert np.allclose(rotating_frame_frequencies_hz(model, 0.0), f0, rtol=1e-9)
    pair = 743.16                          # near the lowest translational pair, Hz
    rot = f0[np.argmin(np.abs(f0 - 1475.75))]   # the lowest rotational mode

    def split_and_shift(omega):
        f = rotating_frame_frequencies_hz(model, omega)
        near = np.sort(f[np.argsort(np.abs(f - pair))[:2]])
        return near[1] - near[0], abs(f[np.argmin(np.abs(f - rot))] - rot)

    s1, r1 = split_and_shift(2.0)
    s2, r2 = split_and_shift(4.0)
    assert s1 > 0.1 and abs(s2 / s1 - 2.0) < 0.01
    assert abs(r2 / r1 - 4.0) < 0.05


def test_single_rigid_mode_interface_is_refused_for_the_translational_model():
    """Code written for one rigid mode (``rigid_mode``: shooting, continuation) reads neither the
    pin-error offsets nor the coast-flank rows, so a translational model refuses it with an input
    error naming ``model`` instead of giving numbers of the wrong physics."""
    from herringbone.errors import InputError

    model = assemble(load_gearset("lin_parker_1999"))
    with pytest.raises(InputError, match="model"):
        model.rigid_mode  # noqa: B018
    assert model.rigid_modes.shape == (model.n_coords, 1)


# ------------------------------------------------------------------------------ the translational pair
PAIR_SUPPORTS = ("bearing_stiffness_pinion_n_m", "bearing_stiffness_gear_n_m", "axial_stiffness_pinion_n_m",
                 "axial_stiffness_gear_n_m")


def _pair(value, **extra):
    return load_gearset("pair_helical", {"model": "translational", "mass_pinion_kg": 8.8, "mass_gear_kg": 41.0,
                                         **{k: value for k in PAIR_SUPPORTS}, **extra})


def test_pair_with_rigid_supports_is_the_rotational_pair():
    """Every support of the pair rigid: section 7's pair (coordinates, M, G, F_ext, frequencies)."""
    rot = assemble(load_gearset("pair_helical"))
    tr = assemble(_pair("rigid"))
    assert tr.coord_names == rot.coord_names
    assert np.allclose(tr.M, np.diag(rot.mass), rtol=1e-13, atol=0)
    assert np.allclose(tr.G, rot.G, atol=1e-14) and np.allclose(tr.f_ext, rot.f_ext, rtol=1e-12)
    f_rot = np.array([m.frequency_hz for m in modal_analysis(rot)])
    f_tr = np.array([m.frequency_hz for m in modal_analysis(tr)])
    assert np.abs(f_tr / f_rot - 1.0).max() < 1e-9


def test_pair_with_stiff_bearings_gives_the_rotational_frequencies_to_1e_5():
    """Bearings and axial supports of 1e14 N/m: each of the rotational pair's frequencies is matched."""
    f_rot = np.array([m.frequency_hz for m in modal_analysis(assemble(load_gearset("pair_helical")))])
    f_tr = np.array([m.frequency_hz for m in modal_analysis(assemble(_pair(1e14)))])
    nearest = np.array([f_tr[np.argmin(np.abs(f_tr - f))] for f in f_rot])
    assert np.abs(nearest / f_rot - 1.0).max() < 1e-5


def test_single_helical_pair_thrust_is_equal_and_opposite():
    """One helix half: the mesh puts T_0 tan(beta_b) / r_b1 axially on the pinion and the opposite on
    the gear; the static mesh force is F_0 = T_0 / (r_b1 cos(beta_b))."""
    gs = _pair(5e8, halves=1)
    model = assemble(gs)
    F = static_mesh_forces(model)
    assert np.allclose(F, model.F0, rtol=1e-9)
    gen = -model.G_full.T @ F
    idx = {nm: i for i, nm in enumerate(model.full_names)}
    thrust = gs.torque_nm * math.tan(math.radians(model.geometry.beta_b_deg)) / model.base_radius_m["pinion"]
    assert abs(abs(gen[idx["pinion_z"]]) / thrust - 1.0) < 1e-9
    assert abs(gen[idx["pinion_z"]] + gen[idx["gear_z"]]) < 1e-9 * thrust


def test_double_helical_pair_floating_axially_has_the_axial_rigid_mode():
    """Herringbone pair with neither body held axially: the axial shift of both is a rigid mode; one
    axially floating pinion is not (its axial shift is a twist of its halves, which the twist spring
    resists)."""
    both = assemble(_pair(5e8, axial_stiffness_pinion_n_m=0.0, axial_stiffness_gear_n_m=0.0))
    assert both.rigid_mode_names == ("rotation", "axial")
    one = assemble(_pair(5e8, axial_stiffness_pinion_n_m=0.0))
    assert one.rigid_mode_names == ("rotation",) and one.n_dof == one.n_coords - 1


@pytest.mark.slow
def test_pair_floating_laterally_is_refused_through_the_cli():
    """A pair member with no bearing slides across the line of action (a mechanism): exit 2, one line."""
    p = cli("modes", "pair_helical", "--set", "model=translational", "--set", "bearing_stiffness_gear_n_m=0",
            "--set", "mass_gear_kg=40")
    assert p.returncode == 2 and "bearing_stiffness_gear_n_m" in p.stderr and len(p.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_translational_set_from_a_yaml_file(tmp_path):
    """model: translational and 'rigid' supports are read from a YAML file like any parameter."""
    from importlib import resources

    text = (resources.files("herringbone.parameters") / "presets" / "lin_parker_1999.yaml").read_text()
    f = tmp_path / "lp_rigid_ring.yaml"
    f.write_text(text.replace("bearing_stiffness_ring_n_m: 1.0e8", "bearing_stiffness_ring_n_m: rigid"))
    p = cli("modes", str(f), "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["n_coords"] == 16 and d["dof"] == 15


def test_shooting_refuses_a_full_mass_matrix_naming_model():
    """Shooting runs the translational model (tests/test_translational_orbits.py) with the kernel's
    diagonal M^-1, as the ensemble does; rigid pins on an elastic carrier with unequally spaced planets
    make M full, and such a variant is refused with an InputError naming ``model``."""
    from herringbone.errors import InputError
    from herringbone.orbits.shooting import ShootingBatch

    angles = [0.0, 360.0 * 45 / 132, 360.0 * 90 / 132]        # (z_s + z_r) psi / 360 integer
    gs = load_gearset("paper2016", {"model": "translational", "bearing_stiffness_planet_n_m": "rigid",
                                    "planet_angles_deg": angles})
    with pytest.raises(InputError, match="diagonal") as ei:
        ShootingBatch([gs])
    assert ei.value.key == "model"
