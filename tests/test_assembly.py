"""Equations of motion (docs/model.md section 3): G, K_t, F_ext and the rigid-body mode, the torque balance, the
reduced basis and projector, and the static solution that loads every half-mesh with F_0."""

from __future__ import annotations

import math

import numpy as np
import pytest

from herringbone.model.assembly import assemble, static_solution
from herringbone.model.derived import derived_quantities, summary_columns
from herringbone.parameters.loading import load_gearset

VARIANTS = {
    "paper": ("paper2016", {}),
    "paper_single_helical": ("paper2016", {"halves": 1}),
    "paper_spur": ("paper2016", {"halves": 1, "helix_angle_deg": 0.0}),
    "paper_N4": ("paper2016", {"z_sun": 30, "z_planet": 20, "z_ring": 70, "n_planets": 4}),
    "paper_backlash0": ("paper2016", {"backlash_um": 0.0}),
    "pair_helical": ("pair_helical", {}),
    "pair_spur": ("pair_spur", {}),
    "pair_helical_single": ("pair_helical", {"halves": 1}),
}


@pytest.fixture(scope="module", params=list(VARIANTS))
def model(request):
    name, ov = VARIANTS[request.param]
    return assemble(load_gearset(name, ov))


def _rel(x, scale):
    return np.abs(x).max() / scale


def test_rigid_mode_is_free(model):
    """The train turns freely: G phi = 0, K_t phi = 0 and F_ext . phi = 0 exactly (1e-12 relative), with
    phi = [2 cos(alpha_t) (sun halves), cos(alpha_t) (planet halves), 1 (carrier)] or all ones (pair)."""
    phi = model.rigid_mode
    ca = math.cos(model.geometry.transverse.alpha_t)
    gs = model.gearset
    H = gs.halves
    if gs.is_planetary:
        expect = np.array([2 * ca] * H + [ca] * (gs.n_planets * H) + [1.0])
    else:
        expect = np.ones(2 * H)
    np.testing.assert_allclose(phi, expect, rtol=1e-15)
    assert _rel(model.G @ phi, np.abs(model.G).max() * np.abs(phi).max()) < 1e-12
    assert _rel(model.K_t @ phi, max(np.abs(model.K_t).max(), 1.0)) < 1e-12
    assert _rel(model.C_t @ phi, max(np.abs(model.C_t).max(), 1.0)) < 1e-12
    assert abs(model.f_ext @ phi) <= 1e-12 * np.abs(model.f_ext * phi).sum()


def test_output_torque_balances(model):
    """T_1 = T_0 (1 + z_r/z_s) for the planetary set (T_0 z_gear/z_pinion for the pair): the only value
    with F_ext . phi = 0; the carrier force is -T_1/a and each sun half carries T_0 / (H r_bs)."""
    gs = model.gearset
    T0, H = gs.torque_nm, gs.halves
    if gs.is_planetary:
        assert model.T1 == pytest.approx(T0 * (1 + gs.z_ring / gs.z_sun), rel=1e-14)
        a = model.geometry.center_distance * 1e-3
        rbs = model.geometry.gears["sun"].r_b * 1e-3
        assert model.f_ext[-1] == pytest.approx(-model.T1 / a, rel=1e-14)
        np.testing.assert_allclose(model.f_ext[:H], T0 / (H * rbs), rtol=1e-14)
        assert np.all(model.f_ext[H:-1] == 0.0)
        # the ring reaction is what is left: T_1 - T_0 = T_0 z_r / z_s
        assert model.T1 - T0 == pytest.approx(T0 * gs.z_ring / gs.z_sun, rel=1e-12)
    else:
        assert model.T1 == pytest.approx(T0 * gs.z_gear / gs.z_pinion, rel=1e-14)


def test_G_rows_are_sparse_and_match_P8_P9(model):
    """Each row of G has at most three nonzeros, with the entries of P8/P9: S-P rows cos(beta_b) on the
    sun half, -cos(beta_b) on the planet half, -cos(beta_b) cos(alpha_t) on the carrier; R-P rows
    cos(beta_b) on the planet half and -cos(beta_b) cos(alpha_t) on the carrier."""
    tr = model.geometry.transverse
    cb, ca = math.cos(tr.beta_b), math.cos(tr.alpha_t)
    assert model.G.shape == (model.n_meshes, model.n_coords)
    for j, row in enumerate(model.G):
        nz = np.flatnonzero(row)
        assert 1 <= nz.size <= 3
        kind = model.kinds[model.kind_index[j]]
        vals = sorted(row[nz])
        if kind == "sp":
            np.testing.assert_allclose(vals, sorted([cb, -cb, -cb * ca]), rtol=1e-15)
        elif kind == "rp":
            np.testing.assert_allclose(vals, sorted([cb, -cb * ca]), rtol=1e-15)
        else:
            np.testing.assert_allclose(vals, [-cb, cb], rtol=1e-15)


def test_mass_matrix(model):
    """M is diagonal with m = I_half / r_b^2 per half and m_c = (I_c + N m_p a^2) / a^2 (planet angles
    absolute, planet translation in the carrier)."""
    gs = model.gearset
    geo = model.geometry
    if gs.is_planetary:
        rbs, rbp = geo.gears["sun"].r_b * 1e-3, geo.gears["planet"].r_b * 1e-3
        a = geo.center_distance * 1e-3
        H = gs.halves
        np.testing.assert_allclose(model.mass[:H], gs.inertia_sun_kgm2 / rbs ** 2, rtol=1e-14)
        np.testing.assert_allclose(model.mass[H:-1], gs.inertia_planet_kgm2 / rbp ** 2, rtol=1e-14)
        assert model.mass[-1] == pytest.approx((gs.inertia_carrier_kgm2 + gs.n_planets * gs.mass_planet_kg * a * a)
                                               / a ** 2, rel=1e-14)
        assert model.n_coords == ((2 * gs.n_planets + 3) if H == 2 else (gs.n_planets + 2))
    assert np.all(model.mass > 0)


def test_reduced_basis(model):
    """Phi^T M Phi = I and Phi^T M phi = 0 with Phi of n - 1 columns (2N + 2 for a double-helical set)."""
    Phi = model.basis
    M = np.diag(model.mass)
    assert Phi.shape == (model.n_coords, model.n_coords - 1)
    np.testing.assert_allclose(Phi.T @ M @ Phi, np.eye(Phi.shape[1]), atol=1e-12)
    phi = model.rigid_mode
    assert np.abs(Phi.T @ M @ phi).max() <= 1e-12 * np.sqrt(phi @ M @ phi)
    if model.gearset.is_planetary and model.gearset.halves == 2:
        assert Phi.shape[1] == 2 * model.gearset.n_planets + 2
    # Phi together with phi spans the whole space
    assert np.linalg.matrix_rank(np.column_stack([Phi, phi])) == model.n_coords


def test_projector_removes_rigid_content(model):
    """P = I - phi phi^T M / (phi^T M phi) annihilates phi, is idempotent, leaves G q unchanged and
    returns vectors with no rigid-mode momentum (phi^T M P q = 0)."""
    P = model.projector
    phi = model.rigid_mode
    rng = np.random.default_rng(3)
    q = rng.normal(size=model.n_coords) + 5.0 * phi
    Pq = P @ q
    scale = np.abs(q).max()
    assert np.abs(P @ phi).max() < 1e-12
    np.testing.assert_allclose(P @ Pq, Pq, atol=1e-12 * scale)
    assert abs(phi @ (model.mass * Pq)) < 1e-12 * np.abs(phi * model.mass * q).sum()
    np.testing.assert_allclose(model.G @ Pq, model.G @ q, atol=1e-12 * scale)


def test_static_solution_loads_every_half_mesh_with_F0(model):
    """With mean stiffness and drive-side contact the static solution gives every half-mesh the force
    F_0 = T_0 / (H N r_bs cos(beta_b)) (pair: T_0 / (H r_b1 cos(beta_b))), checked with k_mean (not the
    time-varying k): F = k_mean (G q - b); q has no rigid content and satisfies the full equilibrium."""
    gs = model.gearset
    geo = model.geometry
    cb = math.cos(geo.transverse.beta_b)
    H = gs.halves
    if gs.is_planetary:
        F0 = gs.torque_nm / (H * gs.n_planets * geo.gears["sun"].r_b * 1e-3 * cb)
    else:
        F0 = gs.torque_nm / (H * geo.gears["pinion"].r_b * 1e-3 * cb)
    assert model.F0 == pytest.approx(F0, rel=1e-14)
    q = static_solution(model)
    delta = model.G @ q
    assert np.all(delta > model.backlash_m)
    F = model.k_mean * (delta - model.backlash_m)
    np.testing.assert_allclose(F, F0, rtol=1e-9)
    resid = model.K_t @ q + model.G.T @ F - model.f_ext
    assert np.abs(resid).max() < 1e-9 * np.abs(model.f_ext).max()
    assert abs(model.rigid_mode @ (model.mass * q)) < 1e-12 * np.abs(model.mass * q).sum()
    # the acceleration at the static state, with mean stiffness, vanishes (no damping force at rest)
    acc = (model.f_ext - model.K_t @ q - model.G.T @ F) / model.mass
    assert np.abs(acc).max() < 1e-9 * np.abs(model.f_ext / model.mass).max()


def test_mesh_forces_piecewise_linear_backlash(paper):
    """F = c_m d(delta)/dt + k(t) h(delta) with h(d) = d - b above b, 0 in the gap, d + b below -b (P5);
    the damper acts in the gap too (mesh_damping: always) and not in it for mesh_damping: contact."""
    for damping in ("always", "contact"):
        m = assemble(paper.replace(mesh_damping=damping))
        b = m.backlash_m
        t = 0.123 * m.T_m
        k = m.stiffness(t)
        rng = np.random.default_rng(0)
        qd = rng.normal(size=m.n_coords) * 1e-3
        for level in (2.5 * b, 0.3 * b, -0.3 * b, -2.5 * b):
            # a q with the same deflection `level` on every mesh: solve G q = level (least squares)
            q = np.linalg.lstsq(m.G, np.full(m.n_meshes, level), rcond=None)[0]
            delta, F = m.mesh_forces(q, qd, t)
            np.testing.assert_allclose(delta, level, rtol=1e-10, atol=1e-18)
            h = level - b if level > b else (level + b if level < -b else 0.0)
            damp = m.c_mesh * (m.G @ qd)
            if damping == "contact" and abs(level) <= b:
                damp = 0.0 * damp
            np.testing.assert_allclose(F, damp + k * h, rtol=1e-10, atol=1e-9)


def test_mesh_damping_coefficient(paper):
    """c_m = 2 zeta_m sqrt(k_m m_e), m_e = (1/m_sun + 1/m_planet)^-1 for S-P and the planet half's m for
    R-P (ring fixed), with no cos^2(beta_b) factor."""
    m = assemble(paper)
    m_s, m_p = m.mass[0], m.mass[2]
    z = paper.damping_ratio_mesh
    for j in range(m.n_meshes):
        me = 1 / (1 / m_s + 1 / m_p) if m.kinds[m.kind_index[j]] == "sp" else m_p
        assert m.c_mesh[j] == pytest.approx(2 * z * math.sqrt(m.k_mean[j] * me), rel=1e-13)


def test_twist_stiffness_in_translational_units(paper):
    """The twist spring of the sun (and each planet) couples its halves with k_t / r_b^2."""
    m = assemble(paper)
    rbs = m.geometry.gears["sun"].r_b * 1e-3
    rbp = m.geometry.gears["planet"].r_b * 1e-3
    kts = paper.twist_stiffness_sun_nm_rad / rbs ** 2
    ktp = paper.twist_stiffness_planet_nm_rad / rbp ** 2
    np.testing.assert_allclose(m.K_t[:2, :2], [[kts, -kts], [-kts, kts]], rtol=1e-14)
    np.testing.assert_allclose(m.K_t[2:4, 2:4], [[ktp, -ktp], [-ktp, ktp]], rtol=1e-14)
    assert np.all(assemble(paper.replace(halves=1)).K_t == 0.0)


def test_iso_mesh_stiffness_estimate(paper):
    """k_mean 'iso' is the ISO 6336-1 estimate c_gamma_alpha B, c_gamma_alpha = c' (0.75 eps_alpha + 0.25),
    converted from the transverse plane to the normal direction of the model: k_n = k_t / cos^2(beta_b)."""
    gs = paper.replace(k_mean_sp_gn_m="iso", k_mean_rp_gn_m="iso")
    m = assemble(gs)
    cb = math.cos(m.geometry.transverse.beta_b)
    for j in range(m.n_meshes):
        kind = m.kinds[m.kind_index[j]]
        ea = m.geometry.meshes[kind].eps_alpha
        k_t = 14.0 * (0.75 * ea + 0.25) * gs.face_width_mm * 1e6   # N/(mm um) * mm -> N/um -> N/m
        assert m.k_mean[j] == pytest.approx(k_t / cb ** 2, rel=1e-12)
    # of the order of the paper's 0.32 / 0.45 GN/m for this 20 mm half
    assert 0.2e9 < m.k_mean.min() < m.k_mean.max() < 0.6e9


@pytest.mark.parametrize("name, overrides", [
    ("paper2016", {}), ("paper2016", {"helix_angle_deg": 32.0, "n_planets": 4}), ("pair_spur", {}),
    ("pair_helical", {"halves": 1}), ("lin_parker_1999", {}), ("paper2016", {"model": "translational"}),
])
def test_result_row_columns_are_the_derived_quantities_of_the_set(name, overrides):
    """A result row's derived columns (summary_columns, computed on their own for speed) carry exactly
    the values ``herringbone inspect`` reports under the same names (derived_quantities)."""
    model = assemble(load_gearset(name, overrides))
    row = summary_columns(model)
    full = derived_quantities(model)
    assert list(row) == [k for k in row if k in full]
    assert row == {k: full[k] for k in row}
    assert {"beta_b_deg", "eps_beta", "mesh_frequency_hz", "static_force_n", "dof"} <= set(row)
