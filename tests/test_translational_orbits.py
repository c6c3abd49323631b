"""Periodic orbits of the translational model (docs/model.md section 8; docs/periodic_orbits.md):
shooting against a long brute-force run of the ensemble, the monodromy against finite differences of
the numpy reference's period map, the linear time-invariant closed form, every rigid-body mode removed,
mixed batches equal to lone runs, continuation in speed and the study chunk adapter.

Each test states the fact it checks. Kept lean: one speed or a few, one compile per shape (the
paper set's translational shape and the translational pair's).
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from herringbone.integrate.ensemble import run_batch
from herringbone.integrate.reference import _rk4_step, _Scaled
from herringbone.orbits.continuation import ContinuationOptions, continue_branches
from herringbone.orbits.shooting import ShootingBatch, linear_multipliers, shoot
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings

# Every test here compiles or runs a Taichi kernel.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def paper_tr():
    """paper2016 with the translational model at 9000 r/min and a 20 um tangential error on pin 1: the
    floating sun orbits (28 um), the planets share unequally (k_gamma_dyn 1.40), all meshes in contact."""
    return load_gearset("paper2016", {"model": "translational", "planet_pin_error_tangential_um": [20.0, 0.0, 0.0],
                                      "speed_rpm": 9000.0})


def _mixed(base):
    """Variants of one translational kernel shape whose bases and parameters differ: inertias, masses,
    bearing stiffnesses and helix angle (M, the rigid rotation and hence Phi change with them)."""
    return [base,
            base.replace(inertia_planet_kgm2=0.004, inertia_sun_kgm2=0.01, helix_angle_deg=35.0,
                         bearing_stiffness_carrier_n_m=1.0e9),
            base.replace(mass_planet_kg=2.0, mass_sun_kg=5.0, helix_angle_deg=25.0,
                         bearing_stiffness_planet_n_m=2.0e9)]


@pytest.fixture(scope="module")
def mixed_shot(paper_tr):
    return shoot(_mixed(paper_tr), 1, warmup_periods=20)


def _pair_two_rigid_modes():
    """The translational double-helical pair with neither body held axially: two rigid-body modes,
    the rotation and the axial shift of both bodies (docs/model.md, "The translational pair")."""
    return load_gearset("pair_helical", {"model": "translational", "bearing_stiffness_pinion_n_m": 1.0e9,
                                         "bearing_stiffness_gear_n_m": 1.0e9, "axial_stiffness_pinion_n_m": 0.0,
                                         "axial_stiffness_gear_n_m": 0.0, "mass_pinion_kg": 3.4,
                                         "mass_gear_kg": 16.0, "te_amplitude_um": 1.0})


def test_orbit_matches_long_brute_force_run(paper_tr, mixed_shot):
    """The period-1 orbit found by shooting is where a long ensemble run from the static state settles
    (1600 mesh periods at equal steps; the slowest multiplier, 0.989, leaves 1e-8 of the start): the
    peak Kv of both kinds, k_gamma_dyn of both kinds, the bearing force maxima and the sun orbit within
    1e-6 relative, and the ensemble's final section state is the orbit's section state within 1e-6 of
    its size. The orbit is stable."""
    res = mixed_shot
    assert res.converged[0] and res.floquet.stable[0], res.status_detail[0]
    row = res.rows()[0]
    S = int(res.batch.S[0])
    brute = run_batch([paper_tr], RunSettings(transient_periods=1600, record_periods=4, steps_per_period=S))
    assert brute.status[0] == "ok" and brute.period[0] == 1
    ref = brute.rows()[0]
    keys = [k for k in row if k.startswith(("kv_max_", "k_gamma_dyn_", "bearing_force_max_n_", "sun_orbit_um"))]
    assert len(keys) == 2 + 2 + 4 + 1 and set(keys) <= set(ref)
    assert row["k_gamma_dyn_sp"] > 1.3                   # a pin error: the planets really share unequally
    for k in keys:
        assert abs(row[k] - ref[k]) <= 1e-6 * abs(ref[k]), (k, row[k], ref[k])
    q, qd = res.physical_state(0)
    assert np.abs(brute.final_q_m[0] - q).max() <= 1e-6 * np.abs(q).max()
    assert np.abs(brute.final_qd_m_s[0] - qd).max() <= 1e-6 * np.abs(qd).max()


def test_monodromy_equals_finite_differences_of_the_reference_period_map(mixed_shot):
    """The kernel's monodromy (variational equations of (8.11) through the RK4 stages) is the derivative
    of the numpy reference's discrete period map (herringbone.integrate.reference's RK4 steps and its
    right-hand side of (8.11)): forward differences over every reduced coordinate agree to 1e-7 of the
    largest entry, and so do the Floquet multipliers; the reference map fixes the orbit to 1e-12."""
    b, u = mixed_shot.batch, mixed_shot.u[0]
    mdl = b.models[0]
    S = int(b.S[0])
    h = b.runs[0].step_s(mdl.T_m) * mdl.omega_ref
    sc = _Scaled(mdl)
    L, w, n = sc.L, sc.w, sc.n

    def rhs(base, Z, stiffness_base=None):
        # the reference's rhs_at_phase for a stack of states (rows), from the same model methods
        q, qd = Z[:, :n] * L, Z[:, n:] * L * w
        _, _, Fd, Fc = mdl.flank_forces_at_phase(q, qd, base, stiffness_base)
        acc = (mdl.f_ext - qd @ mdl.C_t.T - q @ mdl.K_t.T - Fd @ mdl.G - Fc @ mdl.G_coast) / mdl.mass
        return np.concatenate([Z[:, n:], acc / (L * w * w)], axis=1)

    z0 = b.to_full(u, 0)
    assert np.abs(rhs(0.3, z0[None])[0] - sc.rhs_at_phase(0.3, z0)).max() <= 1e-12 * np.abs(z0).max()
    eps = 1e-7 * (1.0 + np.abs(u).max())
    U = np.vstack([u[None], u[None] + eps * np.eye(b.nr)])
    Z = b.to_full(U, np.zeros(len(U), dtype=int))
    for k in range(S):
        Z = _rk4_step(rhs, k, S, Z, h)
    UE = b.to_reduced(Z, np.zeros(len(U), dtype=int))
    assert np.abs(UE[0] - u).max() <= 1e-12 * (1.0 + np.abs(u).max())
    J = ((UE[1:] - UE[0]) / eps).T
    M = mixed_shot.monodromy[0]
    assert np.abs(J - M).max() <= 1e-7 * np.abs(M).max()
    mu, mf = mixed_shot.floquet.multipliers[0], np.linalg.eigvals(J)
    assert max(np.abs(mf - x).min() for x in mu) <= 1e-7
    assert max(np.abs(mu - x).min() for x in mf) <= 1e-7


def test_lti_multipliers_are_exp_lambda_t_with_every_rigid_mode_removed():
    """The translational pair with constant stiffness, no backlash and both bodies axially free (linear,
    time-invariant, TE-forced; two rigid-body modes, the rotation and the axial shift): the shooting
    multipliers equal exp(lambda T_m) of the reduced mean-stiffness state matrix to 1e-8 (fine steps),
    there are 2 (n - 2) of them, none near +1, and the orbit carries no content along either rigid mode."""
    gs = _pair_two_rigid_modes().replace(waveform="constant", backlash_um=0.0)
    batch = ShootingBatch([gs], RunSettings(steps_per_period=3000))
    model = batch.models[0]
    assert model.rigid_mode_names == ("rotation", "axial")
    res = shoot(batch, 1, warmup_periods=0)
    assert res.converged[0] and res.iterations[0] <= 2          # a linear map: one Newton step
    mu = res.floquet.multipliers[0]
    ref = linear_multipliers(model)
    assert mu.size == ref.size == 2 * (model.n_coords - 2) == 2 * model.n_dof
    err = max(max(np.abs(ref - x).min() for x in mu), max(np.abs(mu - x).min() for x in ref))
    assert err < 1e-8, err
    assert res.floquet.trivial_gap[0] > 1e-3 and res.floquet.stable[0]
    q, qd = res.physical_state(0)
    R = model.rigid_modes
    assert np.abs(R.T @ (model.M @ q)).max() <= 1e-12 * np.abs(model.M @ q).max()
    assert np.abs(R.T @ (model.M @ qd)).max() <= 1e-12 * np.abs(model.M @ qd).max()


def test_mixed_batch_gives_every_variant_its_lone_orbit(paper_tr, mixed_shot):
    """In a batch mixing inertias, masses, bearing stiffnesses and helix angle, every variant's orbit
    (section state), multipliers, peak Kv and translational columns equal those of the variant shot
    alone to 1e-10, and none has a multiplier within 1e-6 of +1 (each reduced with its own basis)."""
    gss = _mixed(paper_tr)
    assert mixed_shot.converged.all(), mixed_shot.status_detail
    rows = mixed_shot.rows()
    for v, gs in enumerate(gss):
        lone = shoot([gs], 1, warmup_periods=20)
        assert lone.converged[0]
        scale = 1.0 + np.abs(lone.u[0]).max()
        assert np.abs(mixed_shot.u[v] - lone.u[0]).max() <= 1e-10 * scale, v
        assert np.abs(mixed_shot.floquet.multipliers[v] - lone.floquet.multipliers[0]).max() <= 1e-10, v
        assert mixed_shot.floquet.trivial_gap[v] > 1e-6
        lr = lone.rows()[0]
        for k in [k for k in lr if k.startswith(("kv_max", "k_gamma_dyn_", "bearing_force_max_n_"))]:
            assert abs(rows[v][k] - lr[k]) <= 1e-10 * abs(lr[k]), (v, k)
    assert len({round(r["k_gamma_dyn_sp"], 6) for r in rows}) == 3      # the variants really differ


def test_continuation_in_speed_mixed_branches_equal_lone_and_shooting(paper_tr):
    """Continuation along speed of three translational branches in one lock-step batch (the mixed
    variants): every branch has the points (speeds, section states, multipliers) of the branch continued
    alone to 1e-10, each point is the orbit shooting finds at its speed (to 1e-8), and the points carry
    the translational columns (k_gamma_dyn, bearing forces)."""
    gss = _mixed(paper_tr)
    opts = ContinuationOptions(step_rpm=100.0, speed_min_rpm=8900.0, speed_max_rpm=9300.0, max_points=3,
                               warmup_periods=20, locate=False)
    mixed = continue_branches(gss, opts)
    for b, gs in enumerate(gss):
        lone = continue_branches([gs], opts)
        pm, pl = mixed.branch(b), lone.branch(0)
        assert len(pm) == len(pl) == 3, (b, len(pm), len(pl))
        for a, c in zip(pm, pl):
            assert abs(a.speed_rpm - c.speed_rpm) <= 1e-10 * c.speed_rpm
            assert np.abs(a.u - c.u).max() <= 1e-10 * (1.0 + np.abs(c.u).max())
            assert np.abs(a.multipliers - c.multipliers).max() <= 1e-10
    assert all(p.speed_rpm > 9000.0 for p in mixed.points if p.index > 0)
    tb = mixed.table()
    assert {"k_gamma_dyn_sp", "k_gamma_dyn_rp", "bearing_force_max_n_p1", "floquet_max_abs"} <= set(tb.columns)
    # the last point of branch 1, shot on its own at its speed (same steps per period)
    p = mixed.branch(1)[-1]
    batch = ShootingBatch([gss[1].replace(speed_rpm=p.speed_rpm)],
                          dataclasses.replace(RunSettings(), steps_per_period=int(ShootingBatch([gss[1]]).S[0])))
    res = shoot(batch, 1, u0=p.u[None])
    assert res.converged[0]
    assert np.abs(res.u[0] - p.u).max() <= 1e-8 * (1.0 + np.abs(p.u).max())


def test_study_orbit_chunks_run_translational_variants(paper_tr):
    """The study adapter (herringbone.study.orbit_chunks) solves translational variants with both orbit
    methods: shooting gives every variant a converged orbit with k_gamma_dyn and bearing force columns
    and 2 (n - r) multipliers; continuation over the same speeds gives each its orbit, equal to the
    shooting one to 1e-6 in k_gamma_dyn_sp."""
    from herringbone.study.orbit_chunks import run_orbit_chunk

    speeds = [8800.0, 8900.0, 9000.0]
    gss = [paper_tr.replace(speed_rpm=s) for s in speeds]
    cols = [{"speed_rpm": s} for s in speeds]
    nr = ShootingBatch([gss[0]]).nr
    out = {}
    for method in ("shooting", "continuation"):
        study = SimpleNamespace(solver=SimpleNamespace(method=method, period_q=1, transient_periods=20,
                                                       continuation_step_rpm=100.0, orbit_tol=1e-10),
                                sweep=SimpleNamespace(factor="speed_rpm"))
        st = RunSettings(steps_per_period=int(ShootingBatch([gss[0]]).S[0]))
        ch = run_orbit_chunk(study, [0, 1, 2], gss, cols, [st] * 3)
        f = ch.frame
        assert f["orbit_converged"].all() and (f["status"] == "ok").all(), f["status_detail"].tolist()
        assert {"k_gamma_dyn_sp", "bearing_force_max_n_carrier", "sun_orbit_um", "floquet_max_abs"} <= set(f.columns)
        assert np.isfinite(ch.arrays["floquet_re"]).sum(axis=1).tolist() == [nr] * 3
        out[method] = f.sort_values("speed_rpm")["k_gamma_dyn_sp"].to_numpy()
    assert np.abs(out["shooting"] - out["continuation"]).max() <= 1e-6 * out["shooting"].max()
