"""Spur stiffness jumps: steps split at the jumps (docs/model.md (5.21)) in every integrator.

A spur mesh's stiffness is piecewise constant in time. A classical RK4 step across a jump is first-order
accurate; split at the jumps, each sub-step sees one plateau and the method keeps its fourth order. The
ensemble kernel, the numpy reference and the shooting kernel take the same sub-steps, so they agree at
equal steps, and the Kv peaks include the one-sided forces at the jumps.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from orbit_helpers import monodromy_and_differences

from herringbone.integrate.ensemble import run_batch
from herringbone.integrate.jumps import JUMP_TOL, has_jumps, jump_bases, step_cuts
from herringbone.integrate.reference import simulate_reference
from herringbone.model.assembly import assemble
from herringbone.orbits.shooting import ShootingBatch, shoot
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings


@pytest.fixture(scope="module")
def spur_pair():
    return load_gearset("pair_spur").replace(speed_rpm=6000.0)


@pytest.fixture(scope="module")
def spur_planetary():
    return load_gearset("paper2016").replace(helix_angle_deg=0.0, speed_rpm=6000.0)


@pytest.mark.parametrize("name", ["pair_spur", "paper2016_spur"])
def test_jump_positions_are_exactly_where_the_spur_stiffness_changes(name):
    """Every listed position is a jump of some half-mesh's stiffness, and on a fine grid of the mesh period
    the stiffness changes nowhere else: the list is complete."""
    gs = load_gearset("pair_spur") if name == "pair_spur" else load_gearset("paper2016").replace(helix_angle_deg=0.0)
    model = assemble(gs)
    bases = jump_bases(model)
    assert has_jumps(model) and len(bases) == 2 * model.n_meshes
    for b in bases:
        left, right = model.stiffness_at_phase(b - 1e-9), model.stiffness_at_phase(b + 1e-9)
        assert np.any(np.abs(right - left) > 1e-3 * model.k_mean.max())
    grid = (np.arange(20000) + 0.5) / 20000
    k = model.stiffness_at_phase(grid)
    changed = np.flatnonzero(np.any(np.abs(np.diff(k, axis=0)) > 0.0, axis=1))
    for i in changed:
        lo, hi = grid[i], grid[i + 1]
        assert np.any(((bases >= lo) & (bases <= hi)) | ((bases + 1.0 >= lo) & (bases + 1.0 <= hi)))


def test_helical_sinusoidal_and_constant_stiffness_have_no_jumps():
    """Only the spur trapezoid jumps: the helical paper set, and the spur pair with a sinusoidal or constant
    stiffness, are never split."""
    assert not has_jumps(assemble(load_gearset("paper2016")))
    for wf in ("sinusoid", "constant"):
        assert not has_jumps(assemble(load_gearset("pair_spur").replace(waveform=wf)))


def test_step_cuts_account_for_every_jump_once(spur_planetary):
    """Over one mesh period of S steps, every jump position is an interior split of exactly one step, or
    the end of one (a jump on the grid)."""
    model = assemble(spur_planetary)
    bases = np.unique(np.round(jump_bases(model), 12))
    S = 77
    found = []
    for r in range(S):
        splits, end, _needs = step_cuts(bases, r, S)
        found += [(r + t) / S for t in splits]
        if end:
            found.append(((r + 1) % S) / S)
    found = np.sort(np.array(found) % 1.0)
    assert len(found) == len(bases)
    assert np.abs(found - np.sort(bases)).max() < JUMP_TOL / S * 10


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pair_spur", "paper2016_spur"])
def test_split_steps_keep_rk4_fourth_order_on_spur_sets(name, spur_pair, spur_planetary):
    """The end state after 36 mesh periods from rest: halving the step divides its error (against 2048
    steps) by about 16, RK4's order; an unsplit step across a jump gives about 3 (first order with a
    stiffness that jumps mid-step)."""
    gs = spur_pair if name == "pair_spur" else spur_planetary
    ends = {}
    for S in (64, 128, 256, 2048):
        b = run_batch([gs], RunSettings(steps_per_period=S, transient_periods=24, record_periods=12,
                                        initial_state="zero"))
        ends[S] = np.concatenate([b.final_q_m[0], b.final_qd_m_s[0] / b.models[0].omega_m])
    err = {S: np.abs(ends[S] - ends[2048]).max() for S in (64, 128, 256)}
    assert err[64] / err[128] > 12.0 and err[128] / err[256] > 12.0, err


@pytest.mark.slow
@pytest.mark.parametrize("case", ["pair_impacts", "planetary_te"])
def test_ensemble_equals_the_numpy_reference_at_equal_split_steps(case, spur_pair, spur_planetary):
    """The kernel and the reference take the same sub-steps and the same one-sided forces at the jumps:
    equal peaks, back-side peaks and regime at equal steps, with impacts and with TE."""
    if case == "pair_impacts":
        gs = spur_pair.replace(speed_rpm=14000.0, te_amplitude_um=5.0)
    else:
        gs = spur_planetary.replace(te_amplitude_um=2.0)
    st = RunSettings(steps_per_period=64, transient_periods=30, record_periods=12)
    ens = run_batch([gs], st)
    ref = simulate_reference(gs, st)
    for key in ("kv_max", "kv_min", "kv_back_max", "dpp_um"):
        a, b = ens.per_mesh[key][0], ref.per_mesh[key]
        assert np.allclose(a, b, rtol=1e-9, atol=1e-9), (key, a, b)
    assert ens.rows()[0]["regime"] == ref.row["regime"]
    if case == "pair_impacts":
        assert ref.row["regime"] != "no_impact"


PAIR_CASES = {  # speed_rpm, te_amplitude_um: the contact regimes of the spur pair (docs/validation.md)
    "no_impact": (6000.0, 0.0),
    "no_impact_te": (6000.0, 10.0),
    "single_sided": (12000.0, 0.0),
    "single_sided_te": (14000.0, 5.0),
    "double_sided": (12000.0, 10.0),
}


@pytest.mark.slow
def test_default_steps_give_converged_peaks_on_the_spur_pair_in_every_contact_regime(spur_pair):
    """At the default steps per period (128 for a set whose stiffness jumps, docs/model.md (5.1)), peak Kv
    is within 3e-4 and kv_min within 1e-3 of their values at 2 464 steps, without impacts and with
    single- and double-sided impacts, where the force has kinks no step meets; the contact regime is
    the converged one. Before, 77 (64 at 12 000 r/min) steps and peaks of the samples alone gave a
    kv_min 2.8e-3 high in the smooth trough at 6 000 r/min and peaks 2.5e-3 and 4.1e-3 low with impacts."""
    sets = [spur_pair.replace(speed_rpm=sp, te_amplitude_um=te) for sp, te in PAIR_CASES.values()]
    st = RunSettings(transient_periods=300, record_periods=24)
    base = run_batch(sets, st)
    fine = run_batch(sets, dataclasses.replace(st, steps_per_period=2464))
    assert all(r.steps_per_period == 128 for r in base.runs)
    regimes = [r["regime"] for r in fine.rows()]
    assert regimes == [name.removesuffix("_te") for name in PAIR_CASES]
    for v, name in enumerate(PAIR_CASES):
        assert base.status[v] == fine.status[v] == "ok"
        dpeak = base.per_mesh["kv_max"][v].max() - fine.per_mesh["kv_max"][v].max()
        dlow = base.per_mesh["kv_min"][v].min() - fine.per_mesh["kv_min"][v].min()
        assert abs(dpeak) < 3e-4, (name, dpeak)
        assert abs(dlow) < 1e-3, (name, dlow)
    assert [r["regime"] for r in base.rows()] == regimes


@pytest.mark.slow
def test_default_steps_give_converged_peaks_on_the_spur_planetary_set(spur_planetary):
    """The paper's set with straight teeth at its default steps (290, from its highest mode): peak Kv within
    3e-4 and kv_min within 1e-4 of 8 times the steps, the same contact regime."""
    base = run_batch([spur_planetary], RunSettings())
    S, T = base.runs[0].steps_per_period, base.runs[0].transient_periods
    fine = run_batch([spur_planetary], RunSettings(steps_per_period=8 * S, transient_periods=T))
    for b in (base, fine):
        assert b.status[0] == "ok"
    assert abs(base.per_mesh["kv_max"][0].max() - fine.per_mesh["kv_max"][0].max()) < 3e-4
    assert abs(base.per_mesh["kv_min"][0].min() - fine.per_mesh["kv_min"][0].min()) < 1e-4
    assert base.rows()[0]["regime"] == fine.rows()[0]["regime"]


@pytest.mark.slow
def test_shooting_on_a_spur_pair_matches_brute_force_and_its_monodromy_is_the_period_map_derivative(spur_pair):
    """Shooting restarts at the jumps: its orbit's peaks equal the ensemble's at equal steps, and its
    monodromy (tangents through the same sub-steps) equals a central finite difference of the discrete
    period map, which in contact (no impact) is affine in the state."""
    st = RunSettings(steps_per_period=77, transient_periods=600, record_periods=12)
    brute = run_batch([spur_pair], st)
    res = shoot([spur_pair], 1, settings=st)
    assert res.converged[0]
    assert abs(res.kv_max[0].max() - brute.per_mesh["kv_max"][0].max()) < 1e-7
    assert abs(res.kv_min[0].min() - brute.per_mesh["kv_min"][0].min()) < 1e-7
    mono, fd = monodromy_and_differences(ShootingBatch([spur_pair], st), res.u[0])
    assert np.abs(fd - mono).max() < 1e-6 * np.abs(mono).max()


@pytest.mark.slow
def test_reference_solver_splits_the_same_steps_through_run_settings(spur_pair):
    """A study's steps per period reach the splitting unchanged: a variant's own S
    (``dataclasses.replace``) gives the same result through the ensemble as the reference."""
    st = dataclasses.replace(RunSettings(transient_periods=20, record_periods=12), steps_per_period=100)
    a = run_batch([spur_pair], st).per_mesh["kv_max"][0]
    b = simulate_reference(spur_pair, st).per_mesh["kv_max"]
    assert np.allclose(a, b, rtol=1e-10)
