"""The numpy reference integrator (docs/model.md section 5): Kv = 1 under constant stiffness, mean Kv = 1 in a periodic
steady state, agreement with scipy's DOP853 at two tolerances, closed-form linear harmonic responses of the
planetary set and of the single-mesh oscillator, and tooth separation with backlash near resonance.
Runs are kept short (a few thousand RK4 steps each)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from herringbone.integrate.reference import simulate_reference
from herringbone.model.assembly import assemble, static_solution
from herringbone.model.modes import modal_analysis
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings

pytestmark = pytest.mark.slow


def test_constant_stiffness_settles_to_kv_one():
    """With constant stiffness and no backlash contact loss the response from rest (initial_state: zero)
    decays to the static state: Kv = 1 on every half-mesh (max and min within 1e-6)."""
    gs = load_gearset("paper2016", {"waveform": "constant", "backlash_um": 0.0})
    r = simulate_reference(gs, RunSettings(initial_state="zero", transient_periods=90, record_periods=12,
                                           steps_per_period=64))
    assert r.row["status"] == "ok"
    np.testing.assert_allclose(r.per_mesh["kv_max"], 1.0, atol=1e-6)
    np.testing.assert_allclose(r.per_mesh["kv_min"], 1.0, atol=1e-6)
    assert r.row["regime"] == "no_impact"


def test_converged_equilibrium_is_period_one():
    """A response that has decayed to the static equilibrium (a fixed point of the Poincare map) is
    period 1 by the test of docs/model.md (5.10), max_k |P_n - P_(n-1)|_k <= tol max_k |P_n|_k."""
    gs = load_gearset("paper2016", {"waveform": "constant", "backlash_um": 0.0})
    r = simulate_reference(gs, RunSettings(initial_state="zero", transient_periods=90, record_periods=12,
                                           steps_per_period=64))
    assert r.row["period"] == 1


def test_constant_stiffness_with_backlash_stays_static():
    """With backlash but enough load to stay in contact, constant stiffness from the static start keeps
    Kv = 1 exactly (the static state is an equilibrium of the integrated equations), also for a pair."""
    for name in ("paper2016", "pair_helical"):
        gs = load_gearset(name, {"waveform": "constant"})
        r = simulate_reference(gs, RunSettings(transient_periods=5, record_periods=12, steps_per_period=64))
        np.testing.assert_allclose(r.per_mesh["kv_max"], 1.0, atol=1e-9)
        np.testing.assert_allclose(r.per_mesh["kv_min"], 1.0, atol=1e-9)
        assert r.row["sep_frac" + ("_sp" if name == "paper2016" else "")] == 0.0


def test_time_mean_kv_is_one_in_periodic_steady_state():
    """In a bounded periodic steady state the time mean of each half-mesh force equals the static load
    (the planets share it equally), so mean Kv ~ 1 to 1e-3 under the TW; the state is period 1."""
    gs = load_gearset("paper2016")
    r = simulate_reference(gs, RunSettings(transient_periods=100, record_periods=12, steps_per_period=64))
    assert r.row["period"] == 1
    np.testing.assert_allclose(r.per_mesh["kv_mean"], 1.0, atol=1e-3)
    assert r.row["kv_mean_sp"] == pytest.approx(1.0, abs=1e-3)
    assert r.row["kv_mean_rp"] == pytest.approx(1.0, abs=1e-3)
    assert r.row["kv_max_sp"] > 1.05       # the TW does perturb the mesh forces
    assert r.row["regime"] == "no_impact"


def _rel_diff(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def test_rk4_agrees_with_dop853_at_two_tolerances():
    """RK4 (512 steps per mesh period) agrees with scipy's DOP853 on the paper's set under the TW with
    backlash: peak and minimum Kv of every half-mesh within 1e-3 relative at rtol 1e-6 and within 1e-4 at
    rtol 1e-8, and the difference shrinks as DOP853's tolerance tightens (RK4 is the more accurate)."""
    gs = load_gearset("paper2016")
    st = RunSettings(transient_periods=4, record_periods=12, steps_per_period=512)
    rk = simulate_reference(gs, st, method="rk4")
    diffs = []
    for rtol, bound in ((1e-6, 1e-3), (1e-8, 1e-4)):
        dp = simulate_reference(gs, st, method="dop853", rtol=rtol, atol=rtol * 1e-2)
        d = max(_rel_diff(rk.per_mesh["kv_max"], dp.per_mesh["kv_max"]),
                _rel_diff(rk.per_mesh["kv_min"], dp.per_mesh["kv_min"]))
        assert d < bound
        diffs.append(d)
    assert diffs[1] < diffs[0]


def test_rk4_agrees_with_dop853_smooth_waveform():
    """With the smooth SW (no kinks in time) RK4 at 512 steps is accurate to ~1e-8 and DOP853's error
    decides: the RK4 - DOP853 difference drops from rtol 1e-6 to rtol 1e-9 and stays below 1e-5."""
    gs = load_gearset("paper2016", {"waveform": "sinusoid"})
    st = RunSettings(transient_periods=4, record_periods=12, steps_per_period=512)
    rk = simulate_reference(gs, st, method="rk4")
    d = []
    for rtol in (1e-6, 1e-9):
        dp = simulate_reference(gs, st, method="dop853", rtol=rtol, atol=rtol * 1e-2)
        d.append(_rel_diff(rk.per_mesh["kv_max"], dp.per_mesh["kv_max"]))
    assert d[1] < d[0] and d[0] < 1e-5
    assert d[1] < 1e-7


def _harmonic_response(model, omega):
    """Closed-form steady-state response of the linear mean-stiffness system to the TE
    e_m = e_a sin(omega (t - gamma_m T_m) + phi_e): complex amplitudes of the deflection D and force F per
    half-mesh, from the reduced matrices (y'' + C_r y' + K_r y = Phi^T G^T (k + i omega c) e)."""
    e_hat = -1j * model.te_amplitude_m * np.exp(1j * (model.te_phase_rad - 2 * np.pi * model.delays))
    z = model.k_mean + 1j * omega * model.c_mesh
    Phi = model.basis
    K_r, C_r = model.reduced_matrices()
    n = K_r.shape[0]
    Y = np.linalg.solve(K_r - omega ** 2 * np.eye(n) + 1j * omega * C_r, Phi.T @ model.G.T @ (z * e_hat))
    D = model.G @ (Phi @ Y) - e_hat
    # the same from the full (singular at omega = 0 only) dynamic stiffness in physical coordinates
    K = model.K_t + model.G.T @ (model.k_mean[:, None] * model.G)
    C = model.C_t + model.G.T @ (model.c_mesh[:, None] * model.G)
    Q = np.linalg.solve(K - omega ** 2 * np.diag(model.mass) + 1j * omega * C, model.G.T @ (z * e_hat))
    np.testing.assert_allclose(model.G @ Q - e_hat, D, rtol=1e-8, atol=1e-12 * np.abs(D).max())
    return D, z * D


@pytest.mark.parametrize("stagger", [0.0, 0.5])
def test_linear_planetary_matches_closed_form_harmonic_response(stagger):
    """A linear case (constant stiffness, no backlash, TE sinusoid of 1 um) near the planet-mode resonance
    settles to the closed-form harmonic response: the deflection amplitude at f_m of every half-mesh equals
    |D| of the linear solve, and peak Kv is 1 + |F|/F_0 (to the sampling of the record); with the halves
    staggered by half a period the R-half errors are delayed too and the twist family responds."""
    gs = load_gearset("paper2016", {"waveform": "constant", "backlash_um": 0.0, "te_amplitude_um": 1.0,
                                    "te_phase_deg": 30.0, "speed_rpm": 11000.0, "stagger": stagger})
    model = assemble(gs)
    S = 64
    r = simulate_reference(model, RunSettings(transient_periods=170, record_periods=12, steps_per_period=S))
    D, F = _harmonic_response(model, model.omega_m)
    amp_um = np.abs(D) / 1e-6
    if stagger == 0.0:
        assert amp_um.max() > 1.5      # amplified by the nearby in-phase resonances
    else:
        # cos(pi l s) = 0 for l = 1: harmonic 1 drives only the twist family (~15 kHz, far above f_m),
        # so the in-phase resonances near 3.6 kHz do not amplify the response
        assert amp_um.max() < 1.1
    np.testing.assert_allclose(r.harmonics_um[:, 0, 0], amp_um, rtol=2e-3)
    # no content at other harmonics or sub-harmonics in a linear response
    assert r.harmonics_um[:, 1:, 0].max() < 2e-3 * amp_um.max()
    assert r.harmonics_um[:, 0, 1].max() < 2e-3 * amp_um.max()
    kv_amp = np.abs(F) / model.F0
    assert np.all(r.per_mesh["kv_max"] <= 1 + kv_amp * (1 + 2e-3))
    assert np.all(r.per_mesh["kv_max"] >= 1 + kv_amp * math.cos(math.pi / S) * (1 - 2e-3))
    np.testing.assert_allclose(r.per_mesh["kv_mean"], 1.0, atol=1e-3)


def test_single_mesh_oscillator_matches_closed_form():
    """The pair with one half reduces to a single-DOF oscillator in delta:
    (m_e / cos^2 beta_b)(delta'' + e'') + c delta' + k delta = F_0; under constant stiffness and a TE
    e_a sin(omega t) its steady-state amplitude is omega^2 m* e_a / |k - omega^2 m* + i omega c|
    (m* = m_e / cos^2 beta_b), computed here without the engine's matrices."""
    gs = load_gearset("pair_helical", {"halves": 1, "waveform": "constant", "backlash_um": 0.0,
                                       "te_amplitude_um": 2.0})
    model = assemble(gs)
    geo = model.geometry
    cb = math.cos(geo.transverse.beta_b)
    rb1, rb2 = geo.gears["pinion"].r_b * 1e-3, geo.gears["gear"].r_b * 1e-3
    m1, m2 = gs.inertia_pinion_kgm2 / rb1 ** 2, gs.inertia_gear_kgm2 / rb2 ** 2
    me = 1.0 / (1.0 / m1 + 1.0 / m2)
    k = gs.k_mean_gn_m * 1e9
    c = 2 * gs.damping_ratio_mesh * math.sqrt(k * me)
    mstar = me / cb ** 2
    fn = math.sqrt(k / mstar) / (2 * math.pi)
    assert modal_analysis(model)[0].frequency_hz == pytest.approx(fn, rel=1e-10)
    speed = 0.9 * fn / (gs.z_pinion / 60.0)          # f_m = 0.9 f_n
    model = assemble(gs.replace(speed_rpm=speed))
    w = model.omega_m
    H = w ** 2 * mstar / (k - w ** 2 * mstar + 1j * w * c)
    amp = abs(H) * gs.te_amplitude_um
    F_amp = abs((k + 1j * w * c) * H) * gs.te_amplitude_um * 1e-6
    F0 = gs.torque_nm / (rb1 * cb)
    assert model.F0 == pytest.approx(F0, rel=1e-12)
    S = 64
    r = simulate_reference(model, RunSettings(transient_periods=140, record_periods=12, steps_per_period=S))
    assert r.harmonics_um[0, 0, 0] == pytest.approx(amp, rel=2e-3)
    kv_amp = F_amp / F0
    assert r.per_mesh["kv_max"][0] <= 1 + kv_amp * (1 + 2e-3)
    assert r.per_mesh["kv_max"][0] >= 1 + kv_amp * math.cos(math.pi / S) * (1 - 2e-3)
    assert r.per_mesh["kv_min"][0] == pytest.approx(2.0 - r.per_mesh["kv_max"][0], abs=1e-2 * kv_amp)


def test_backlash_separation_near_resonance():
    """With backlash and a low load near resonance (the spur pair at 13 500 r/min, resonance ~14 400) the
    teeth separate (sep_frac > 0, regime single- or double-sided), while far below resonance (3000 r/min)
    the same set stays in contact."""
    gs = load_gearset("pair_spur")
    st = RunSettings(transient_periods=150, record_periods=12, steps_per_period=64)
    near = simulate_reference(gs.replace(speed_rpm=13500.0), st)
    assert near.row["sep_frac"] > 0.05
    assert near.row["regime"] in ("single_sided", "double_sided")
    assert near.row["kv_max"] > 2.0
    far = simulate_reference(gs.replace(speed_rpm=3000.0), RunSettings(transient_periods=60, record_periods=12,
                                                                         steps_per_period=64))
    assert far.row["sep_frac"] == 0.0
    assert far.row["regime"] == "no_impact"


def test_start_has_no_rigid_momentum_and_poincare_shapes(paper_model):
    """The static start carries no rigid-mode content, and the Poincare record has one point per mesh
    period of the record window for every half-mesh."""
    q = static_solution(paper_model)
    assert abs(paper_model.rigid_mode @ (paper_model.mass * q)) < 1e-12 * np.abs(paper_model.mass * q).sum()
    r = simulate_reference(paper_model, RunSettings(transient_periods=2, record_periods=12, steps_per_period=64))
    assert r.poincare_defl_um.shape == (12, paper_model.n_meshes)
    qf, qdf = r.final_state
    assert abs(paper_model.rigid_mode @ (paper_model.mass * qdf)) < 1e-9 * np.abs(paper_model.mass * qdf).sum()


def test_reference_takes_spur_jumps_at_period_starts_from_the_right():
    """The spur pair's stiffness jumps exactly at the mesh-period starts. The reference clock is a step
    count plus a position in the period (never t / T_m), so at every sample on a period start it uses
    the stiffness just after the jump, as the Taichi kernels do: the user-facing reference and the
    ensemble agree at equal steps (S = 77) on peak and minimum Kv to 1e-9 and on the regime, without
    any snapping of the clock."""
    from herringbone.integrate.ensemble import run_batch
    from herringbone.model.stiffness import stiffness_ratio

    gs = load_gearset("pair_spur")
    model = assemble(gs)
    st = RunSettings(transient_periods=40, record_periods=12, steps_per_period=77)
    ref = simulate_reference(gs, st, keep_series=True)
    k_start = ref.series["stiffness_n_m"][::77, 0]
    wf = model.waveforms[0]
    right = model.k_mean[0] * stiffness_ratio(np.array([0.0]), wf.ea, wf.eb)[0]
    assert model.delays[0] == 0.0 and np.all(k_start == right)
    ens = run_batch([gs], st)
    for key in ("kv_max", "kv_min"):
        assert abs(ens.per_mesh[key][0, 0] - ref.per_mesh[key][0]) < 1e-9, key
    assert ens.rows()[0]["regime"] == ref.row["regime"]
