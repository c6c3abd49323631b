"""Derived gear geometry (docs/model.md section 1): the paper's numbers, the path of contact from first
principles, the overlap ratio, and the self-consistent critical helix angle beta0 with the three cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from herringbone.model.geometry import beta0_deg, classify_case, geometry


# ---------------------------------------------------------------------------- independent helpers
def _cross(u, v):
    return u[0] * v[1] - u[1] * v[0]


def _line_of_action(module, alpha_n_deg, beta_deg, z1, z2, ha, internal):
    """Transverse geometry rebuilt in the test: pitch point P, line direction d, centres, radii."""
    beta = math.radians(beta_deg)
    m_t = module / math.cos(beta)
    alpha_t = math.atan(math.tan(math.radians(alpha_n_deg)) / math.cos(beta))
    r1, r2 = m_t * z1 / 2.0, m_t * z2 / 2.0
    return m_t, alpha_t, r1, r2


def _interval_inside(P, d, C, R):
    """Parameters t with |P + t d - C| <= R (d unit): the chord of circle (C, R) on the line."""
    w = P - C
    b = w @ d
    c = w @ w - R * R
    disc = b * b - c
    assert disc > 0.0
    s = math.sqrt(disc)
    return -b - s, -b + s


def path_external(module, alpha_n_deg, beta_deg, z1, z2, ha):
    """Length of the segment of the line of action inside both tip circles of an external pair,
    by intersecting the line with the circles in the plane (no closed-form path formula used)."""
    m_t, alpha_t, r1, r2 = _line_of_action(module, alpha_n_deg, beta_deg, z1, z2, ha, False)
    C1, C2 = np.array([0.0, 0.0]), np.array([r1 + r2, 0.0])
    P = np.array([r1, 0.0])                                   # pitch point on the centre line
    d = np.array([-math.sin(alpha_t), math.cos(alpha_t)])     # line of action through P
    # sanity: the line is tangent to both base circles
    assert abs(abs(_cross(P - C1, d)) - r1 * math.cos(alpha_t)) < 1e-9
    assert abs(abs(_cross(P - C2, d)) - r2 * math.cos(alpha_t)) < 1e-9
    a1, b1 = _interval_inside(P, d, C1, r1 + ha * module)
    a2, b2 = _interval_inside(P, d, C2, r2 + ha * module)
    # the active zone is also bounded by the two base tangent points (feet of the perpendiculars)
    t1, t2 = -(P - C1) @ d, -(P - C2) @ d
    lo = max(a1, a2, min(t1, t2))
    hi = min(b1, b2, max(t1, t2))
    return hi - lo


def path_internal(module, alpha_n_deg, beta_deg, z_planet, z_ring, ha):
    """Length of the part of the line of action inside the planet's tip circle and outside the ring's
    tip circle (ring teeth point inwards), containing the pitch point; found in the plane."""
    m_t, alpha_t, rp, rr = _line_of_action(module, alpha_n_deg, beta_deg, z_planet, z_ring, ha, True)
    Cr, Cp = np.array([0.0, 0.0]), np.array([rr - rp, 0.0])
    P = np.array([rr, 0.0])
    d = np.array([-math.sin(alpha_t), math.cos(alpha_t)])
    assert abs(abs(_cross(P - Cr, d)) - rr * math.cos(alpha_t)) < 1e-9
    assert abs(abs(_cross(P - Cp, d)) - rp * math.cos(alpha_t)) < 1e-9
    a1, b1 = _interval_inside(P, d, Cp, rp + ha * module)     # inside planet tip circle
    a2, b2 = _interval_inside(P, d, Cr, rr - ha * module)     # inside ring tip circle: excluded
    assert a2 < b2 < 0.0 or 0.0 < a2 < b2                     # P itself lies outside the ring tip circle
    if b2 < 0.0:
        lo, hi = max(a1, b2), b1
    else:
        lo, hi = a1, min(b1, a2)
    return hi - lo


# ---------------------------------------------------------------------------------------- tests
def test_paper_explicit_beta0_is_48_5_deg(paper):
    """With m_n = 4.70 mm the paper's explicit criterion atan(eps_alpha p_bt / B) on the S-P mesh gives
    its beta0 = 48.5 deg (docs/model.md section 6)."""
    geo = geometry(paper)
    assert geo.meshes["sp"].beta0_paper_deg == pytest.approx(48.5, abs=0.05)
    m = geo.meshes["sp"]
    expected = math.degrees(math.atan(m.eps_alpha * geo.transverse.p_bt / paper.face_width_mm))
    assert m.beta0_paper_deg == pytest.approx(expected, rel=1e-12)


def test_paper_transverse_quantities(paper):
    """m_t = m_n / cos(beta), tan(alpha_t) = tan(alpha_n)/cos(beta), tan(beta_b) = tan(beta) cos(alpha_t),
    p_bt = pi m_t cos(alpha_t), a = r_s + r_p and r_r = r_s + 2 r_p for the paper's set."""
    geo = geometry(paper)
    tr = geo.transverse
    beta = math.radians(16.0)
    m_t = 4.70 / math.cos(beta)
    alpha_t = math.atan(math.tan(math.radians(20.0)) / math.cos(beta))
    assert tr.m_t == pytest.approx(m_t, rel=1e-13)
    assert tr.alpha_t == pytest.approx(alpha_t, rel=1e-13)
    assert math.degrees(tr.beta_b) == pytest.approx(15.0116, abs=1e-3)
    assert tr.p_bt == pytest.approx(math.pi * m_t * math.cos(alpha_t), rel=1e-13)
    assert geo.center_distance == pytest.approx(m_t * (23 + 43) / 2, rel=1e-13)
    assert geo.gears["ring"].r == pytest.approx(geo.gears["sun"].r + 2 * geo.gears["planet"].r, rel=1e-13)
    for g in geo.gears.values():
        assert g.r_b == pytest.approx(g.r * math.cos(alpha_t), rel=1e-13)


def test_overlap_ratio_formula(paper):
    """eps_beta = B tan(beta_b) / p_bt equals B sin(beta) / (pi m_n) (docs/model.md (1.7)), for several angles."""
    for beta in (5.0, 16.0, 30.0):
        gs = paper.replace(helix_angle_deg=beta)
        geo = geometry(gs)
        expect = gs.face_width_mm * math.sin(math.radians(beta)) / (math.pi * gs.module_mm)
        for m in geo.meshes.values():
            assert m.eps_beta == pytest.approx(expect, rel=1e-12)


@pytest.mark.parametrize("beta", [0.0, 16.0, 30.0])
def test_path_of_contact_from_first_principles(paper, beta):
    """The lengths of the paths of contact (external S-P and internal R-P) equal the chords of the line
    of action cut out by the tip circles, computed here by intersecting lines and circles in the plane."""
    gs = paper.replace(helix_angle_deg=beta)
    geo = geometry(gs)
    g_sp = path_external(gs.module_mm, gs.pressure_angle_deg, beta, gs.z_sun, gs.z_planet, gs.addendum_coef)
    g_rp = path_internal(gs.module_mm, gs.pressure_angle_deg, beta, gs.z_planet, gs.z_ring, gs.addendum_coef)
    assert geo.meshes["sp"].g == pytest.approx(g_sp, rel=1e-10)
    assert geo.meshes["rp"].g == pytest.approx(g_rp, rel=1e-10)
    assert geo.meshes["sp"].eps_alpha == pytest.approx(g_sp / geo.transverse.p_bt, rel=1e-10)
    assert geo.meshes["rp"].eps_alpha == pytest.approx(g_rp / geo.transverse.p_bt, rel=1e-10)


def test_pair_path_of_contact_from_first_principles():
    """The pair topology's external mesh has the chord length of the line of action in both tip circles."""
    from herringbone.parameters.loading import load_gearset

    gs = load_gearset("pair_helical")
    geo = geometry(gs)
    g = path_external(gs.module_mm, gs.pressure_angle_deg, gs.helix_angle_deg, gs.z_pinion, gs.z_gear,
                      gs.addendum_coef)
    assert geo.meshes[""].g == pytest.approx(g, rel=1e-10)


def test_paper_contact_ratios_and_cases(paper):
    """The paper's set has eps_alpha 1.572 (S-P) and 1.807 (R-P), eps_beta 0.373: case 1 on both meshes."""
    geo = geometry(paper)
    assert geo.meshes["sp"].eps_alpha == pytest.approx(1.5724, abs=1e-3)
    assert geo.meshes["rp"].eps_alpha == pytest.approx(1.8066, abs=1e-3)
    assert geo.meshes["sp"].eps_beta == pytest.approx(0.3734, abs=1e-3)
    assert geo.meshes["sp"].case == 1 and geo.meshes["rp"].case == 1


@pytest.mark.parametrize("kind", ["sp", "rp"])
def test_beta0_is_root_of_eps_beta_equals_eps_alpha(paper, kind):
    """At the self-consistent beta0 of a mesh, B tan(beta_b) = g, i.e. eps_beta = eps_alpha to 1e-9, and
    the mesh is classified case 2; 1 deg below it is case 1 and 1 deg above it case 3. (Face width 60 mm
    so that beta0 lies where the set is still valid: eps_alpha >= 1.)"""
    gs = paper.replace(face_width_mm=60.0)
    b0 = beta0_deg(gs, kind)
    assert 0.0 < b0 < 89.0
    at = geometry(gs.replace(helix_angle_deg=b0)).meshes[kind]
    assert abs(at.eps_beta - at.eps_alpha) <= 1e-9 * at.eps_alpha
    assert at.case == 2
    assert at.beta0_deg == pytest.approx(b0, abs=1e-9)   # beta0 does not depend on the variant's beta
    below = geometry(gs.replace(helix_angle_deg=b0 - 1.0)).meshes[kind]
    above = geometry(gs.replace(helix_angle_deg=b0 + 1.0)).meshes[kind]
    assert below.eps_beta < below.eps_alpha and below.case == 1
    assert above.eps_beta > above.eps_alpha and above.case == 3


def test_beta0_differs_from_paper_explicit_value(paper):
    """The self-consistent beta0 (root in beta of both sides) is not the paper's explicit value, which
    compares tan(beta) instead of tan(beta_b) and freezes eps_alpha at the variant's beta (docs/model.md section 1)."""
    geo = geometry(paper)
    for m in geo.meshes.values():
        assert m.beta0_deg < m.beta0_paper_deg - 1.0


def test_classify_case_tolerance():
    """Case 2 is exactly |eps_beta - eps_alpha| <= 1e-9 eps_alpha; otherwise case 1 (eps_beta smaller) or 3."""
    assert classify_case(1.5, 1.5) == 2
    assert classify_case(1.5, 1.5 * (1 + 0.9e-9)) == 2
    assert classify_case(1.5, 1.5 * (1 + 1.1e-9)) == 3
    assert classify_case(1.5, 1.5 * (1 - 1.1e-9)) == 1
    assert classify_case(1.5, 0.0) == 1
