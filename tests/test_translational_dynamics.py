"""Time integration of the translational model (docs/model.md section 8, "Time integration"): the
Taichi ensemble against the numpy reference at equal steps and against scipy's DOP853 on the same
equations (8.11), the rigid-support limit through the same ensemble call as the rotational model, the
isolation of a diverging variant, and a simulate table mixing both models."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from herringbone.integrate.ensemble import run_batch
from herringbone.integrate.reference import simulate_reference
from herringbone.model.assembly import assemble
from herringbone.parameters.gearset import SUPPORT_STIFFNESS_NAMES
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings

# Every test here compiles or runs a Taichi kernel.
pytestmark = pytest.mark.slow

# Short windows: the checks are of the integrators, not of a settled response.
SHORT = RunSettings(transient_periods=4, record_periods=12)


def _paper_tr(**extra):
    """paper2016 with the translational model: floating sun, elastic pins and carrier bearings, and a
    20 um tangential error on pin 1 (so that the planets share unequally and the sun orbits)."""
    return load_gearset("paper2016", {"model": "translational", "planet_pin_error_tangential_um": [20.0, 0.0, 0.0],
                                      **extra})


def _lp99():
    """Lin & Parker's set (constant mesh stiffness) with a 2 um transmission error: a dynamic response."""
    return load_gearset("lin_parker_1999", {"te_amplitude_um": 2.0})


@pytest.fixture(scope="module")
def ensemble_short():
    """One ensemble call: the paper set, LP99, and the paper set again (lane and pack independence)."""
    return run_batch([_paper_tr(), _lp99(), _paper_tr()], SHORT)


def _rel(a, b):
    return abs(a - b) / max(abs(b), 1e-300)


@pytest.mark.parametrize("v, make", [(0, _paper_tr), (1, _lp99)], ids=["paper2016", "lin_parker_1999"])
def test_ensemble_equals_reference_at_equal_steps(ensemble_short, v, make):
    """The kernel and the numpy reference integrate (8.11) with the same fixed RK4 steps and reduce the
    same samples: peak Kv of every half-mesh and k_gamma_dyn agree to 1e-6 relative, and so do the
    support and bearing force maxima, the sun orbit and the axial motion (where above round-off)."""
    row = ensemble_short.rows()[v]
    ref = simulate_reference(make(), SHORT).row
    assert row["status"] == ref["status"] == "ok"
    assert row["steps_per_period"] == ref["steps_per_period"]
    kv = [k for k in ref if k.startswith("kv_max_")]
    assert len(kv) >= 8
    for k in kv + ["k_gamma_dyn_sp", "k_gamma_dyn_rp"]:
        assert _rel(row[k], ref[k]) < 1e-6, (k, row[k], ref[k])
    assert row["k_gamma_sp"] == ref["k_gamma_sp"]
    force = [k for k in ref if k.startswith(("support_force_max_n_", "bearing_force_max_n_"))]
    assert force
    big = max(ref[k] for k in force)
    for k in force + [k for k in ("sun_orbit_um",) if k in ref]:
        assert abs(row[k] - ref[k]) <= 1e-6 * max(abs(ref[k]), 1e-6 * big), (k, row[k], ref[k])
    for k in ref:
        if k.startswith("axial_pp_um_"):
            assert abs(row[k] - ref[k]) <= 1e-6 * max(ref[k], 1e-3), (k, row[k], ref[k])


def test_paper_set_with_a_pin_error_shares_unequally_in_motion(ensemble_short):
    """With a floating sun and N = 3 the static sharing stays equal whatever one pin error (k_gamma = 1,
    docs/model.md (8.14)), but in motion the sun orbits (tens of um) and the planets' peaks differ:
    k_gamma_dyn > 1, and it is at least the worst sun mesh's Kv over the mean one's (a planet carries
    the sum of its halves)."""
    row = ensemble_short.rows()[0]
    assert abs(row["k_gamma_sp"] - 1.0) < 1e-9
    assert row["k_gamma_dyn_sp"] > 1.05
    assert row["sun_orbit_um"] > 1.0
    assert row["bearing_force_max_n_p1"] > 0.0 and row["bearing_force_max_n_carrier"] > 0.0
    # pack independence: the repeated variant is bit-identical
    assert ensemble_short.rows()[2] == row


def test_per_variant_preparation_gives_the_shared_preparation_bit_for_bit(ensemble_short):
    """The translational parameter rows (coast rows, K_t/C_t entries, offsets, supports, projector with
    every rigid mode) packed per variant equal the batched preparation's: the same row, bit for bit."""
    alone = run_batch([_paper_tr()], SHORT, share_preparation=False)
    assert alone.rows()[0] == ensemble_short.rows()[0]


def test_ensemble_within_half_a_percent_of_dop853_on_the_same_equations(ensemble_short):
    """LP99 (docs/model.md section 8): scipy's adaptive DOP853 at rtol 1e-10 on (8.11) (the model's own
    acceleration) and the kernel's fixed RK4 at the default steps give the same peak Kv and
    k_gamma_dyn within 0.5 %."""
    row = ensemble_short.rows()[1]
    ref = simulate_reference(_lp99(), SHORT, method="dop853", rtol=1e-10).row
    for k in ("kv_max_sp", "kv_max_rp", "k_gamma_dyn_sp", "k_gamma_dyn_rp"):
        assert _rel(row[k], ref[k]) < 5e-3, (k, row[k], ref[k])


def test_paper_set_ensemble_within_half_a_percent_of_dop853(ensemble_short):
    """The paper set's translational model (23 coordinates, both flanks, elastic pins): the kernel's
    fixed RK4 at the default steps within 0.5 % of DOP853 at rtol 1e-10 in peak Kv and k_gamma_dyn."""
    row = ensemble_short.rows()[0]
    ref = simulate_reference(_paper_tr(), SHORT, method="dop853", rtol=1e-10).row
    for k in ("kv_max_sp", "kv_max_rp", "k_gamma_dyn_sp", "k_gamma_dyn_rp", "sun_orbit_um"):
        assert _rel(row[k], ref[k]) < 5e-3, (k, row[k], ref[k])


def test_every_support_rigid_gives_the_rotational_peak_kv_through_the_same_call():
    """docs/model.md section 8: every support rigid leaves the rotational model's coordinates and
    equations, so one ensemble call holding both (its own kernel shape each) gives the same peak Kv to
    1e-9 at speeds below, at and above the 11 600 r/min resonance, trapezoid and sinusoidal stiffness,
    with backlash (contact loss at the resonance included)."""
    rigid = {k: "rigid" for k in SUPPORT_STIFFNESS_NAMES}
    cases = [(rpm, wf) for rpm in (5000.0, 11600.0, 15000.0) for wf in ("trapezoid", "sinusoid")]
    rot = [load_gearset("paper2016", {"speed_rpm": rpm, "waveform": wf}) for rpm, wf in cases]
    tr = [load_gearset("paper2016", {"speed_rpm": rpm, "waveform": wf, "model": "translational", **rigid})
          for rpm, wf in cases]
    st = RunSettings(transient_periods=40, record_periods=12, steps_per_period=64)
    res = run_batch(rot + tr, st)
    rows = res.rows()
    assert set(res.status) == {"ok"}
    regimes = {rows[i]["regime"] for i in range(len(cases))}
    assert "double_sided" in regimes or "single_sided" in regimes
    worst = 0.0
    for i in range(len(cases)):
        a, b = rows[i], rows[len(cases) + i]
        assert a["regime"] == b["regime"]
        for k in a:
            if k.startswith("kv_max_"):
                worst = max(worst, _rel(b[k], a[k]))
    assert worst < 1e-9, worst


def test_a_diverging_translational_variant_is_flagged_and_leaves_its_neighbours_unchanged():
    """A translational variant with negative mesh damping (an energy source) diverges: it is marked
    'diverged' with its time and NaN results, and the variants beside it in the same packs give
    bit-identical results to a run without it."""
    good = assemble(_paper_tr())
    unstable = dataclasses.replace(good, c_mesh=-20.0 * good.c_mesh)
    st = RunSettings(transient_periods=30, record_periods=12, steps_per_period=64)
    with_bad = run_batch([good, unstable, good], st)
    clean = run_batch([good], st)
    assert list(with_bad.status) == ["ok", "diverged", "ok"]
    rows = with_bad.rows()
    assert "diverged at t =" in rows[1]["status_detail"]
    assert np.isnan(rows[1]["k_gamma_dyn_sp"]) and np.isnan(rows[1]["sun_orbit_um"])
    assert rows[0] == clean.rows()[0] == rows[2]


def test_simulate_runs_a_table_mixing_rotational_and_translational_rows():
    """engine.simulate on one table with `model: rotational` and `model: translational` rows runs both
    (each through its own kernel): the translational row has the section 8 outputs, the rotational row
    has its own columns and none of those."""
    import herringbone

    df = herringbone.simulate({"model": ["rotational", "translational"], "speed_rpm": [6000.0, 6000.0]},
                              gearset="paper2016",
                              solver={"transient_periods": 4, "record_periods": 12, "steps_per_period": 64})
    assert list(df["status"]) == ["ok", "ok"], list(df["status_detail"])
    assert df["kv_max_sp"].notna().all()
    assert np.isfinite(df.loc[1, "k_gamma_dyn_sp"]) and df.loc[1, "dof"] == 22
    assert np.isnan(df.loc[0, "k_gamma_dyn_sp"]) and df.loc[0, "dof"] == 8


def test_full_mass_matrix_is_refused_by_the_ensemble_and_run_by_the_reference():
    """Rigid pins on an elastically supported carrier with unequally spaced planets couple the
    carrier's translation to its rotation in M (docs/model.md section 8): the ensemble kernel, which
    applies a diagonal M^-1, marks the variant failed naming `model` instead of integrating the wrong
    equations, and the reference integrator (which solves with M) runs it."""
    angles = [0.0, 360.0 * 45 / 132, 360.0 * 90 / 132]        # (z_s + z_r) psi / 360 integer
    gs = load_gearset("paper2016", {"model": "translational", "bearing_stiffness_planet_n_m": "rigid",
                                    "planet_angles_deg": angles})
    model = assemble(gs)
    assert not model.mass_is_diagonal
    res = run_batch([model], SHORT)
    assert list(res.status) == ["failed"]
    assert "model" in res.rows()[0]["status_detail"] and "diagonal" in res.rows()[0]["status_detail"]
    ref = simulate_reference(model, RunSettings(transient_periods=2, record_periods=12, steps_per_period=64)).row
    assert ref["status"] == "ok" and np.isfinite(ref["kv_max_sp"]) and ref["kv_max_sp"] > 1.0


def test_f32_with_two_rigid_body_modes_keeps_no_rigid_content_and_matches_the_reference():
    """A double-helical pair on elastic bearings with no axial support has two rigid-body modes (rotation
    and a common axial shift, (8.12)). In f32 the kernel re-applies the projector with both every mesh
    period, so the final state has no content along either (below 1e-5 of the state's size, in
    M-weighted terms) and the peak Kv is the f64 reference's within f32 rounding (1e-4). (A small set:
    an f32 kernel holds twice the lanes, and its compile grows with them.)"""
    model = assemble(load_gearset("pair_helical", {
        "model": "translational", "bearing_stiffness_pinion_n_m": 5e8, "bearing_stiffness_gear_n_m": 5e8,
        "axial_stiffness_pinion_n_m": 0.0, "axial_stiffness_gear_n_m": 0.0, "mass_pinion_kg": 2.0,
        "mass_gear_kg": 6.0}))
    assert model.n_rigid == 2
    st = RunSettings(transient_periods=4, record_periods=12, steps_per_period=64)
    res = run_batch([model], dataclasses.replace(st, precision="f32"))
    ref = simulate_reference(model, st).row
    row = res.rows()[0]
    assert row["status"] == "ok"
    for k in ("kv_max", "kv_min"):
        assert _rel(row[k], ref[k]) < 1e-4, (k, row[k], ref[k])
    q, qd = res.final_state(0)
    R, M = model.rigid_modes, model.M
    for x in (q, qd):
        assert np.abs(R.T @ M @ x).max() <= 1e-5 * np.abs(M @ x).sum()


def test_coast_flank_contact_from_the_sun_orbit_agrees_with_the_reference():
    """At 4 000 r/min with a 5 um transmission error the floating sun of the pin-error set orbits by
    tens of um, more than the backlash: its radial approach closes the coast-flank gap of some meshes
    (docs/model.md (8.10), d_drive - d_coast is the radial approach), so back-side contact occurs
    ('double_sided'). The kernel's two-flank contact shares (8.18), back-side Kv and peak Kv agree with
    the reference at equal steps."""
    gs = _paper_tr(speed_rpm=4000.0, te_amplitude_um=5.0)
    st = RunSettings(transient_periods=40, record_periods=12, steps_per_period=64)
    row = run_batch([gs], st).rows()[0]
    ref = simulate_reference(gs, st).row
    assert row["regime"] == ref["regime"] == "double_sided"
    assert row["sun_orbit_um"] > gs.backlash_um          # more than the half backlash b
    for k in ref:
        if k.startswith(("sep_frac", "back_frac")):
            assert abs(row[k] - ref[k]) < 1e-6, (k, row[k], ref[k])
        if k.startswith(("kv_max", "kv_back_max")):
            assert _rel(row[k], ref[k]) < 1e-6 or abs(row[k] - ref[k]) < 1e-9, (k, row[k], ref[k])
