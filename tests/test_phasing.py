"""Mesh phasing (docs/model.md section 2, Parker & Lin 2004): planet phases, the ring-sun phase gamma_rs, the stagger
of the two helix halves, and the assembly condition for explicit planet angles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from herringbone.errors import InputError
from herringbone.model.assembly import assemble
from herringbone.model.geometry import geometry
from herringbone.model.phasing import frac, phasing
from herringbone.parameters.loading import load_gearset


def test_paper_phases_are_thirds(paper):
    """For z_s = 23, z_r = 109, N = 3 equally spaced: gamma_s = gamma_r = (0, 2/3, 1/3) mesh periods."""
    ph = phasing(paper, geometry(paper))
    np.testing.assert_allclose(ph.gamma_s, (0.0, 2 / 3, 1 / 3), atol=1e-12)
    np.testing.assert_allclose(ph.gamma_r, (0.0, 2 / 3, 1 / 3), atol=1e-12)


def test_phases_follow_parker_lin_formula(paper):
    """gamma_si = frac(z_s psi_i / 2 pi) and gamma_ri = frac(-z_r psi_i / 2 pi) for other planet counts
    (z = 30/20/70, N = 4 and 5); equal for identical, assemblable planets."""
    for n in (4, 5):
        gs = paper.replace(z_sun=30, z_planet=20, z_ring=70, n_planets=n)
        ph = phasing(gs, geometry(gs))
        for i in range(n):
            psi = 2 * math.pi * i / n
            gs_i = (30 * psi / (2 * math.pi)) % 1.0
            gr_i = (-70 * psi / (2 * math.pi)) % 1.0
            assert min(abs(ph.gamma_s[i] - gs_i), 1 - abs(ph.gamma_s[i] - gs_i)) < 1e-12
            assert min(abs(ph.gamma_r[i] - gr_i), 1 - abs(ph.gamma_r[i] - gr_i)) < 1e-12
            assert min(abs(ph.gamma_s[i] - ph.gamma_r[i]), 1 - abs(ph.gamma_s[i] - ph.gamma_r[i])) < 1e-12


def _circ(a, b):
    d = (a - b) % 1.0
    return min(d, 1.0 - d)


@pytest.mark.parametrize("s", [0.0, 0.25, 0.5, 0.8])
def test_stagger_shifts_every_right_half(paper, s):
    """With stagger s every R-half delay (S-P and R-P, every planet) is the L-half delay plus s."""
    gs = paper.replace(stagger=s)
    ph = phasing(gs, geometry(gs))
    d = dict(zip(ph.names, ph.delays))
    for kind in ("sp", "rp"):
        for i in range(1, 4):
            assert _circ(d[f"{kind}{i}R"], d[f"{kind}{i}L"] + s) < 1e-12
    m = assemble(gs)
    t = np.linspace(0.0, 2 * m.T_m, 41)
    k = m.stiffness(t)
    kL = m.stiffness(t - s * m.T_m)
    names = list(m.mesh_names)
    for j, nm in enumerate(names):
        if nm.endswith("R"):
            np.testing.assert_allclose(k[:, j], kL[:, names.index(nm[:-1] + "L")], rtol=1e-12)


def test_pair_stagger(paper):
    """For the pair topology the R half is delayed by the stagger and the L half is the delay origin."""
    from herringbone.parameters.loading import load_gearset

    gs = load_gearset("pair_helical", {"stagger": 0.5})
    ph = phasing(gs, geometry(gs))
    assert ph.names == ("L", "R")
    assert ph.delays == (0.0, 0.5)


def test_ring_mesh_delay_is_gamma_r_plus_gamma_rs(paper):
    """Every R-P half-mesh is delayed by gamma_ri + gamma_rs, every S-P half-mesh by gamma_si."""
    ph = phasing(paper, geometry(paper))
    d = dict(zip(ph.names, ph.delays))
    for i in range(3):
        assert _circ(d[f"sp{i + 1}L"], ph.gamma_s[i]) < 1e-12
        assert _circ(d[f"rp{i + 1}L"], ph.gamma_r[i] + ph.gamma_rs) < 1e-12


def test_gamma_rs_override_is_honoured(paper):
    """An explicit gamma_rs replaces the value derived from tooth geometry in every ring-mesh delay,
    while the derived value is still reported."""
    base = phasing(paper, geometry(paper))
    gs = paper.replace(gamma_rs=0.3)
    ph = phasing(gs, geometry(gs))
    assert ph.gamma_rs == pytest.approx(0.3)
    assert ph.gamma_rs_derived == pytest.approx(base.gamma_rs_derived)
    d = dict(zip(ph.names, ph.delays))
    for i in range(3):
        assert _circ(d[f"rp{i + 1}L"], ph.gamma_r[i] + 0.3) < 1e-12
        assert _circ(d[f"sp{i + 1}L"], base.gamma_s[i]) < 1e-12
    m = assemble(gs)
    assert _circ(m.delays[list(m.mesh_names).index("rp1L")], 0.3) < 1e-12


def test_gamma_rs_derived_from_tooth_geometry(paper):
    """gamma_rs = frac(AP_sp/p_bt - AP_rp/p_bt + (0 for odd z_p, 1/2 for even)), with AP_sp =
    sqrt(r_ap^2 - r_bp^2) - r_bp tan(alpha_t) and AP_rp = r_br tan(alpha_t) - sqrt(r_ar^2 - r_br^2),
    recomputed here from the radii (docs/model.md (1.8), (2.11))."""
    for zp, zs, zr in ((43, 23, 109), (44, 22, 110)):
        gs = paper.replace(z_sun=zs, z_planet=zp, z_ring=zr)
        geo = geometry(gs)
        tr = geo.transverse
        beta = math.radians(gs.helix_angle_deg)
        m_t = gs.module_mm / math.cos(beta)
        at = math.atan(math.tan(math.radians(gs.pressure_angle_deg)) / math.cos(beta))
        rp, rr = m_t * zp / 2, m_t * zr / 2
        rbp, rbr = rp * math.cos(at), rr * math.cos(at)
        rap, rar = rp + gs.module_mm, rr - gs.module_mm
        ap_sp = math.sqrt(rap ** 2 - rbp ** 2) - rbp * math.tan(at)
        ap_rp = rbr * math.tan(at) - math.sqrt(rar ** 2 - rbr ** 2)
        p_bt = math.pi * m_t * math.cos(at)
        expect = (ap_sp / p_bt - ap_rp / p_bt + (0.0 if zp % 2 else 0.5)) % 1.0
        ph = phasing(gs, geo)
        assert _circ(ph.gamma_rs_derived, expect) < 1e-12
        assert tr.p_bt == pytest.approx(p_bt, rel=1e-13)


def test_explicit_planet_angles_satisfying_assembly_are_used(paper):
    """Explicit planet angles that satisfy frac((z_s + z_r) psi / 2 pi) = 0 are accepted and give the
    Parker-Lin phases of those angles (132 psi / 360 integer: psi = 0, 120, 240 and e.g. 0, 90, 210)."""
    gs = paper.replace(planet_angles_deg=[0.0, 90.0, 210.0])
    ph = phasing(gs, geometry(gs))
    for i, deg in enumerate((0.0, 90.0, 210.0)):
        assert _circ(ph.gamma_s[i], 23 * deg / 360) < 1e-12
        assert _circ(ph.gamma_r[i], -109 * deg / 360) < 1e-12
        assert _circ(ph.gamma_s[i], ph.gamma_r[i]) < 1e-12


@pytest.mark.parametrize("angles,bad", [([0.0, 100.0, 240.0], 1), ([0.0, 120.0, 245.0], 2)])
def test_planet_angles_violating_assembly_are_rejected(paper, angles, bad):
    """Explicit planet angles with (z_s + z_r) psi / 360 not an integer cannot be assembled with identical
    planets: an InputError naming the offending entry, where the set is loaded and where it is built."""
    with pytest.raises(InputError) as exc:
        load_gearset("paper2016", {"planet_angles_deg": angles})
    assert f"planet_angles_deg[{bad}]" in str(exc.value)
    with pytest.raises(InputError) as exc:
        assemble(paper.replace(planet_angles_deg=angles))
    assert f"planet_angles_deg[{bad}]" in str(exc.value)


def test_frac_is_robust_near_integers():
    """frac() maps values a rounding error below an integer to 0, not to ~1."""
    assert frac(3.0 - 1e-14) == 0.0
    assert frac(-1e-14) == 0.0
    assert frac(2.25) == pytest.approx(0.25)
    assert frac(-0.25) == pytest.approx(0.75)
