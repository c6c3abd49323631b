"""Time-varying mesh stiffness (docs/model.md section 2): the trapezoid waveform from the contact-line length (2.1) in
all three helix cases and the spur limit, its Fourier coefficients, and the aligned sinusoid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from herringbone.model.assembly import assemble
from herringbone.model.geometry import geometry
from herringbone.model.stiffness import (
    harmonic_coefficients,
    make_waveform,
    pairs_in_contact,
    single_pair_ratio,
    stiffness_ratio,
    tw_extremes,
    tw_first_harmonic_phase,
)

# (ea, eb) of the three helix cases and the spur limit, plus the paper's two meshes
CASE1 = (1.57, 0.37)
CASE2 = (1.45, 1.45)
CASE3 = (1.30, 1.85)
SPUR = (1.64, 0.0)
ALL = {"case1": CASE1, "case2": CASE2, "case3": CASE3, "spur": SPUR, "case1_ea_above_2": (2.3, 0.6),
       "case3_wide": (1.2, 3.4)}


def _kinks(ea, eb):
    """Where one period of the TW can change slope or jump, derived here from docs/model.md (2.1): the pair shape
    has corners at 0, min(ea, eb), max(ea, eb), ea + eb (spur: 0 and ea), folded into [0, 1)."""
    edges = [0.0, ea] if eb == 0.0 else [0.0, min(ea, eb), max(ea, eb), ea + eb]
    return np.unique(np.concatenate([[0.0, 1.0], np.mod(np.array(edges), 1.0)]))


def _exact_mean(f, ea, eb, offset=0.0):
    """Mean of a piecewise-linear periodic function over one period: 3-point Gauss-Legendre on every
    sub-interval between kinks (exact for linear pieces), the period starting at ``offset``."""
    pts = np.unique(np.concatenate([np.mod(_kinks(ea, eb) - offset, 1.0), [0.0, 1.0], np.linspace(0.0, 1.0, 17)]))
    x, w = np.polynomial.legendre.leggauss(3)
    total = 0.0
    for a, b in zip(pts[:-1], pts[1:]):
        u = 0.5 * (a + b) + 0.5 * (b - a) * x
        total += 0.5 * (b - a) * np.sum(w * f(u + offset))
    return total


@pytest.mark.parametrize("name", list(ALL))
def test_mean_tw_equals_k_mean(name):
    """The time mean of the TW over one mesh period is exactly k_m (P16: xi = k_m / L_m, and the mean of
    L(x) over a base pitch is eps_alpha B / cos(beta_b)), for all three cases and the spur limit."""
    ea, eb = ALL[name]
    for offset in (0.0, 0.37):
        mean = _exact_mean(lambda u: stiffness_ratio(u, ea, eb), ea, eb, offset)
        assert mean == pytest.approx(1.0, abs=1e-9)


def test_mean_tw_of_assembled_paper_meshes(paper_model):
    """Every assembled half-mesh of the paper's set has a time-mean stiffness k_m (0.32 / 0.45 GN/m),
    whatever its phase delay."""
    m = paper_model
    n = 20000
    t = (np.arange(n) + 0.5) / n * m.T_m
    mean = m.stiffness(t).mean(axis=0)
    np.testing.assert_allclose(mean, m.k_mean, rtol=1e-6)
    assert set(np.round(m.k_mean / 1e9, 12)) == {0.32, 0.45}


@pytest.mark.parametrize("ea", [1.64, 1.25, 2.4])
def test_spur_tw_is_rectangular_wave(ea):
    """Spur TW is a rectangular wave between floor(eps_alpha) and ceil(eps_alpha) tooth pairs (k = n k_m /
    eps_alpha), and the fraction of a period with ceil(eps_alpha) pairs in contact is frac(eps_alpha)."""
    n = 200000
    u = (np.arange(n) + 0.5) / n
    k = stiffness_ratio(u, ea, 0.0)
    lo, hi = math.floor(ea), math.ceil(ea)
    levels = np.unique(np.round(k * ea, 12))
    np.testing.assert_allclose(levels, [lo, hi], atol=1e-12)
    duty = np.mean(np.isclose(k * ea, hi))
    assert duty == pytest.approx(ea - lo, abs=2.0 / n)
    pairs = pairs_in_contact(u, ea, 0.0)
    assert set(np.unique(pairs)) == {lo, hi}
    np.testing.assert_array_equal(pairs, np.round(k * ea).astype(int))
    # one jump up and one jump down per period
    jumps = np.count_nonzero(np.diff(np.concatenate([k, k[:1]])))
    assert jumps == 2


def test_spur_from_gearset_is_rectangular():
    """The spur pair preset (beta = 0) gives a stiffness that takes only the two values k_m floor(ea)/ea
    and k_m ceil(ea)/ea over a mesh period."""
    from herringbone.parameters.loading import load_gearset

    gs = load_gearset("pair_spur")
    m = assemble(gs)
    ea = m.geometry.meshes[""].eps_alpha
    t = (np.arange(4000) + 0.5) / 4000 * m.T_m
    k = m.stiffness(t)[:, 0] / m.k_mean[0]
    np.testing.assert_allclose(np.unique(np.round(k, 9)), [math.floor(ea) / ea, math.ceil(ea) / ea], atol=1e-9)


def _physical_plateau(gs, kind):
    """Plateau of one pair's k_1 / k_m from docs/model.md (2.1) in physical lengths: l = B tan(beta_b)/sin(beta_b) =
    B / cos(beta_b) in case 1 and g / sin(beta_b) in case 3; k_1 = xi l with xi = k_m / L_m, L_m =
    eps_alpha B / cos(beta_b)."""
    geo = geometry(gs)
    mg = geo.meshes[kind]
    bb = geo.transverse.beta_b
    B = gs.face_width_mm
    l = min(B * math.tan(bb), mg.g) / math.sin(bb)
    L_m = mg.eps_alpha * B / math.cos(bb)
    return mg, l / L_m


@pytest.mark.parametrize("beta,case", [(16.0, 1), (None, 2), (26.0, 3)])
def test_single_pair_shapes_and_plateaus(paper, beta, case):
    """One tooth pair's stiffness over its contact (0 <= x <= g + B tan(beta_b)) is a trapezoid in case 1
    (ramps of length eps_beta, plateau 1/eps_alpha of k_m, the plateau l = B / cos(beta_b)), a triangle in
    case 2 (peak at x = g) and a trapezoid in case 3 (ramps of length eps_alpha, plateau 1/eps_beta, the
    plateau l = g / sin(beta_b)); plateau length |eps_alpha - eps_beta| base pitches."""
    from herringbone.model.geometry import beta0_deg

    gs = paper.replace(face_width_mm=60.0)
    if beta is None:
        beta = beta0_deg(gs, "sp")
    gs = gs.replace(helix_angle_deg=beta)
    mg, plateau_phys = _physical_plateau(gs, "sp")
    assert mg.case == case
    ea, eb = mg.eps_alpha, mg.eps_beta
    short, long_ = min(ea, eb), max(ea, eb)
    u = np.linspace(-0.2, ea + eb + 0.2, 40001)
    k1 = single_pair_ratio(u, ea, eb)
    top = k1.max()
    assert top == pytest.approx(plateau_phys, rel=1e-9)
    assert top == pytest.approx(1.0 / long_, rel=1e-9)
    # zero outside the contact, linear ramps of slope 1/(ea eb) on [0, short] and [long, ea+eb]
    assert np.all(k1[(u <= 0) | (u >= ea + eb)] == 0.0)
    up = (u > 0) & (u < short)
    down = (u > long_) & (u < ea + eb)
    np.testing.assert_allclose(k1[up], u[up] / (ea * eb), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(k1[down], (ea + eb - u[down]) / (ea * eb), rtol=1e-9, atol=1e-12)
    flat = (u >= short) & (u <= long_)
    width = long_ - short
    if case == 2:
        assert width == pytest.approx(0.0, abs=1e-8 * ea)
        assert u[np.argmax(k1)] == pytest.approx(ea, abs=1e-3)
    else:
        assert width > 0.05
        np.testing.assert_allclose(k1[flat], top, rtol=1e-12)


def test_single_pair_spur_is_box():
    """Spur: one pair carries k_m / eps_alpha for 0 <= x < g and nothing outside (a box of length ea)."""
    ea = 1.64
    u = np.linspace(-0.5, 2.5, 3001)
    k1 = single_pair_ratio(u, ea, 0.0)
    inside = (u >= 0) & (u < ea)
    np.testing.assert_allclose(k1[inside], 1.0 / ea)
    assert np.all(k1[~inside] == 0.0)


def test_tw_is_sum_of_shifted_single_pairs():
    """L(x) = sum_n l(x + n p_bt) (P15): the TW at u is the sum of the single-pair shape at u + n."""
    for ea, eb in ALL.values():
        u = np.linspace(0.0, 1.0, 1001)[:-1]
        total = sum(single_pair_ratio(u + n, ea, eb) for n in range(8))
        np.testing.assert_allclose(stiffness_ratio(u, ea, eb), total, rtol=1e-12, atol=1e-12)


def test_paper_tw_peaks(paper):
    """The paper's k_m = 0.32 / 0.45 GN/m give TW peaks 2 k_m / eps_alpha = 0.407 / 0.498 GN/m (docs/model.md section 6;
    the paper reports 0.41 / 0.49)."""
    from herringbone.model.derived import derived_quantities

    d = derived_quantities(paper)
    assert d["k_peak_sp_gn_m"] == pytest.approx(0.407, abs=1e-3)
    assert d["k_peak_rp_gn_m"] == pytest.approx(0.498, abs=1e-3)
    geo = geometry(paper)
    for kind, km in (("sp", 0.32), ("rp", 0.45)):
        ea = geo.meshes[kind].eps_alpha
        assert d[f"k_peak_{kind}_gn_m"] == pytest.approx(2 * km / ea, rel=1e-9)


def test_tw_extremes_match_dense_sampling():
    """tw_extremes gives the exact min and max of the piecewise-linear TW (dense sampling agrees), in every
    case; its breakpoints are the corners u = e mod 1 of the shifted single-pair shapes."""
    rng = np.random.default_rng(7)
    cases = list(ALL.values()) + [(float(a), float(b)) for a, b in
                                  zip(rng.uniform(1.0, 2.6, 30), rng.uniform(0.05, 3.0, 30))]
    for ea, eb in cases:
        u = np.linspace(0.0, 1.0, 200001)
        k = stiffness_ratio(u, ea, eb)
        lo, hi = tw_extremes(ea, eb)
        assert lo == pytest.approx(k.min(), abs=1e-4)
        assert hi == pytest.approx(k.max(), abs=1e-4)
        assert lo <= k.min() + 1e-12 and hi >= k.max() - 1e-12


@pytest.mark.parametrize("name", list(ALL))
def test_harmonic_coefficients_match_fft(name):
    """The exact Fourier coefficients c_l of k/k_m = sum c_l exp(2 pi i l u) equal those of an FFT of the
    sampled stiffness_ratio (c_0 = 1: the mean is k_m)."""
    ea, eb = ALL[name]
    n = 1 << 16
    u = np.arange(n) / n
    samples = stiffness_ratio(u, ea, eb)
    if eb == 0.0:   # a jump sampled on a grid point: use the mean of the two sides there
        samples = 0.5 * (stiffness_ratio(u, ea, eb) + stiffness_ratio(u - 1e-12, ea, eb))
    fft = np.fft.fft(samples) / n
    orders = np.arange(0, 12)
    c = harmonic_coefficients(ea, eb, orders)
    tol = 1e-4 if eb == 0.0 else 1e-8
    np.testing.assert_allclose(c, fft[orders], atol=tol)
    assert c[0] == pytest.approx(1.0)


def _first_harmonic_phase(samples):
    n = samples.size
    c1 = np.fft.fft(samples)[1] / n
    return (-np.angle(c1)) % (2 * np.pi)


@pytest.mark.parametrize("name", ["case1", "case2", "case3", "spur"])
def test_sinusoid_shares_mean_range_and_phase_with_tw(name):
    """The aligned SW k_m (1 + r cos(omega t - phi_1)) has the TW's mean, by default its range (r = half
    the TW peak-to-peak over k_m) and the phase phi_1 of the TW's first harmonic (docs/model.md section 2)."""
    ea, eb = ALL[name]
    n = 1 << 14
    u = (np.arange(n) + 0.5) / n
    tw = stiffness_ratio(u, ea, eb)
    sw = make_waveform("sinusoid", ea, eb, None, "aligned")(u)
    assert sw.mean() == pytest.approx(1.0, abs=1e-12)
    lo, hi = tw_extremes(ea, eb)
    assert sw.max() - sw.min() == pytest.approx(hi - lo, rel=1e-6)
    phi_tw = _first_harmonic_phase(tw)
    phi_sw = _first_harmonic_phase(sw)
    assert abs(np.angle(np.exp(1j * (phi_tw - phi_sw)))) < 1e-3
    assert tw_first_harmonic_phase(ea, eb) == pytest.approx(phi_tw, abs=1e-3)


def test_paper_sw_phase_and_ratio(paper):
    """For the paper's geometry phi_1 is about 0.48 period (S-P) and 0.60 period (R-P), and the default
    SW ratios are 0.318 and about 0.14 (docs/model.md section 2)."""
    geo = geometry(paper)
    sp, rp = geo.meshes["sp"], geo.meshes["rp"]
    assert tw_first_harmonic_phase(sp.eps_alpha, sp.eps_beta) / (2 * np.pi) == pytest.approx(0.48, abs=0.01)
    assert tw_first_harmonic_phase(rp.eps_alpha, rp.eps_beta) / (2 * np.pi) == pytest.approx(0.60, abs=0.015)
    # the S-P/R-P relative phase that a plain sine would misplace: about 42 deg
    rel = tw_first_harmonic_phase(rp.eps_alpha, rp.eps_beta) - tw_first_harmonic_phase(sp.eps_alpha, sp.eps_beta)
    assert math.degrees(rel) == pytest.approx(42.0, abs=1.0)
    assert make_waveform("sinusoid", sp.eps_alpha, sp.eps_beta, None, "aligned").ratio == pytest.approx(0.318, abs=1e-3)
    assert make_waveform("sinusoid", rp.eps_alpha, rp.eps_beta, None, "aligned").ratio == pytest.approx(0.14, abs=0.01)


def test_sinusoid_phase_sine_is_plain_sine():
    """sinusoid_phase: sine gives k / k_m = 1 + r sin(omega_m t) (the unaligned form)."""
    ea, eb = CASE1
    u = np.linspace(0.0, 3.0, 301)
    wf = make_waveform("sinusoid", ea, eb, 0.25, "sine")
    np.testing.assert_allclose(wf(u), 1.0 + 0.25 * np.sin(2 * np.pi * u), atol=1e-14)


def test_sinusoid_delayed_per_mesh_like_tw(paper):
    """In the assembled set every half-mesh's SW is the base SW delayed by the mesh's gamma (as the TW)."""
    m = assemble(paper.replace(waveform="sinusoid", sinusoid_ratio_sp=0.3, sinusoid_ratio_rp=0.1))
    t = np.linspace(0.0, 2 * m.T_m, 97)
    k = m.stiffness(t)
    for j in range(m.n_meshes):
        kind = m.kinds[m.kind_index[j]]
        mg = m.geometry.meshes[kind]
        r = 0.3 if kind == "sp" else 0.1
        phi = tw_first_harmonic_phase(mg.eps_alpha, mg.eps_beta)
        expect = m.k_mean[j] * (1 + r * np.cos(2 * np.pi * (t / m.T_m - m.delays[j]) - phi))
        np.testing.assert_allclose(k[:, j], expect, rtol=1e-12)


def test_constant_waveform(paper):
    """waveform: constant gives k = k_m at every instant on every mesh."""
    m = assemble(paper.replace(waveform="constant"))
    t = np.linspace(0.0, 3 * m.T_m, 50)
    np.testing.assert_allclose(m.stiffness(t), np.broadcast_to(m.k_mean, (50, m.n_meshes)), rtol=0)


@pytest.mark.parametrize("name", ["case1", "case2", "case3", "case1_ea_above_2", "case3_wide"])
def test_helical_pairs_in_contact_average_total_contact_ratio(name):
    """The number of tooth pairs with a contact line of non-zero length alternates between floor and ceil of
    the total contact ratio eps_alpha + eps_beta, and its time mean over a period equals eps_alpha + eps_beta."""
    ea, eb = ALL[name]
    n = 200000
    u = (np.arange(n) + 0.5) / n
    pairs = pairs_in_contact(u, ea, eb)
    tot = ea + eb
    assert set(np.unique(pairs)) <= {math.floor(tot), math.ceil(tot)}
    assert pairs.mean() == pytest.approx(tot, abs=5.0 / n)
    # where no pair is added or removed the stiffness is continuous: TW has no jumps for helical teeth
    k = stiffness_ratio(np.linspace(0, 1, 100001), ea, eb)
    step = 1.0 / 100000
    assert np.abs(np.diff(k)).max() <= 2.0 * step * math.ceil(tot) / (ea * eb)
