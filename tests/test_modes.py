"""Modal analysis of the mean-stiffness system and Campbell data (docs/model.md sections 3 and 5): mode count with
the rigid mode removed, planet modes and their closed forms, rotational modes, damping ratios, and the
phasing rule that decides which mesh harmonic excites which mode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from herringbone.model.assembly import assemble
from herringbone.model.geometry import mesh_frequency_per_rpm_hz
from herringbone.model.modes import campbell, harmonic_excites, modal_analysis, mode_groups
from herringbone.parameters.loading import load_gearset

# tooth numbers 30/20/70: (z_s + z_r) = 100 is divisible by 4 and 5 (the paper's 132 by 3, 4, 6)
SETS = {
    3: {},
    4: {"z_sun": 30, "z_planet": 20, "z_ring": 70, "n_planets": 4},
    5: {"z_sun": 30, "z_planet": 20, "z_ring": 70, "n_planets": 5},
}


def _gs(n, **extra):
    return load_gearset("paper2016", {**SETS[n], **extra})


@pytest.fixture(scope="module", params=[3, 4, 5])
def planetary(request):
    m = assemble(_gs(request.param))
    return m, modal_analysis(m)


def _planet_closed_forms(model):
    geo = model.geometry
    gs = model.gearset
    cb = math.cos(geo.transverse.beta_b)
    rbp = geo.gears["planet"].r_b * 1e-3
    m_half = gs.inertia_planet_kgm2 / rbp ** 2
    k = (gs.k_mean_sp_gn_m + gs.k_mean_rp_gn_m) * 1e9 * cb ** 2
    f_in = math.sqrt(k / m_half) / (2 * math.pi)
    kt = gs.twist_stiffness_planet_nm_rad / rbp ** 2 if gs.halves == 2 else 0.0
    f_tw = math.sqrt((k + 2 * kt) / m_half) / (2 * math.pi)
    return f_in, f_tw


def test_mode_count_and_no_zero_frequency(planetary):
    """With the rigid mode removed a double-helical planetary set has exactly 2N + 2 modes, none at zero
    frequency (the lowest is well above 100 Hz)."""
    model, modes = planetary
    N = model.gearset.n_planets
    assert len(modes) == 2 * N + 2 == model.n_dof
    freqs = np.array([m.frequency_hz for m in modes])
    assert freqs.min() > 100.0
    assert np.all(np.diff(freqs) >= 0)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_single_helical_has_N_plus_1_modes(n):
    """A single-helical set (halves: 1) has N + 1 vibratory modes, all in the in-phase family."""
    m = assemble(_gs(n, halves=1))
    modes = modal_analysis(m)
    assert len(modes) == n + 1 == m.n_dof
    assert min(x.frequency_hz for x in modes) > 100.0
    assert {x.family for x in modes} == {"in_phase"}


def test_planet_modes_multiplicity_and_closed_form(planetary):
    """Planet modes come in groups of multiplicity N - 1 with sun and carrier at rest, at the closed forms
    of one planet on its two meshes: sqrt((k_sp + k_rp) cos^2(beta_b) / m_p,half) (in-phase) and
    sqrt(((k_sp + k_rp) cos^2(beta_b) + 2 k_tp / r_bp^2) / m_p,half) (twist), over 2 pi."""
    model, modes = planetary
    N = model.gearset.n_planets
    f_in, f_tw = _planet_closed_forms(model)
    groups = [g for g in mode_groups(modes) if g[0].kind == "planet"]
    assert len(groups) == 2
    by_family = {g[0].family: g for g in groups}
    assert set(by_family) == {"in_phase", "twist"}
    for fam, f in (("in_phase", f_in), ("twist", f_tw)):
        g = by_family[fam]
        assert len(g) == N - 1
        assert all(m.multiplicity == N - 1 for m in g)
        for m in g:
            assert m.frequency_hz == pytest.approx(f, rel=1e-9)
            w = np.sqrt(model.mass) * m.shape
            central = [i for i, nm in enumerate(model.coord_names) if nm.startswith("sun") or nm == "carrier"]
            assert np.abs(w[central]).max() < 1e-6 * np.abs(w).max()
            # planets: L and R halves together (in-phase) or opposite (twist)
            L = [i for i, nm in enumerate(model.coord_names) if nm.startswith("p") and nm.endswith("_L")]
            R = [i for i, nm in enumerate(model.coord_names) if nm.startswith("p") and nm.endswith("_R")]
            sign = 1.0 if fam == "in_phase" else -1.0
            np.testing.assert_allclose(m.shape[R], sign * m.shape[L], atol=1e-9 * np.abs(m.shape).max())


def test_rotational_modes_move_all_planets_alike(planetary):
    """Rotational modes are simple (multiplicity 1), and all planets move alike in them; there are 4 of
    them in a double-helical set (2 in-phase, 2 twist: sun, carrier and the planets' common motion)."""
    model, modes = planetary
    N = model.gearset.n_planets
    rot = [m for m in modes if m.kind == "rotational"]
    assert len(rot) == 4
    assert sorted(m.family for m in rot) == ["in_phase", "in_phase", "twist", "twist"]
    for m in rot:
        assert m.multiplicity == 1
        s = m.shape
        p1 = s[2:4]
        for i in range(1, N):
            np.testing.assert_allclose(s[2 + 2 * i: 4 + 2 * i], p1, atol=1e-9 * np.abs(s).max())
        central = np.sqrt(model.mass[[0, 1, -1]]) * s[[0, 1, -1]]
        assert np.abs(central).max() > 1e-6 * np.abs(np.sqrt(model.mass) * s).max()


def test_modes_are_mass_normalised_and_solve_the_eigenproblem(paper_model):
    """Each mode shape psi satisfies K psi = omega^2 M psi and psi^T M psi = 1, and is orthogonal to phi."""
    m = paper_model
    for mode in modal_analysis(m):
        psi = mode.shape
        w2 = (2 * math.pi * mode.frequency_hz) ** 2
        np.testing.assert_allclose(m.K_mean @ psi, w2 * m.mass * psi, atol=1e-8 * w2 * np.abs(m.mass * psi).max())
        assert psi @ (m.mass * psi) == pytest.approx(1.0, rel=1e-10)
        assert abs(m.rigid_mode @ (m.mass * psi)) < 1e-10


def test_paper_modal_damping_ratios(paper_model):
    """The modal damping ratios of the paper's set (zeta_m = zeta_t = 0.02) lie in 0.02-0.04 (docs/model.md
    section 3)."""
    for mode in modal_analysis(paper_model):
        assert 0.02 <= mode.damping_ratio <= 0.04


def test_pair_modes():
    """A double-helical pair has 3 vibratory DOF; with one half (halves: 1) it is a single-DOF oscillator
    at sqrt(k cos^2(beta_b) / m_e) / 2 pi, m_e = (1/m_1 + 1/m_2)^-1."""
    m = assemble(load_gearset("pair_helical"))
    assert len(modal_analysis(m)) == 3
    m1 = assemble(load_gearset("pair_helical", {"halves": 1}))
    modes = modal_analysis(m1)
    assert len(modes) == 1
    cb = math.cos(m1.geometry.transverse.beta_b)
    me = 1 / (1 / m1.mass[0] + 1 / m1.mass[1])
    assert modes[0].frequency_hz == pytest.approx(math.sqrt(m1.k_mean[0] * cb ** 2 / me) / (2 * math.pi), rel=1e-10)


def _rule(model, group, l):
    gs = model.gearset
    N, s = gs.n_planets, gs.stagger
    kind, fam = group[0].kind, group[0].family
    integer = (l * gs.z_sun) % N == 0
    kind_ok = integer if kind == "rotational" else not integer
    if gs.halves == 1:
        return kind_ok
    fam_ok = abs(math.cos(math.pi * l * s)) > 1e-9 if fam == "in_phase" else abs(math.sin(math.pi * l * s)) > 1e-9
    return kind_ok and fam_ok


@pytest.mark.parametrize("n", [3, 4, 5])
@pytest.mark.parametrize("stagger", [0.0, 0.5])
def test_campbell_phasing_rule(n, stagger):
    """Harmonic l excites rotational modes iff l z_s / N is an integer and planet modes iff it is not; the
    in-phase family iff cos(pi l s) != 0 and the twist family iff sin(pi l s) != 0 (docs/model.md (5.15)), for
    stagger 0 and 0.5 and N = 3, 4, 5."""
    m = assemble(_gs(n, stagger=stagger))
    modes = modal_analysis(m)
    for group in mode_groups(modes):
        for l in range(1, 9):
            assert harmonic_excites(m, group, l) == _rule(m, group, l), (group[0].kind, group[0].family, l)
    if stagger == 0.0:
        # aligned apex: the twist family is never excited
        for entry in campbell(m, modes, harmonics=8):
            if entry.family == "twist":
                assert not entry.excited


def test_campbell_rule_single_helical():
    """In a single-helical set only the planet/rotational rule applies."""
    m = assemble(_gs(3, halves=1))
    modes = modal_analysis(m)
    for group in mode_groups(modes):
        for l in range(1, 7):
            assert harmonic_excites(m, group, l) == _rule(m, group, l)


def test_campbell_resonance_speeds(paper_model):
    """The resonance speed of mode f with harmonic l is f / (l f_m per rpm), f_m per rpm = z_s z_r /
    ((z_s + z_r) 60) Hz (ring fixed, sun input); the table covers every mode group and harmonic."""
    m = paper_model
    gs = m.gearset
    per_rpm = gs.z_sun * gs.z_ring / (gs.z_sun + gs.z_ring) / 60.0
    assert mesh_frequency_per_rpm_hz(gs) == pytest.approx(per_rpm, rel=1e-14)
    assert m.omega_m / (2 * math.pi) == pytest.approx(per_rpm * gs.speed_rpm, rel=1e-14)
    modes = modal_analysis(m)
    table = campbell(m, modes, harmonics=4)
    assert len(table) == 4 * len(mode_groups(modes))
    for e in table:
        assert e.speed_rpm == pytest.approx(e.frequency_hz / (e.harmonic * per_rpm), rel=1e-12)


def test_paper_planet_mode_resonates_near_11600_rpm(paper_model):
    """The paper's in-phase planet mode (3672 Hz) meets mesh harmonic 1 near 11 600 r/min, the paper's
    global resonance, and harmonic 1 does excite it (l z_s / N = 23/3 is not an integer)."""
    entries = [e for e in campbell(paper_model, harmonics=2)
               if e.kind == "planet" and e.family == "in_phase" and e.harmonic == 1]
    assert len(entries) == 1
    e = entries[0]
    assert e.frequency_hz == pytest.approx(3672.0, abs=2.0)
    assert e.speed_rpm == pytest.approx(11600.0, abs=20.0)
    assert e.excited
