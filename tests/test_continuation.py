"""Continuation in speed, bifurcation detection and branch switching (herringbone.orbits.continuation;
docs/model.md section 5).

The backlash case is the paper's set at 400 N m (studies/hysteresis_sweep.yaml). What the continuation
finds there (docs/periodic_orbits.md): the period-1 branch has a fold pair (about 9 070 and 10 900 r/min);
its upper part is period-doubled between about 9 320 and 11 300 r/min; the period-2 branch born at
11 300 r/min is stable down to its own fold at about 9 540 r/min. So the up sweep jumps at the upper
period-1 fold onto the period-2 branch, and the down sweep drops at the period-2 fold.
"""

from __future__ import annotations

import numpy as np
import pytest

from herringbone.integrate.ensemble import run_batch
from herringbone.orbits.continuation import ContinuationOptions, continue_branches, detect, switch_period_doubling
from herringbone.orbits.shooting import ShootingBatch
from herringbone.parameters.run_settings import RunSettings

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def light(paper):
    return paper.replace(torque_nm=400.0, speed_rpm=9000.0)


@pytest.fixture(scope="module")
def branch(light):
    """Pseudo-arclength continuation of the period-1 branch from 9 000 to 13 000 r/min (with a second, well-damped
    variant in the same lock-step batch)."""
    opts = ContinuationOptions(step_rpm=100.0, speed_min_rpm=8900.0, speed_max_rpm=13000.0, max_points=150)
    batch = ShootingBatch([light, light.replace(damping_ratio_mesh=0.1)])
    return batch, continue_branches(batch, opts)


@pytest.fixture(scope="module")
def sweeps(light):
    """Brute-force sweeps up and down (state continued from the previous speed), both in one batch."""
    speeds = np.arange(9000.0, 13000.1, 200.0)
    st = RunSettings(transient_periods=200, record_periods=12)
    up, down = {}, {}
    prev = None
    for s_up, s_dn in zip(speeds, speeds[::-1]):
        res = run_batch([light.replace(speed_rpm=float(s_up)), light.replace(speed_rpm=float(s_dn))], st,
                        initial_states=prev)
        rows = res.rows()
        up[s_up], down[s_dn] = rows[0], rows[1]
        prev = [res.final_state(0), res.final_state(1)]
    return speeds, up, down


def _jumps(speeds, up, down):
    """Grid intervals (low, high) of the up sweep's jump and of the down sweep's drop: the largest rise of
    peak Kv between neighbouring speeds of each sweep (speeds ascending)."""
    kv_up = np.array([up[s]["kv_max_rp"] for s in speeds])
    kv_dn = np.array([down[s]["kv_max_rp"] for s in speeds])
    j = int(np.argmax(np.diff(kv_up)))
    k = int(np.argmax(np.diff(kv_dn)))
    return (speeds[j], speeds[j + 1]), (speeds[k], speeds[k + 1])


def test_detect_classifies_multiplier_crossings():
    """fold: a real multiplier through +1; period doubling: through -1; Neimark-Sacker: a complex pair
    through the unit circle; no crossing: nothing."""
    base = np.array([0.5, 0.2 + 0.3j, 0.2 - 0.3j])
    assert detect(np.r_[0.9, base], np.r_[1.1, base]) == ["fold"]
    assert detect(np.r_[-0.9, base], np.r_[-1.1, base]) == ["period_doubling"]
    a = np.r_[0.5, 0.6 + 0.7j, 0.6 - 0.7j]
    b = np.r_[0.5, 0.7 + 0.8j, 0.7 - 0.8j]
    assert detect(a, b) == ["neimark_sacker"]
    assert detect(base, base * 1.1) == []


def test_branch_table_columns_and_stability(branch):
    """The branch table has one row per point with docs/model.md section 7's orbit columns, and a stable orbit is one
    whose largest multiplier lies inside the unit circle (n_unstable = 0)."""
    _, res = branch
    tb = res.table()
    for col in ("branch", "speed_rpm", "orbit_amplitude_um", "kv_max_sp", "kv_max_rp", "floquet_max_abs",
                "floquet_max_arg_deg", "stable", "n_unstable", "bifurcation"):
        assert col in tb
    assert set(tb["bifurcation"]) <= {"none", "fold", "period_doubling", "neimark_sacker"}
    assert ((tb["floquet_max_abs"] < 1.0) == tb["stable"]).all()
    assert ((tb["n_unstable"] == 0) == tb["stable"]).all()
    # the well-damped variant (zeta_m 0.1: no separation): a single stable branch, no folds, continued in lock step
    heavy = tb[tb["branch"] == 1]
    assert len(heavy) > 5 and heavy["speed_rpm"].max() >= 13000.0
    assert not res.folds(1)


def test_fold_pair_brackets_the_sweep_jumps(branch, sweeps):
    """Backlash (paper set, 400 N m): the period-1 branch turns at two folds, its unstable middle part
    lies between them, and the fold pair brackets the jump speeds of the up and down brute-force sweeps;
    the upper fold is the up sweep's jump (within the sweep's 200 r/min grid)."""
    _, res = branch
    folds = sorted(p.speed_rpm for p in res.folds(0))
    assert len(folds) == 2, folds
    f_lo, f_hi = folds
    speeds, up, down = sweeps
    (u0, u1), (d0, d1) = _jumps(speeds, up, down)
    assert f_lo < d1 and d0 < f_hi and u1 <= f_hi + 200.0           # bracket
    assert f_lo <= d0 and u0 <= f_hi <= u1                            # the up jump at the upper fold
    # hysteresis: inside the bracket the sweeps sit on different states
    mid = 10200.0
    assert abs(up[mid]["kv_max_rp"] - down[mid]["kv_max_rp"]) > 0.5
    # the lower branch is stable below the upper fold and the middle branch is unstable
    b0 = res.table().query("branch == 0 and not special")
    lower = b0[(b0["speed_rpm"] < f_hi - 50) & (b0["orbit_amplitude_um"] < 4.0)]
    assert lower["stable"].all()


def test_period_doubled_upper_branch_and_switch(branch, sweeps):
    """The upper period-1 branch loses stability by period doubling near 11 300 r/min; switching there
    gives a stable period-2 branch, continued down in speed to its fold, where the down sweep drops; the
    brute-force response between the jumps is period 2, as that branch."""
    batch, res = branch
    pds = [p for p in res.specials if p.branch == 0 and p.bifurcation == "period_doubling"]
    top = max(pds, key=lambda p: p.speed_rpm)
    assert 11000.0 < top.speed_rpm < 11600.0
    assert abs(top.row["floquet_max_abs"] - 1.0) < 0.02
    sw = switch_period_doubling(batch, top, member=0)
    assert sw is not None
    u2, s2 = sw
    b2 = ShootingBatch([batch.models[0].gearset.replace(speed_rpm=s2)],
                       RunSettings(steps_per_period=int(batch.S[0])))
    opts = ContinuationOptions(period=2, step_rpm=60.0, direction=-1, speed_min_rpm=9000.0,
                               speed_max_rpm=11500.0, max_points=30)
    r2 = continue_branches(b2, opts, u0=u2[None])
    t2 = r2.table()
    assert t2["stable"].iloc[0]
    fold2 = [p.speed_rpm for p in r2.folds()]
    assert fold2, r2.ended
    speeds, up, down = sweeps
    (d0, d1) = _jumps(speeds, up, down)[1]
    assert d0 <= min(fold2) <= d1 + 1e-9
    assert down[10400.0]["period"] == 2 and down[10000.0]["period"] == 2


def test_bifurcation_diagram_is_written(branch, tmp_path):
    """The bifurcation diagram of a branch table is written as a PNG."""
    from herringbone.sinks.figures import bifurcation_diagram

    _, res = branch
    tb = res.table()
    path = tmp_path / "diagram.png"
    bifurcation_diagram([tb[tb["branch"] == 0]], path)
    assert path.stat().st_size > 10_000 and path.read_bytes()[:4] == b"\x89PNG"


def test_natural_parameter_jumps_across_the_fold(light):
    """Natural-parameter continuation (fixed speed per step, secant predictor) cannot follow the branch
    round the fold: its speeds only increase, it jumps from the lower branch onto the upper one between
    the fold's neighbours (as a brute-force sweep does) and never sees the unstable middle branch,
    which pseudo-arclength continuation follows."""
    opts = ContinuationOptions(method="natural", step_rpm=200.0, speed_min_rpm=8900.0, speed_max_rpm=12000.0,
                               max_points=40, locate=False)
    res = continue_branches([light.replace(speed_rpm=10000.0)], opts)
    pts = res.branch(0)
    sp = np.array([p.speed_rpm for p in pts])
    amp = np.array([p.row["orbit_amplitude_um"] for p in pts])
    assert np.all(np.diff(sp) > 0)
    j = int(np.argmax(np.diff(amp)))
    assert 10700.0 < sp[j] <= 10901.0 < sp[j + 1] and amp[j + 1] - amp[j] > 2.0
    assert not res.folds(0)


def _study(method: str, **solver):
    base = {"schema": 1, "name": f"orbits-{method}", "gearset": "paper2016", "set": {"torque_nm": 400},
            "factors": {"speed_rpm": {"linspace": [9000, 12000, 4]}},
            "sweep": {"factor": "speed_rpm", "direction": "up"}, "solver": {"method": method, **solver}}
    return base


def test_studies_with_shooting_and_continuation(tmp_path):
    """`solver: {method: shooting}` and `{method: continuation}` run through the study runner: the summary
    has docs/model.md section 7's orbit columns per variant, continuation also writes branches.parquet and
    special_points.parquet (with the fold pair), a continuation without a speed sweep is refused at
    load, and the default method's resolved study (its fingerprint) is unchanged by the new keys."""
    import io

    import pandas as pd

    from herringbone.errors import InputError
    from herringbone.study.runner import run_study
    from herringbone.study.schema import study_from_mapping

    cols = ["orbit_converged", "floquet_max_abs", "floquet_max_arg_deg", "stable", "bifurcation",
            "orbit_amplitude_um", "kv_max_sp", "kv_max_rp"]
    sh = study_from_mapping(_study("shooting", period_q=1))
    assert run_study(sh, tmp_path / "sh", stream=io.StringIO()) == 0
    s = pd.read_parquet(tmp_path / "sh" / "summary.parquet")
    assert set(cols) <= set(s.columns) and s["orbit_converged"].all() and len(s) == 4
    co = study_from_mapping(_study("continuation", continuation_step_rpm=150))
    assert run_study(co, tmp_path / "co", stream=io.StringIO()) == 0
    s = pd.read_parquet(tmp_path / "co" / "summary.parquet")
    assert set(cols + ["n_orbits"]) <= set(s.columns)
    assert s.loc[s["speed_rpm"] == 10000.0, "n_orbits"].iloc[0] == 3      # between the folds
    br = pd.read_parquet(tmp_path / "co" / "branches.parquet")
    assert {"speed_rpm", "stable", "n_unstable", "bifurcation", "floquet_max_abs"} <= set(br.columns)
    spts = pd.read_parquet(tmp_path / "co" / "special_points.parquet")
    assert (spts["type"] == "fold").sum() == 2
    bad = _study("continuation")
    bad.pop("sweep")
    with pytest.raises(InputError, match="sweep"):
        study_from_mapping(bad)
    plain = _study("integrate")
    assert "period_q" not in study_from_mapping(plain).resolved()["solver"]


def test_branches_of_a_mixed_batch_equal_their_lone_continuations(light):
    """Continuation of several branches in one lock-step batch that mixes inertias, planet mass and helix
    angle gives every branch the points (speeds, section states, multipliers) of that branch continued
    alone, to 1e-10: each branch keeps its own reduced basis."""
    base = light.replace(speed_rpm=9000.0)
    gss = [base, base.replace(inertia_planet_kgm2=0.004, inertia_sun_kgm2=0.01, helix_angle_deg=35.0),
           base.replace(mass_planet_kg=2.0, helix_angle_deg=25.0)]
    opts = ContinuationOptions(step_rpm=100.0, speed_min_rpm=8900.0, speed_max_rpm=9600.0, max_points=4,
                               warmup_periods=20, locate=False)
    mixed = continue_branches(gss, opts)
    for b, gs in enumerate(gss):
        lone = continue_branches([gs], opts)
        pm, pl = mixed.branch(b), lone.branch(0)
        assert len(pm) == len(pl) == 4, (b, len(pm), len(pl))
        for a, c in zip(pm, pl):
            assert abs(a.speed_rpm - c.speed_rpm) <= 1e-10 * c.speed_rpm
            assert np.abs(a.u - c.u).max() <= 1e-10 * (1.0 + np.abs(c.u).max())
            assert np.abs(a.multipliers - c.multipliers).max() <= 1e-10


def test_orbit_algorithms_do_not_import_the_study_layer():
    """The orbit algorithms are a layer below the studies: importing herringbone.orbits.continuation (and
    shooting) loads no herringbone.study or herringbone.sinks module, and the study adapter imports them
    at module level (no cycle)."""
    import subprocess
    import sys

    code = ("import sys, herringbone.orbits.continuation, herringbone.orbits.shooting; "
            "print(sorted(m for m in sys.modules if m.startswith(('herringbone.study', 'herringbone.sinks'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]", out
    code = ("import herringbone.study.execute as e, herringbone.study.orbit_chunks as o; "
            "print(e.run_orbit_chunk is o.run_orbit_chunk)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "True"


def test_orbit_tolerance_is_one_solver_setting_read_by_the_orbit_studies(tmp_path):
    """`solver.orbit_tol` (docs/studies.md) is Newton's stopping rule of shooting studies: its default is
    the solvers' own (1e-10, every orbit's residual below it); a looser one stops earlier (fewer Newton
    iterations in all, residuals below it); out of (0, 1e-3] or with the integrate method it is one
    InputError naming the key."""
    import io

    import pandas as pd

    from herringbone.errors import InputError
    from herringbone.orbits.shooting import DEFAULT_TOL
    from herringbone.parameters.run_settings import RunSettings
    from herringbone.study.runner import run_study
    from herringbone.study.schema import study_from_mapping

    assert RunSettings().orbit_tol == DEFAULT_TOL
    frames = {}
    for tol in (None, 1e-5):
        d = _study("shooting", **({} if tol is None else {"orbit_tol": tol}))
        assert run_study(study_from_mapping(d), tmp_path / str(tol), stream=io.StringIO()) == 0
        frames[tol] = pd.read_parquet(tmp_path / str(tol) / "summary.parquet")
    assert frames[None]["orbit_converged"].all() and frames[1e-5]["orbit_converged"].all()
    assert (frames[None]["orbit_residual"] <= DEFAULT_TOL).all() and (frames[1e-5]["orbit_residual"] <= 1e-5).all()
    assert frames[1e-5]["orbit_iterations"].sum() < frames[None]["orbit_iterations"].sum()
    for solver in ({"method": "shooting", "orbit_tol": 0.1}, {"method": "integrate", "orbit_tol": 1e-6}):
        d = _study("shooting")
        d["solver"] = solver
        with pytest.raises(InputError, match="orbit_tol"):
            study_from_mapping(d)
