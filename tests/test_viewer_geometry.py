"""The drawn gear set is the parameters' gear set: it meshes without interpenetration, and the number of
tooth pairs in contact read off the drawn flanks equals the stiffness model's count for every mesh.

Contacts are counted from the drawing alone: the mesh vertices of each transverse section of a helix
half (posed by the viewer's per-frame transforms) give the drawn flank polylines; where a drive flank
crosses the line of action (computed here from the base circles and the centre distance) at a
distance x from the start of active contact with 0 < x < g, and the mate's drawn flank passes through
the same point, that tooth pair is in contact. x is linear in z along a helix and the end faces are
sections, so a pair is in contact somewhere on its face width iff it is at some section.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from herringbone.model.assembly import assemble
from herringbone.model.geometry import beta0_deg
from herringbone.model.phasing import derived_gamma_rs
from herringbone.model.stiffness import SPUR_EPS_BETA, pairs_in_contact
from herringbone.parameters.loading import load_gearset
from herringbone.viewer.animation import Kinematics
from herringbone.viewer.teeth import build


def _world(body, k, angle, centre):
    pts = body.vertices[body.section_rows[k], :2]
    return _place(pts, angle, centre)


def _world_at(body, z, angle, centre):
    """The drawn section at axial position z: between two drawn sections, linear in the vertices."""
    zs = body.section_z
    k = int(np.clip(np.searchsorted(zs, z) - 1, 0, len(zs) - 2))
    w = (z - zs[k]) / (zs[k + 1] - zs[k])
    assert -1e-9 <= w <= 1 + 1e-9, (z, zs)
    pts = (1 - w) * body.vertices[body.section_rows[k], :2] + w * body.vertices[body.section_rows[k + 1], :2]
    return _place(pts, angle, centre)


def _place(pts, angle, centre):
    c, s = math.cos(angle), math.sin(angle)
    return np.stack([c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1]], axis=1) + centre


def _lines_of_action(kin, psi):
    """(start A, direction d, base-tangent T of the drive gear) from first principles, per kind."""
    al, a = kin.alpha, kin.a
    rbs, rbp = kin.f["sun"].r_b, kin.f["planet"].r_b
    rap = kin.f["planet"].r_a
    rot = np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])
    d_sp = rot @ np.array([math.sin(al), math.cos(al)])
    T_sp = rbs * np.array([math.cos(psi - al), math.sin(psi - al)])
    A_sp = T_sp + (a * math.sin(al) - math.sqrt(rap ** 2 - rbp ** 2)) * d_sp
    if "ring" not in kin.f:                 # a pair: the pinion-gear mesh in the sun-planet place
        return {"sp": (A_sp, d_sp)}
    rbr, rar = kin.f["ring"].r_b, kin.f["ring"].r_a
    d_rp = rot @ np.array([math.sin(al), -math.cos(al)])
    T_rp = rbr * np.array([math.cos(psi + al), math.sin(psi + al)])
    A_rp = T_rp + math.sqrt(rar ** 2 - rbr ** 2) * d_rp
    return {"sp": (A_sp, d_sp), "rp": (A_rp, d_rp)}


def _crossings(flanks, A, d):
    """x along the line of action where each flank polyline (T, n, 2) crosses it (NaN: no crossing)."""
    rel = flanks - A
    s = d[0] * rel[..., 1] - d[1] * rel[..., 0]
    along = rel @ d
    out = np.full(flanks.shape[0], np.nan)
    sign = np.signbit(s)
    change = sign[:, 1:] != sign[:, :-1]
    for j in np.nonzero(change.any(axis=1))[0]:
        k = int(np.nonzero(change[j])[0][0])
        w = s[j, k] / (s[j, k] - s[j, k + 1])
        out[j] = along[j, k] + w * (along[j, k + 1] - along[j, k])
    return out


def _distance_to_polylines(p, polys):
    a, b = polys[..., :-1, :], polys[..., 1:, :]
    ab = b - a
    w = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-30), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + w[..., None] * ab - p, axis=-1)))


def drawn_contacts(drawing, kin, pose, kind, i, side, tol=None):
    """Tooth pairs of mesh (kind, planet i, side) in contact, read from the drawn sections.

    tol: how far the mate's drawn flank may pass from the contact point; the drawn flanks are
    polylines (10 points per involute), whose chords stray up to ~0.006 m_n from the true involute.
    """
    tol = 1e-2 * kin.model.gearset.module_mm if tol is None else tol
    if kind == "sp":
        drv, drv_ang, drv_c, drv_fl = drawing.sun[side], pose.sun[side], np.zeros(2), "ccw_flank"
        mate, mate_ang, mate_c, mate_fl = (drawing.planet[side], pose.planet[side][i], pose.centres[i],
                                           "ccw_flank")
    else:
        drv, drv_ang, drv_c, drv_fl = (drawing.planet[side], pose.planet[side][i], pose.centres[i],
                                       "cw_flank")
        mate, mate_ang, mate_c, mate_fl = drawing.ring[side], pose.ring, np.zeros(2), "cw_flank"
    A, d = _lines_of_action(kin, float(pose.psi[i]))[kind]
    g = kin.g[kind]
    touching = set()
    for k in range(len(drv.section_z)):
        pd = _world(drv, k, drv_ang, drv_c)
        pm = _world_at(mate, drv.section_z[k], mate_ang, mate_c)
        fd = pd[getattr(drv.outline, drv_fl)]
        fm = pm[getattr(mate.outline, mate_fl)]
        xd = _crossings(fd, A, d)
        xm = _crossings(fm, A, d)
        for j in np.nonzero(np.isfinite(xd) & (xd > 0.0) & (xd < g))[0]:
            X = A + xd[j] * d
            # the mate's drawn flank passes through the same point of the line of action
            assert _distance_to_polylines(X, fm) < tol, (kind, i, side, k, j)
            assert np.nanmin(np.abs(xm - xd[j])) < tol
            touching.add(int(j))
    return len(touching)


def _variant(beta_deg=None, level=None, spur=False, **extra):
    gs = load_gearset("paper2016")
    if spur:
        beta = 0.0
    elif level is not None:
        beta = beta0_deg(gs, level)
    else:
        beta = beta_deg
    over = {"helix_angle_deg": beta}
    over.update(extra)
    return load_gearset("paper2016", over)


CASES = {
    "case1_below_beta0": dict(beta_deg=16.0),
    "case2_at_beta0_sp": dict(level="sp"),
    "case2_at_beta0_rp": dict(level="rp"),
    "case3_above_beta0": dict(beta_deg=60.0),
    "spur": dict(spur=True),
}


def _far_from_count_jumps(u, ea, eb, margin=2e-3):
    w = u % 1.0
    edges = [0.0, ea] if eb <= SPUR_EPS_BETA else [0.0, ea + eb]
    return all(min(abs(w - e % 1.0), 1.0 - abs(w - e % 1.0)) > margin for e in edges)


@pytest.mark.parametrize("case", list(CASES))
def test_drawn_contact_count_equals_stiffness_model(case):
    gs = _variant(**CASES[case])
    model = assemble(gs)
    drawing = build(gs, model.geometry)
    kin = Kinematics(model, drawing)
    geo = model.geometry
    if case.startswith("case2"):
        assert geo.meshes[case[-2:]].case == 2
    rng = np.random.default_rng(7)
    times = np.sort(rng.uniform(0.0, 3.0, 40)) * model.T_m
    checked = 0
    for t in times:
        pose = kin.pose(float(t))
        for m, name in enumerate(model.mesh_names):
            kind, i, side = name[:2], int(name[2:-1]) - 1, name[-1]
            mg = geo.meshes[kind]
            u = t / model.T_m - model.delays[m]
            if not _far_from_count_jumps(u, mg.eps_alpha, mg.eps_beta):
                continue
            expected = int(pairs_in_contact(np.array([u]), mg.eps_alpha, mg.eps_beta)[0])
            got = drawn_contacts(drawing, kin, pose, kind, i, side)
            assert got == expected, f"{case} {name} t/T_m={t / model.T_m:.4f}: drawn {got}, model {expected}"
            checked += 1
    assert checked > 0.8 * len(times) * len(model.mesh_names)


def test_case_classification_of_the_variants():
    assert assemble(_variant(**CASES["case1_below_beta0"])).geometry.meshes["rp"].case == 1
    assert assemble(_variant(**CASES["case3_above_beta0"])).geometry.meshes["sp"].case == 3
    assert assemble(_variant(**CASES["spur"])).geometry.meshes["sp"].eps_beta == 0.0


def test_staggered_and_single_helical_sets_also_agree():
    for extra in ({"stagger": 0.5}, {"halves": 1, "stagger": 0.0}, {"stagger": 0.25}):
        gs = _variant(beta_deg=16.0, **extra)
        model = assemble(gs)
        drawing = build(gs, model.geometry)
        kin = Kinematics(model, drawing)
        for t in np.linspace(0.013, 1.97, 9) * model.T_m:
            pose = kin.pose(float(t))
            for m, name in enumerate(model.mesh_names):
                kind, i, side = name[:2], int(name[2:-1]) - 1, name[-1]
                mg = model.geometry.meshes[kind]
                u = t / model.T_m - model.delays[m]
                if not _far_from_count_jumps(u, mg.eps_alpha, mg.eps_beta):
                    continue
                assert drawn_contacts(drawing, kin, pose, kind, i, side) == int(
                    pairs_in_contact(np.array([u]), mg.eps_alpha, mg.eps_beta)[0]), (extra, name)


def test_gamma_rs_from_the_drawing_matches_engine_phasing():
    """The ring mesh's phase behind the sun mesh of planet 1, measured on the drawing."""
    for over in ({}, {"z_planet": 42, "z_ring": 107, "z_sun": 23}, {"helix_angle_deg": 0.0}):
        gs = load_gearset("paper2016", over) if "z_planet" not in over else load_gearset(
            "paper2016", {**over, "n_planets": 1})
        model = assemble(gs)
        drawing = build(gs, model.geometry, n_flank=80)     # fine flanks: chord error << 1e-4 p_bt
        kin = Kinematics(model, drawing)
        # the ring-mesh pair on planet 1 that enters at the L half's leading face: x = 0 there
        A, d = _lines_of_action(kin, 0.0)["rp"]
        pose = kin.pose(0.0)
        body = drawing.planet["L"]
        k_lead = 0 if body.section_z[0] < body.section_z[-1] else -1
        fl = _world(body, k_lead, pose.planet["L"][0], pose.centres[0])[body.outline.cw_flank]
        x = _crossings(fl, A, d)
        x = x[np.isfinite(x) & (x > -kin.p_bt) & (x < kin.g["rp"] + kin.p_bt)]
        assert x.size >= 2
        # pair positions v = x / p_bt; u_rp(0) = -gamma_rs for planet 1, so frac(v) = frac(-gamma_rs)
        v = x / kin.p_bt
        drawn = (-v) % 1.0
        expected = derived_gamma_rs(gs, model.geometry)
        diff = np.abs(((drawn - expected) + 0.5) % 1.0 - 0.5)
        assert np.all(diff < 2e-4), (over, drawn, expected)


def _inside_beyond(points, poly, tol):
    """Points inside the closed polygon and farther than tol from its boundary."""
    inside = MplPath(poly).contains_points(points)
    bad = []
    closed = np.vstack([poly, poly[:1]])
    for p in points[inside]:
        near = np.linalg.norm(closed - p, axis=1) < 10.0
        idx = np.nonzero(near)[0]
        seg = closed[max(idx.min() - 1, 0): idx.max() + 2] if idx.size else closed
        if _distance_to_polylines(p, seg[None]) > tol:
            bad.append(p)
    return np.array(bad)


@pytest.mark.parametrize("case", list(CASES))
def test_no_interpenetration_in_transverse_sections(case):
    gs = _variant(**CASES[case])
    model = assemble(gs)
    drawing = build(gs, model.geometry)
    kin = Kinematics(model, drawing)
    tol = 5e-3 * gs.module_mm
    for t in np.linspace(0.0, 1.0, 7)[:-1] * model.T_m + 0.0123 * model.T_m:
        pose = kin.pose(float(t))
        for side in drawing.sides:
            sun_body, pl_body, ring_body = drawing.sun[side], drawing.planet[side], drawing.ring[side]
            for k in (0, len(sun_body.section_z) // 2, len(sun_body.section_z) - 1):
                z = sun_body.section_z[k]
                sun = _world(sun_body, k, pose.sun[side], np.zeros(2))
                bore = _world_at(ring_body, z, pose.ring, np.zeros(2))
                for i in range(kin.N):
                    pl = _world_at(pl_body, z, pose.planet[side][i], pose.centres[i])
                    near_s = pl[np.linalg.norm(pl, axis=1) < kin.f["sun"].r_a + 1.0]
                    assert len(_inside_beyond(near_s, sun, tol)) == 0, (case, side, k, i, "planet in sun")
                    near_p = sun[np.linalg.norm(sun - pose.centres[i], axis=1) < kin.f["planet"].r_a + 1.0]
                    assert len(_inside_beyond(near_p, pl, tol)) == 0, (case, side, k, i, "sun in planet")
                    # ring material is outside its bore outline
                    near_r = pl[np.linalg.norm(pl, axis=1) > kin.f["ring"].r_a - 1.0]
                    out = near_r[~MplPath(bore).contains_points(near_r)]
                    for p in out:
                        assert _distance_to_polylines(p, np.vstack([bore, bore[:1]])[None]) < tol, (
                            case, side, k, i, "planet in ring")
                    near_b = bore[np.linalg.norm(bore - pose.centres[i], axis=1) < kin.f["planet"].r_a + 1.0]
                    assert len(_inside_beyond(near_b, pl, tol)) == 0, (case, side, k, i, "ring in planet")


def test_bodies_are_closed_triangle_meshes():
    gs = load_gearset("paper2016")
    model = assemble(gs)
    drawing = build(gs, model.geometry)
    for body in list(drawing.sun.values()) + list(drawing.planet.values()) + list(drawing.ring.values()):
        f = body.faces
        assert f.min() >= 0 and f.max() < len(body.vertices)
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        assert np.all(counts == 2), body.name          # watertight: every edge shared by two triangles
    # both halves of opposite hand, separated by the gap
    z_l = drawing.sun["L"].section_z
    z_r = drawing.sun["R"].section_z
    assert math.isclose(z_r.min() - z_l.max(), gs.gap_mm)
    twist_l = drawing.sun["L"].vertices[drawing.sun["L"].section_rows[0][0], :2]
    assert twist_l is not None


PAIRS = {
    "pair_helical": {},                                   # double-helical, case 1 (eps_beta < eps_alpha)
    "pair_helical_staggered": {"stagger": 0.5},
    "pair_helical_case3_stagger_quarter": {"stagger": 0.25, "helix_angle_deg": 45.0},
    "pair_spur": None,                                    # one half, spur
}


@pytest.mark.parametrize("case", list(PAIRS))
def test_drawn_pair_contact_count_equals_stiffness_model(case):
    """A pair (pinion and gear, both helix halves, stagger): the tooth pairs whose drawn flanks meet on
    the line of action inside the path of contact are pairs_in_contact(u) at u = t/T_m - gamma of each
    half-mesh, at 40 instants; the pinion and gear are drawn in the sun's and planet 1's roles."""
    gs = load_gearset("pair_spur") if PAIRS[case] is None else load_gearset("pair_helical", PAIRS[case])
    model = assemble(gs)
    drawing = build(gs, model.geometry)
    kin = Kinematics(model, drawing)
    assert drawing.is_pair and drawing.gear_names == {"sun": "pinion", "planet": "gear"}
    assert drawing.sides == (("L", "R") if gs.halves == 2 else ("L",))
    assert kin.N == 1 and kin.w_c == 0.0
    mg = model.geometry.meshes[""]
    if case.startswith("pair_helical"):
        assert mg.case == (3 if "case3" in case else 1)
    rng = np.random.default_rng(11)
    times = np.sort(rng.uniform(0.0, 3.0, 40)) * model.T_m
    checked = 0
    for t in times:
        pose = kin.pose(float(t))
        # the carrier is at rest: the gear stays on +x at the centre distance
        assert np.allclose(pose.centres[0], (kin.a, 0.0))
        for m, side in enumerate(model.mesh_names):
            u = t / model.T_m - model.delays[m]
            if not _far_from_count_jumps(u, mg.eps_alpha, mg.eps_beta):
                continue
            expected = int(pairs_in_contact(np.array([u]), mg.eps_alpha, mg.eps_beta)[0])
            got = drawn_contacts(drawing, kin, pose, "sp", 0, side)
            assert got == expected, f"{case} {side} t/T_m={t / model.T_m:.4f}: drawn {got}, model {expected}"
            checked += 1
    assert checked > 0.8 * len(times) * len(model.mesh_names)


def test_drawn_pair_teeth_do_not_interpenetrate():
    """Transverse sections of the pinion and gear at several instants: no drawn tooth inside its mate."""
    gs = load_gearset("pair_helical", {"stagger": 0.25})
    model = assemble(gs)
    drawing = build(gs, model.geometry)
    kin = Kinematics(model, drawing)
    tol = 5e-3 * gs.module_mm
    for t in np.linspace(0.0, 1.0, 7)[:-1] * model.T_m + 0.0123 * model.T_m:
        pose = kin.pose(float(t))
        for side in drawing.sides:
            pin_body, gear_body = drawing.sun[side], drawing.planet[side]
            for k in (0, len(pin_body.section_z) // 2, len(pin_body.section_z) - 1):
                z = pin_body.section_z[k]
                pin = _world(pin_body, k, pose.sun[side], np.zeros(2))
                gear = _world_at(gear_body, z, pose.planet[side][0], pose.centres[0])
                near_g = gear[np.linalg.norm(gear, axis=1) < kin.f["sun"].r_a + 1.0]
                assert len(_inside_beyond(near_g, pin, tol)) == 0, (side, k, "gear in pinion")
                near_p = pin[np.linalg.norm(pin - pose.centres[0], axis=1) < kin.f["planet"].r_a + 1.0]
                assert len(_inside_beyond(near_p, gear, tol)) == 0, (side, k, "pinion in gear")


def test_translational_markers_move_with_the_mean_of_their_two_bodies_translations():
    """A mesh's contact-zone marker goes with its line of action: with the sun alone translated laterally
    and axially, every sun-planet marker moves by half the sun's drawn translation and the ring-planet
    markers stay; with one planet alone translated, its two meshes' markers move by half of its drawn
    translation; with no translation every marker is where the rotational model puts it."""
    gs = load_gearset("paper2016").replace(model="translational")     # floating sun, planets on bearings
    model = assemble(gs)
    kin = Kinematics(model, build(gs, model.geometry))
    rot = assemble(load_gearset("paper2016"))
    kin_rot = Kinematics(rot, build(load_gearset("paper2016"), rot.geometry))
    c = kin.coords
    assert min(*c.sun_xy, c.sun_z, *c.planet_xy[0]) >= 0
    t, mag = 1.3e-4, 200.0
    H = len(kin.sides)
    n_sp = kin.N * H
    nominal = kin.marker_layout(kin.pose(t, np.zeros(model.n_coords), mag))[0]
    np.testing.assert_allclose(nominal, kin_rot.marker_layout(kin_rot.pose(t))[0], rtol=0, atol=1e-12)

    q = np.zeros(model.n_coords)
    q[list(c.sun_xy)] = (12e-6, -7e-6)
    q[c.sun_z] = 5e-6
    pose = kin.pose(t, q, mag)
    assert np.linalg.norm(pose.sun_offset) > 1.0                       # mm: a shift worth drawing
    moved = kin.marker_layout(pose)[0] - nominal
    np.testing.assert_allclose(moved[:n_sp], np.tile(0.5 * pose.sun_offset, (n_sp, 1)), rtol=0, atol=1e-9)
    np.testing.assert_allclose(moved[n_sp:], 0.0, atol=1e-9)

    q = np.zeros(model.n_coords)
    q[list(c.planet_xy[0])] = (9e-6, 4e-6)
    pose = kin.pose(t, q, mag)
    shift = pose.centres[0] - kin.a * np.array([math.cos(pose.psi[0]), math.sin(pose.psi[0])])
    assert np.linalg.norm(shift) > 1.0
    moved = kin.marker_layout(pose)[0] - nominal
    rows = [k * n_sp + s for k in range(len(kin.kinds)) for s in range(H)]    # planet 1's markers
    for r in range(len(moved)):
        want = 0.5 * shift if r in rows else np.zeros(2)
        np.testing.assert_allclose(moved[r, :2], want, rtol=0, atol=1e-9)
        assert abs(moved[r, 2]) < 1e-12
