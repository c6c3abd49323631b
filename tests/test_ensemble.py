"""The Taichi ensemble integrator (issue 3) against the physics it integrates and the reference oracle.

Each test states the physical or numerical fact it checks. Runs are kept short (tens of mesh periods)
where the fact does not need a settled response, so that the numpy reference stays at a few thousand
RK4 steps per variant.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from herringbone.integrate.ensemble import convergence_check, run_batch
from herringbone.integrate.kernels.rk4 import get_kernel
from herringbone.integrate.reference import simulate_reference
from herringbone.integrate.simulate import simulate
from herringbone.model.assembly import Model, assemble
from herringbone.model.geometry import beta0_deg
from herringbone.model.modes import modal_analysis
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings

pytestmark = pytest.mark.slow

SHORT = RunSettings(transient_periods=40, record_periods=12, steps_per_period=64)


class GridTimedModel(Model):
    """The reference model with its mesh clock snapped to the exact RK4 stage grid k T_m / (2 S).

    The reference computes a stage time as t = (k h + c h) / omega_0, which lands a rounding error
    away from the period start; where a spur mesh's stiffness jumps exactly there, it then takes the
    jump from either side at random. The kernel evaluates u = (r + c) / S - gamma exactly (always from
    the right). Snapping makes the oracle evaluate the same instants, so the comparison tests the
    integrator and not the rounding of the clock. Away from a jump, snapping changes u by < 1e-15.
    """

    grid = 128

    def mesh_phase(self, t):
        x = np.asarray(t, dtype=float) / self.T_m * self.grid
        r = np.round(x)
        x = np.where(np.abs(x - r) < 1e-6, r, x)
        return (x / self.grid)[..., None] - self.delays


def grid_timed(model: Model, steps_per_period: int) -> Model:
    snapped = GridTimedModel(**{f.name: getattr(model, f.name) for f in dataclasses.fields(model)})
    snapped.__dict__["grid"] = 2 * steps_per_period
    return snapped


@pytest.fixture(scope="module")
def paper():
    return load_gearset("paper2016")


@pytest.fixture(scope="module")
def coverage(paper):
    """Variants covering TW and SW, the three helix cases, spur, zero and large backlash, contact loss,
    back-side contact, and the double-helical pair topology in the same batch."""
    b0 = beta0_deg(paper, "sp")
    pair = load_gearset("pair_helical", {"backlash_um": 10.0, "te_amplitude_um": 5.0})
    variants = {
        "tw_case1": paper,
        "sw": paper.replace(waveform="sinusoid"),
        "case2": paper.replace(helix_angle_deg=b0),
        "case3": paper.replace(helix_angle_deg=60.0),
        "spur": paper.replace(helix_angle_deg=0.0),
        "spur_loss": paper.replace(helix_angle_deg=0.0, torque_nm=150.0, speed_rpm=11000.0),
        "backlash0": paper.replace(backlash_um=0.0),
        "backlash_large": paper.replace(backlash_um=200.0, te_amplitude_um=20.0, speed_rpm=11600.0),
        "contact_loss": paper.replace(torque_nm=150.0, speed_rpm=11600.0),
        "back_side": paper.replace(torque_nm=100.0, te_amplitude_um=15.0, speed_rpm=11600.0),
        "pair_impacts": pair,
    }
    res = run_batch(list(variants.values()), SHORT)
    return variants, res


def test_coverage_set_spans_cases_and_regimes(coverage):
    """The agreement set really contains helix cases 1, 2 and 3, a spur set, and all three contact
    regimes (no_impact, single_sided, double_sided) as the kernel classifies them."""
    variants, res = coverage
    rows = dict(zip(variants, res.rows()))
    cases = {assemble(gs).geometry.meshes["sp"].case for k, gs in variants.items() if k != "pair_impacts"}
    assert cases == {1, 2, 3}
    assert variants["spur"].helix_angle_deg == 0.0
    assert {r["regime"] for r in rows.values()} == {"no_impact", "single_sided", "double_sided"}
    assert rows["back_side"]["regime"] == "double_sided" and rows["contact_loss"]["regime"] == "single_sided"


def test_peak_kv_matches_reference_rk4_at_equal_steps(coverage):
    """Same equations, same RK4 steps: every mesh's peak Kv agrees with the numpy oracle to 1e-6
    relative, and the other reductions (min, mean, rms, back-side peak, peak-to-peak deflection,
    contact fractions, harmonics, Poincare points, regime) agree too. (The period is not compared: after a
    40-period transient some variants sit at the 1e-6 threshold of the periodicity test itself.)"""
    variants, res = coverage
    for v, (name, gs) in enumerate(variants.items()):
        model = assemble(gs)
        ref = simulate_reference(grid_timed(model, 64), SHORT)
        m = model.n_meshes
        a, b = res.per_mesh["kv_max"][v, :m], ref.per_mesh["kv_max"]
        assert np.max(np.abs(a - b) / np.abs(b)) < 1e-6, name
        for key in ("kv_min", "kv_mean", "kv_rms", "kv_back_max", "sep_frac", "back_frac"):
            np.testing.assert_allclose(res.per_mesh[key][v, :m], ref.per_mesh[key], rtol=1e-6, atol=1e-6,
                                       err_msg=f"{name} {key}")
        np.testing.assert_allclose(res.per_mesh["dpp_um"][v, :m], ref.per_mesh["dpp_um"], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(res.harmonics_um[v, :m], ref.harmonics_um, rtol=1e-6, atol=1e-6)
        scale = np.abs(ref.poincare_defl_um).max()
        np.testing.assert_allclose(res.poincare_defl_um[v, :12, :m], ref.poincare_defl_um, atol=1e-6 * scale)
        assert res.rows()[v]["regime"] == ref.row["regime"], name


def test_peak_kv_matches_dop853_at_default_steps(paper):
    """With the default steps per period (from the highest natural frequency), fixed-step RK4 is
    within 0.5 % of scipy's DOP853 at rtol 1e-10 in peak Kv: the default step is converged. Checked
    on the TW set, the SW set and a set losing contact near resonance."""
    st = RunSettings(transient_periods=30, record_periods=12)
    variants = [paper, paper.replace(waveform="sinusoid"), paper.replace(torque_nm=300.0, speed_rpm=11600.0)]
    res = run_batch(variants, st)
    for v, gs in enumerate(variants):
        ref = simulate_reference(gs, st, method="dop853", rtol=1e-10, atol=1e-12)
        m = res.models[v].n_meshes
        rel = np.abs(res.per_mesh["kv_max"][v, :m] - ref.per_mesh["kv_max"]) / ref.per_mesh["kv_max"]
        assert rel.max() < 5e-3, (v, rel.max())


def test_constant_stiffness_settles_to_kv_one(paper):
    """Constant mesh stiffness, no TE, load high enough to keep contact: started from rest (every
    mesh in the gap), the damped set settles to its static state, where every half-mesh carries
    F_0, so Kv = 1 at every instant of the record window (max and min within 1e-6)."""
    gs = paper.replace(waveform="constant")
    for g in (gs, load_gearset("pair_helical", {"waveform": "constant", "backlash_um": 5.0})):
        res = run_batch([g], RunSettings(initial_state="zero", record_periods=12, steps_per_period=64))
        assert res.status[0] == "ok"
        assert res.rows()[0]["regime"] == "no_impact"
        np.testing.assert_allclose(res.per_mesh["kv_max"][0], 1.0, atol=1e-6)
        np.testing.assert_allclose(res.per_mesh["kv_min"][0], 1.0, atol=1e-6)


def test_mean_kv_is_one_in_periodic_steady_state(paper):
    """In a bounded periodic steady state the time mean of the summed mesh forces of each kind equals
    the static load, so kv_mean per kind is 1 within 1e-3 (TW, SW, a staggered apex, and the pair)."""
    variants = [paper, paper.replace(waveform="sinusoid"), paper.replace(stagger=0.5, speed_rpm=9000.0),
                load_gearset("pair_helical")]
    res = run_batch(variants, RunSettings(record_periods=12))
    for v, row in enumerate(res.rows()):
        assert row["period"] > 0, v
        for kind in res.models[v].kinds:
            key = f"kv_mean_{kind}" if kind else "kv_mean"
            assert abs(row[key] - 1.0) < 1e-3, (v, key, row[key])


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return np.array_equal(a, b, equal_nan=True)


def test_diverging_and_nan_variants_are_flagged_and_isolated(paper):
    """A variant with negative mesh damping (an energy source: its response grows without bound) and one
    started from a NaN state are flagged 'diverged' with the time it happened, one with a NaN parameter
    is refused as 'failed'; the variants around them give bit-identical results to a run without them."""
    good = [assemble(paper), assemble(paper.replace(speed_rpm=8000.0, waveform="sinusoid"))]
    unstable = dataclasses.replace(good[0], c_mesh=-20.0 * good[0].c_mesh)
    nan_te = dataclasses.replace(good[1], te_amplitude_m=float("nan"))
    nan_start = (np.full(good[0].n_coords, np.nan), np.zeros(good[0].n_coords))
    st = RunSettings(transient_periods=60, record_periods=12, steps_per_period=64)
    with_bad = run_batch([good[0], unstable, nan_te, good[0], good[1]], st,
                         initial_states=[None, None, None, nan_start, None])
    clean = run_batch(good, st)
    assert list(with_bad.status) == ["ok", "diverged", "failed", "diverged", "ok"]
    assert 0.0 < with_bad.diverged_at_s[1] <= (60 + 12) * good[0].T_m
    assert with_bad.diverged_at_s[3] <= good[0].T_m * 1.0000001          # caught in the first period
    assert "diverged at t =" in with_bad.rows()[1]["status_detail"]
    assert "te_a" in with_bad.rows()[2]["status_detail"]
    assert np.isnan(with_bad.per_mesh["kv_max"][1]).all() and np.isnan(with_bad.per_mesh["kv_max"][2]).all()
    for i, j in ((0, 0), (4, 1)):
        for k in with_bad.per_mesh:
            assert _same(with_bad.per_mesh[k][i], clean.per_mesh[k][j]), k
        assert _same(with_bad.harmonics_um[i], clean.harmonics_um[j])
        assert _same(with_bad.poincare_defl_um[i], clean.poincare_defl_um[j])
        assert _same(with_bad.final_q_m[i], clean.final_q_m[j])


def test_results_do_not_depend_on_batch_size_or_chunking(paper):
    """Each variant is integrated by one thread from its own parameters: one batch, chunks of one
    variant (a tiny memory budget), and a reversed order give bit-identical results, and the kernel
    is compiled once for all batch sizes."""
    variants = [paper.replace(speed_rpm=s, backlash_um=b) for s, b in ((5000.0, 0.0), (9000.0, 10.0),
                                                                       (11600.0, 20.0), (7000.0, 5.0))]
    st = RunSettings(transient_periods=20, record_periods=12, steps_per_period=64)
    whole = run_batch(variants, st)
    misses = get_kernel.cache_info().misses
    chunked = run_batch(variants, dataclasses.replace(st, memory_budget_mb=1e-6))
    reverse = run_batch(variants[::-1], st)
    assert get_kernel.cache_info().misses == misses
    for k in whole.per_mesh:
        assert _same(whole.per_mesh[k], chunked.per_mesh[k])
        assert _same(whole.per_mesh[k], reverse.per_mesh[k][::-1])
    assert _same(whole.harmonics_um, chunked.harmonics_um)
    assert _same(whole.poincare_rate_mm_s, reverse.poincare_rate_mm_s[::-1])
    assert _same(whole.final_qd_m_s, chunked.final_qd_m_s)


def test_lanes_with_different_step_counts_do_not_touch_each_other(paper):
    """Variants are integrated four to a thread in SIMD lanes, each with its own steps per period,
    transient and record window (the pack's time loop runs to the longest). A batch mixing steps per
    period (64, 72, 80) and transients fills packs whose lanes share one clock, one S with different
    windows, and different S with a padding lane; every variant's results are bit-identical to those
    of a batch of its own, so neither its lane, its pack-mates nor padding touch it. The kernel's
    work memory sits in its worker slots: the memory per variant does not grow with the steps."""
    from herringbone.integrate.ensemble import bytes_per_variant, kernel_shape_of, lane_packs, slot_bytes
    from herringbone.integrate.kernels.rk4 import LANES, N_PINT, PI_STEPS, PI_TRANSIENT

    speeds = (5000.0, 6000.0, 7000.0, 8000.0, 9000.0, 10000.0, 11000.0)
    variants = [paper.replace(speed_rpm=s, backlash_um=5.0 * (i % 3)) for i, s in enumerate(speeds)]
    steps = [64, 72, 64, 80, 64, 72, 64]
    settings = [RunSettings(transient_periods=t, record_periods=12) for t in (10, 10, 10, 10, 12, 10, 10)]
    settings = [dataclasses.replace(st, steps_per_period=s) for st, s in zip(settings, steps)]
    mixed = run_batch(variants, settings)
    for v in range(len(variants)):
        alone = run_batch([variants[v]], settings[v])
        for k in mixed.per_mesh:
            assert _same(mixed.per_mesh[k][v], alone.per_mesh[k][0]), (v, k)
        assert _same(mixed.harmonics_um[v], alone.harmonics_um[0])
        assert _same(mixed.poincare_rate_mm_s[v], alone.poincare_rate_mm_s[0])
        assert _same(mixed.final_q_m[v], alone.final_q_m[0])

    pint = np.zeros((len(steps), N_PINT), dtype=np.int32)
    pint[:, PI_STEPS] = steps
    pint[:, PI_TRANSIENT] = [s.transient_periods for s in settings]
    packs = lane_packs(pint)
    assert packs.shape == (2, LANES)
    assert sorted(int(r) for r in packs.ravel() if r >= 0) == list(range(len(steps)))
    mixes = {tuple(sorted({(steps[r], settings[r].transient_periods) for r in p if r >= 0})) for p in packs}
    assert ((64, 10), (64, 12)) in mixes and ((72, 10), (80, 10)) in mixes
    shape = kernel_shape_of(mixed.models[0], n_terms=4, harmonics=8, subharmonics=4, precision="f64",
                            lyapunov=False)
    assert slot_bytes(shape, 256) > 3 * slot_bytes(shape, 64)
    assert bytes_per_variant(shape, 48) < 20_000        # ~18 kB: parameters, state, harmonics, 48 sections


def test_lyapunov_exponent_of_linear_set_is_slowest_modal_decay(paper):
    """With constant stiffness and no contact loss the set is linear and time-invariant, so the largest
    Lyapunov exponent is the real part of its least-damped eigenvalue, -min(zeta_j omega_j); the
    tangent integration finds it within 5 %. A TW set in periodic steady state has a negative exponent
    and is classified periodic."""
    lin = paper.replace(waveform="constant")
    res = run_batch([lin, paper], RunSettings(record_periods=48, steps_per_period=64, lyapunov=True))
    modes = modal_analysis(res.models[0])
    slowest = min(m.damping_ratio * 2.0 * math.pi * m.frequency_hz for m in modes)
    assert res.lyapunov_1_s[0] == pytest.approx(-slowest, rel=0.05)
    assert res.lyapunov_1_s[1] < 0.0
    assert res.dynamics()[1] == "periodic"
    assert "lyapunov_1_s" in res.rows()[1]


def test_f32_agrees_with_f64(paper):
    """Single precision (with the rigid-mode projection every mesh period) reproduces the f64 peak Kv
    to 1e-4 relative on a settled TW response."""
    st = RunSettings(transient_periods=100, record_periods=12, steps_per_period=64)
    r64 = run_batch([paper], st)
    r32 = run_batch([paper], dataclasses.replace(st, precision="f32"))
    np.testing.assert_allclose(r32.per_mesh["kv_max"][0], r64.per_mesh["kv_max"][0], rtol=1e-4)
    np.testing.assert_allclose(r32.per_mesh["kv_mean"][0], r64.per_mesh["kv_mean"][0], rtol=1e-4)


def test_time_series_and_previous_state(paper):
    """The decimated series of a chosen row (every step kept) bounds the on-the-fly peak Kv from below:
    the peak also takes the interpolated points between the samples (docs/model.md (5.22)), so it is
    the largest sample or a little above it; and a run continued from a neighbour's end state
    (initial_state: previous) equals the longer run."""
    st = RunSettings(transient_periods=20, record_periods=12, steps_per_period=64)
    a = run_batch([paper, paper.replace(speed_rpm=7000.0)], st, time_series_rows=[1])
    ser = a.series[1]
    assert 0 not in a.series and ser["kv"].shape == (12 * 64, 12)
    assert np.all(a.per_mesh["kv_max"][1] >= ser["kv"].max(axis=0))
    np.testing.assert_allclose(a.per_mesh["kv_max"][1], ser["kv"].max(axis=0), rtol=5e-4)
    np.testing.assert_allclose(ser["force_n"], ser["kv"] * a.models[1].F0)
    cont = run_batch([paper], RunSettings(initial_state="previous", transient_periods=0, record_periods=12,
                                          steps_per_period=64), initial_states=[a.final_state(0)])
    longer = run_batch([paper], RunSettings(transient_periods=32, record_periods=12, steps_per_period=64))
    np.testing.assert_allclose(cont.per_mesh["kv_max"][0], longer.per_mesh["kv_max"][0], rtol=1e-9)


def test_convergence_check_halving_the_step(paper):
    """Halving the default step changes the peak Kv of the paper's set by far less than 0.5 %."""
    table = convergence_check([paper], RunSettings(transient_periods=30, record_periods=12))
    assert table.loc[0, "steps_refined"] == 2 * table.loc[0, "steps_per_period"]
    assert table.loc[0, "rel_change"] < 1e-3


def test_simulate_returns_model_section7_table(paper):
    """simulate() on a table of parameter columns returns one row per variant with the docs/model.md section 7
    columns: parameters, derived geometry, per-mesh and per-kind metrics, period, regime, dynamics,
    status; an impossible gear set is a 'failed' row with its reason, not an exception."""
    base = paper.to_dict()
    table = {k: [base[k]] * 3 for k in base}
    table["speed_rpm"] = [6000.0, 9000.0, 6000.0]
    table["z_ring"] = [109, 109, 110]                      # not concentric: fails
    table["transient_periods"] = [20, 20, 20]
    table["record_periods"] = [12, 12, 12]
    table["steps_per_period"] = [64, 64, 64]
    df = simulate(table, outputs=["harmonics"])
    assert list(df["status"]) == ["ok", "ok", "failed"]
    assert "z_ring" in df.loc[2, "status_detail"]
    for col in ("kv_max_sp1L", "kv_max_rp3R", "kv_max_sp", "kv_peak_mean_rp", "dpp_um_sp", "eps_alpha_sp",
                "case_sp", "beta0_deg_sp", "beta0_paper_deg_rp", "sw_phase_deg_sp", "mesh_frequency_hz",
                "period", "regime", "dynamics", "speed_rpm", "harm_um_sp1L_l1q1", "status_detail"):
        assert col in df.columns, col
    assert df.loc[0, "kv_max_sp"] == pytest.approx(df.loc[0, [f"kv_max_sp{i}{s}" for i in (1, 2, 3)
                                                              for s in "LR"]].max())
    same = simulate([paper], solver={"settings": {"transient_periods": 20, "record_periods": 12,
                                                   "steps_per_period": 64}})
    assert same.loc[0, "kv_max_sp"] == df.loc[0, "kv_max_sp"]


def test_reused_work_arrays_do_not_carry_over_between_batches(paper):
    """The driver keeps the kernel's work arrays (stiffness table, folded Fourier sums) for the next
    batch: a batch run after another one with other variants (stale table rows and folded sums in the
    arrays) is bit-identical to the same batch run with fresh arrays."""
    from herringbone.integrate.ensemble import release_scratch

    variants = [paper.replace(speed_rpm=s, backlash_um=b) for s, b in ((5000.0, 0.0), (9000.0, 10.0))]
    st = RunSettings(transient_periods=10, record_periods=12, steps_per_period=64)
    release_scratch()
    fresh = run_batch(variants, st)
    other = [paper.replace(speed_rpm=s, backlash_um=15.0) for s in (6000.0, 7000.0, 11000.0)]
    run_batch(other, st)
    again = run_batch(variants, st)
    for k in fresh.per_mesh:
        assert _same(fresh.per_mesh[k], again.per_mesh[k])
    assert _same(fresh.harmonics_um, again.harmonics_um)
    assert _same(fresh.poincare_defl_um, again.poincare_defl_um)


# ---------------------------------------------------------------------------------------- shared preparation
def _assert_batches_identical(a, b):
    for f in ("poincare_defl_um", "poincare_rate_mm_s", "harmonics_um", "final_q_m", "final_qd_m_s",
              "diverged_at_s", "period", "lyapunov_1_s"):
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f
    for k in a.per_mesh:
        assert np.array_equal(a.per_mesh[k], b.per_mesh[k], equal_nan=True), k
    assert list(a.status) == list(b.status) and a.status_detail == b.status_detail
    assert a.runs == b.runs
    assert set(a.series) == set(b.series)
    for r in a.series:
        for k in a.series[r]:
            assert np.array_equal(a.series[r][k], b.series[r][k]), (r, k)
    for ra, rb in zip(a.rows(), b.rows()):
        assert list(ra) == list(rb)
        for k in ra:
            assert type(ra[k]) is type(rb[k]), k
            assert ra[k] == rb[k] or (ra[k] != ra[k] and rb[k] != rb[k]), (k, ra[k], rb[k])


def test_shared_preparation_is_bit_identical_to_per_variant_preparation(paper):
    """Modes, run settings, static states and structural kernel parameters computed once per distinct
    structure give the numbers every variant computes on its own, bit for bit: a mixed batch (a speed x
    backlash grid of two torques and two helix angles, a variant with its own sun inertia, the spur and
    helical pairs, static and zero starts, a neighbour's state, time series rows) run with and without
    sharing returns identical arrays and rows."""
    sets = []
    for torque in (500.0, 800.0):
        for helix in (16.0, 20.0):
            sets += [paper.replace(speed_rpm=s, backlash_um=b, torque_nm=torque, helix_angle_deg=helix)
                     for s in (5000.0, 9000.0) for b in (0.0, 10.0)]
    sets.append(paper.replace(inertia_sun_kgm2=0.02, te_amplitude_um=3.0))
    sets += [load_gearset("pair_spur", {"speed_rpm": s}) for s in (3000.0, 5000.0)]
    sets.append(load_gearset("pair_helical", {"backlash_um": 10.0, "te_amplitude_um": 5.0}))
    base = RunSettings(transient_periods=20, record_periods=12)
    settings = [base if v % 3 else RunSettings(transient_periods=20, record_periods=8, initial_state="zero")
                for v in range(len(sets))]
    first = run_batch(sets[:2], base)
    previous = [None] * len(sets)
    previous[1] = first.final_state(0)
    kw = dict(initial_states=previous, time_series_rows=[2, len(sets) - 1], decimate=2)
    shared = run_batch(sets, settings, **kw)
    alone = run_batch(sets, settings, share_preparation=False, **kw)
    assert len({r.steps_per_period for r in shared.runs}) > 2        # several structures and speeds
    assert all(s == "ok" for s in shared.status)
    _assert_batches_identical(shared, alone)


def test_models_shared_over_speed_and_backlash_equal_a_fresh_assembly(paper):
    """A model derived from an assembled one for another speed and backlash (ModelCache) has every field
    of the model assembled from scratch, bit for bit (speed enters only omega_m, backlash only b and
    the length scale)."""
    from herringbone.integrate.preparation import ModelCache

    cache = ModelCache()
    sets = [paper.replace(speed_rpm=s, backlash_um=b) for s in (4000.0, 7000.0) for b in (0.0, 12.5)]
    sets.append(load_gearset("pair_helical", {"backlash_um": 3.0}))
    sets.append(load_gearset("pair_helical", {"backlash_um": 0.0, "speed_rpm": 2500.0}))
    derived = [cache(gs) for gs in sets]
    assert derived[1].G is derived[0].G                             # shared, not re-assembled
    for gs, mdl in zip(sets, derived):
        fresh = assemble(gs)
        assert type(mdl) is type(fresh)
        for f in dataclasses.fields(fresh):
            x, y = getattr(mdl, f.name), getattr(fresh, f.name)
            if isinstance(x, np.ndarray):
                assert x.dtype == y.dtype and np.array_equal(x, y), f.name
            else:
                assert x == y, f.name
        assert np.array_equal(mdl.basis, fresh.basis) and np.array_equal(mdl.projector, fresh.projector)


def test_geometry_reads_only_the_geometry_key_fields(paper):
    """The geometry cache is keyed on GEOMETRY_FIELDS: check_gearset (geometry and physics checks)
    reads no other gear-set field, for a planetary set and a pair."""
    from herringbone.integrate.preparation import GEOMETRY_FIELDS
    from herringbone.model.geometry import check_gearset
    from herringbone.parameters.gearset import GearSet

    class Recording:
        def __init__(self, gs):
            object.__setattr__(self, "_gs", gs)
            object.__setattr__(self, "read", set())

        def __getattr__(self, name):
            if name in GearSet.__dataclass_fields__:
                self.read.add(name)
            return getattr(self._gs, name)

    for gs in (paper, load_gearset("pair_helical")):
        rec = Recording(gs)
        check_gearset(rec)
        assert rec.read and rec.read <= set(GEOMETRY_FIELDS) | {"is_planetary"}, rec.read - set(GEOMETRY_FIELDS)


def test_simulate_of_a_batch_equals_simulate_of_each_row_alone(paper):
    """simulate() shares parsing, assembly and preparation across the rows of a table; each row's
    result row is still identical, bit for bit, to simulating that row alone (columns, values, types)."""
    import pandas as pd

    base = paper.to_dict()
    rows = [dict(base, speed_rpm=s, backlash_um=b) for s in (5000.0, 8000.0) for b in (0.0, 8.0)]
    rows.append(dict(base, helix_angle_deg=18.0, speed_rpm=6000.0))
    rows.append(dict(base, z_ring=110))                               # not concentric: a failed row
    table = pd.DataFrame(rows)
    solver = {"settings": {"transient_periods": 20, "record_periods": 12, "steps_per_period": 64}}
    whole = simulate(table, solver, outputs=["harmonics"])
    assert list(whole["status"]) == ["ok"] * 5 + ["failed"]
    for i in range(len(rows)):
        alone = simulate(table.iloc[i:i + 1].reset_index(drop=True), solver, outputs=["harmonics"])
        got = whole.iloc[i:i + 1].reset_index(drop=True)[alone.columns]
        got["status_detail"] = got["status_detail"].str.replace(f"variant {i}:", "variant 0:")   # row number
        assert got.dropna(axis=1, how="all").columns.tolist() == alone.dropna(axis=1, how="all").columns.tolist()
        pd.testing.assert_frame_equal(got, alone, check_exact=True, check_dtype=False)


# ---------------------------------------------------------------------------------------- lanes per host
def test_lane_count_follows_the_host_vector_width(monkeypatch):
    """f64 lanes per pack: 8 on an AVX-512 host (one 512-bit register), 4 otherwise (one 256-bit AVX2
    register; 4 and 8 give identical results); HERRINGBONE_LANES overrides, and a value other than
    1, 2, 4, 8 is refused."""
    from herringbone.integrate.kernels.rk4 import LANES_ENV, host_lanes

    monkeypatch.delenv(LANES_ENV, raising=False)
    assert host_lanes({"sse2", "avx", "avx2", "fma", "avx512f"}) == 8
    assert host_lanes({"sse2", "avx", "avx2", "fma"}) == 4
    assert host_lanes({"sse2", "sse4_2"}) == 4
    monkeypatch.setenv(LANES_ENV, "8")
    assert host_lanes({"sse2"}) == 8
    monkeypatch.setenv(LANES_ENV, "3")
    with pytest.raises(ValueError, match=LANES_ENV):
        host_lanes()


LANE_PROBE = r"""
import hashlib
import numpy as np
from herringbone.integrate.ensemble import run_batch
from herringbone.integrate.kernels.rk4 import LANES
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings
pair = load_gearset("pair_helical")          # two half-meshes: a kernel that compiles in seconds at 8 lanes
sets = [pair.replace(speed_rpm=s, backlash_um=b) for s in (3000.0, 6000.0, 9000.0) for b in (0.0, 10.0, 20.0)]
sets += [pair.replace(speed_rpm=7000.0, helix_angle_deg=0.0)]
st = [RunSettings(transient_periods=10 + 5 * (v % 3), record_periods=12, steps_per_period=64 + 16 * (v % 2))
      for v in range(len(sets))]
res = run_batch(sets, st)
h = hashlib.sha256()
for a in (res.harmonics_um, res.poincare_defl_um, res.poincare_rate_mm_s, res.final_q_m, res.final_qd_m_s,
          *res.per_mesh.values()):
    h.update(np.ascontiguousarray(a).tobytes())
print(LANES, h.hexdigest())
"""


def test_results_do_not_depend_on_the_lane_count():
    """The lanes never mix: the same batch of double-helical pairs (mixed step counts, transients,
    backlash, a spur variant) run with 4
    and with 8 f64 lanes per pack (each in a fresh process, HERRINGBONE_LANES) gives bit-identical
    results, so the lane count a host picks does not change any number."""
    import os
    import subprocess
    import sys

    digests = {}
    for lanes in (4, 8):
        env = dict(os.environ, HERRINGBONE_LANES=str(lanes))
        out = subprocess.run([sys.executable, "-c", LANE_PROBE], env=env, capture_output=True, text=True,
                             check=True).stdout.split()
        assert int(out[-2]) == lanes
        digests[lanes] = out[-1]
    assert digests[4] == digests[8]
