"""Batched shooting and Floquet multipliers (herringbone.orbits.shooting, herringbone.integrate.kernels.shooting;
docs/model.md sections 3 and 5).

Each test states the fact it checks. Kept lean: short orbits, few variants, one compile per shape.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from herringbone.integrate.ensemble import run_batch
from herringbone.model.assembly import assemble
from herringbone.model.modes import modal_analysis
from herringbone.orbits.shooting import ShootingBatch, linear_multipliers, shoot
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def light(paper):
    """The paper's set at 400 N m: separation and hysteresis near the resonance (studies/hysteresis_sweep)."""
    return paper.replace(torque_nm=400.0)


def test_stable_orbits_match_long_brute_force_integration(light):
    """Stable period-1 orbits found by shooting have the peak Kv (every mesh) of a long brute-force run
    of the ensemble at equal steps, within 1e-6; shooting converges from the static start, and no
    multiplier of these hyperbolic orbits is within 1e-6 of +1 (the rigid mode really is removed)."""
    gss = [light.replace(speed_rpm=s) for s in (9000.0, 10000.0, 12500.0)]
    res = shoot(gss, 1, warmup_periods=20)
    assert res.converged.all(), res.status_detail
    assert res.floquet.stable.all()
    assert (res.floquet.trivial_gap > 1e-6).all()           # no multiplier at +1: the rigid mode is gone
    brute = run_batch(gss, [RunSettings(transient_periods=1500, record_periods=12, steps_per_period=int(s))
                            for s in res.batch.S])
    assert (brute.status == "ok").all() and (brute.period == 1).all()
    m = res.kv_max.shape[1]
    err = np.abs(brute.per_mesh["kv_max"][:, :m] - res.kv_max).max()
    assert err < 1e-6, err
    dpp = np.abs(brute.per_mesh["dpp_um"][:, :m] - res.dpp_um).max()
    assert dpp < 1e-4, dpp
    rows = res.rows()
    assert {"orbit_converged", "floquet_max_abs", "floquet_max_arg_deg", "stable", "kv_max_sp", "kv_max_rp",
            "orbit_amplitude_um"} <= set(rows[0])
    assert abs(rows[0]["kv_max_rp"] - brute.rows()[0]["kv_max_rp"]) < 1e-6


def test_period_two_orbit_matches_brute_force(light):
    """The period-2 response of the backlash set at 11 000 r/min (reached from 10 800 r/min, as the up
    sweep does) is a stable period-2 orbit: P^2 shooting matches its brute-force peak Kv within 1e-6
    and it is not a period-1 orbit."""
    s0 = run_batch([light.replace(speed_rpm=10800.0)], RunSettings(transient_periods=300, record_periods=12))
    gs = light.replace(speed_rpm=11000.0)
    batch = ShootingBatch([gs])
    st = RunSettings(transient_periods=1500, record_periods=12)
    brute = run_batch([gs], dataclasses.replace(st, steps_per_period=int(batch.S[0])),
                      initial_states=[s0.final_state(0)])
    assert brute.period[0] == 2
    res = shoot(batch, 2, initial_states=[brute.final_state(0)], warmup_periods=0)
    assert res.converged[0] and res.floquet.stable[0]
    err = np.abs(brute.per_mesh["kv_max"][0, :12] - res.kv_max[0]).max()
    assert err < 1e-6, err
    u1, _, _, _ = batch.integrate(res.u, 1, tangents=False)
    assert np.abs(u1 - res.u).max() > 1e-3 * (1.0 + np.abs(res.u).max())


def test_lti_multipliers_are_exp_lambda_t(paper):
    """Constant stiffness, no backlash (linear, time-invariant, TE-forced): the shooting multipliers equal
    exp(lambda T_m) of the reduced state matrix's eigenvalues to 1e-8 (fine steps), there are 2(n-1) of
    them and none is near +1: the rigid mode really is removed."""
    gs = paper.replace(waveform="constant", backlash_um=0.0, te_amplitude_um=2.0, speed_rpm=6000.0)
    model = assemble(gs)
    res = shoot([model], 1, settings=RunSettings(steps_per_period=4000), warmup_periods=0)
    assert res.converged[0] and res.iterations[0] <= 2        # a linear map: one Newton step
    mu = res.floquet.multipliers[0]
    ref = linear_multipliers(model)
    assert mu.size == ref.size == 2 * (model.n_coords - 1)
    err = max(np.abs(ref - x).min() for x in mu)
    err_back = max(np.abs(mu - x).min() for x in ref)
    assert max(err, err_back) < 1e-8, (err, err_back)
    assert res.floquet.trivial_gap[0] > 1e-6
    assert res.floquet.stable[0]


def _mathieu_region(zeta: float, r: float) -> tuple[float, float]:
    """First-order averaging for x'' + 2 zeta w x' + w^2 (1 + r cos W t) x = 0: the principal region is
    W / w = 2 (1 + sigma) with sigma^2 < (r/4)^2 - zeta^2."""
    half = math.sqrt((r / 4.0) ** 2 - zeta ** 2)
    return 2.0 * (1.0 - half), 2.0 * (1.0 + half)


def test_parametric_resonance_region_where_floquet_theory_puts_it():
    """A single spur mesh, no backlash, sinusoidal stiffness (r = 0.3) and light damping: the multipliers
    leave the unit circle (through -1: the principal parametric resonance) for mesh frequencies in a band
    around 2 f_n whose edges agree with Floquet theory (averaging) to 1.5 % of f_n, and brute-force
    integration grows without bound inside the band but settles outside."""
    r, zeta = 0.3, 0.01
    gs = load_gearset("pair_spur").replace(waveform="sinusoid", sinusoid_ratio=r, backlash_um=0.0,
                                           damping_ratio_mesh=zeta)
    model = assemble(gs)
    fn = modal_analysis(model)[0].frequency_hz
    assert abs(modal_analysis(model)[0].damping_ratio - zeta) < 1e-6
    ratios = np.round(np.arange(1.78, 2.2201, 0.01), 4)
    per_rpm = gs.z_pinion / 60.0
    gss = [gs.replace(speed_rpm=float(x * fn / per_rpm)) for x in ratios]
    res = shoot(gss, 1, warmup_periods=0)
    assert res.converged.all()
    unstable = ~res.floquet.stable
    inside = ratios[unstable]
    lo, hi = _mathieu_region(zeta, r)
    assert inside.size > 5 and np.all(np.diff(np.flatnonzero(unstable)) == 1)    # one band
    assert abs(inside.min() - lo) < 0.015 and abs(inside.max() - hi) < 0.015, (inside.min(), inside.max(), lo, hi)
    k = int(np.argmax(res.floquet.max_abs))
    assert abs(ratios[k] - 2.0) < 0.03
    assert abs(abs(res.floquet.max_arg_deg[k]) - 180.0) < 1e-6            # a real multiplier < -1
    brute = run_batch([gss[k], gss[0]], RunSettings(transient_periods=400, record_periods=12))
    assert brute.status[0] == "diverged" and brute.status[1] == "ok"


def test_newton_reports_failure_per_variant(light):
    """A variant whose Newton cannot converge in the iterations allowed is reported as not converged with
    a reason, without spoiling the other variants of the batch."""
    gss = [light.replace(speed_rpm=9000.0), light.replace(speed_rpm=10000.0)]
    batch = ShootingBatch(gss)
    u0 = batch.to_reduced(batch.z_static)
    u0[1] += 50.0                                  # far from any orbit
    res = shoot(batch, 1, u0=u0, max_iter=2)
    assert not res.converged[1] and res.status_detail[1]
    res_ok = shoot(batch, 1, warmup_periods=20)
    assert res_ok.converged.all()


def _mixed_variants(light):
    """Variants of one topology shape whose bases differ: other inertias, planet mass and helix angle
    (the rigid mode and the mass matrix, hence Phi, change with each)."""
    base = light.replace(speed_rpm=9000.0)
    return [base,
            base.replace(inertia_planet_kgm2=0.004, inertia_sun_kgm2=0.01, helix_angle_deg=35.0),
            base.replace(mass_planet_kg=2.0, helix_angle_deg=25.0, inertia_carrier_kgm2=0.03)]


def test_mixed_batch_gives_every_variant_its_lone_orbit(light):
    """In a batch that mixes inertias, planet mass and helix angle, every variant's orbit (section state,
    peak Kv) and multipliers equal those of the variant shot alone to 1e-10, and its orbit start carries
    no rigid momentum (phi^T M q' below 1e-12 of |M q'|): each variant is reduced with its own basis."""
    gss = _mixed_variants(light)
    mixed = shoot(gss, 1, warmup_periods=20)
    assert mixed.converged.all(), mixed.status_detail
    for v, gs in enumerate(gss):
        lone = shoot([gs], 1, warmup_periods=20)
        assert lone.converged[0]
        scale = 1.0 + np.abs(lone.u[0]).max()
        assert np.abs(mixed.u[v] - lone.u[0]).max() <= 1e-10 * scale, v
        assert np.abs(mixed.floquet.multipliers[v] - lone.floquet.multipliers[0]).max() <= 1e-10, v
        assert np.abs(mixed.kv_max[v] - lone.kv_max[0]).max() <= 1e-10, v
        mdl = mixed.batch.models[v]
        _, qd = mixed.physical_state(v)
        rigid = abs(mdl.rigid_mode @ (mdl.mass * qd)) / np.linalg.norm(mdl.rigid_mode)
        assert rigid <= 1e-12 * np.linalg.norm(mdl.mass * qd), (v, rigid)
