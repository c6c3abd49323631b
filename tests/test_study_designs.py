"""Designs: full factorial, zip, Latin hypercube, scrambled Sobol, Saltelli sampling and Sobol indices,
and the named helix angles (in process: no integration)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from herringbone.model.assembly import assemble
from herringbone.model.derived import summary_columns
from herringbone.results.store import new_manifest
from herringbone.study.designs import count_variants, design_table, resolve_row
from herringbone.study.schema import study_from_mapping
from herringbone.study.sensitivity import sobol_indices


def make(factors: dict, design="full_factorial", **extra):
    data = {"schema": 1, "name": "d", "gearset": "paper2016", "factors": factors, "design": design,
            "solver": {"steps_per_period": 64, "transient_periods": 20, "record_periods": 12}}
    data.update(extra)
    return study_from_mapping(data)


# ------------------------------------------------------------------------------------ full factorial, zip
def test_full_factorial_order_and_count():
    levels = {"speed_rpm": [2000, 4000, 6000], "backlash_um": [0, 10], "waveform": ["trapezoid", "sinusoid"]}
    s = make(levels)
    rows = design_table(s)
    assert count_variants(s) == len(rows) == 12
    expected = [dict(zip(levels, combo)) for combo in itertools.product(*levels.values())]
    assert rows == expected
    # the last factor varies fastest
    assert [r["waveform"] for r in rows[:2]] == ["trapezoid", "sinusoid"]
    assert [r["speed_rpm"] for r in rows[::4]] == [2000, 4000, 6000]


def test_no_factors_is_one_variant():
    s = make({})
    assert count_variants(s) == 1 and design_table(s) == [{}]


def test_zip_pairs_levels_in_order():
    s = make({"speed_rpm": [2000, 4000, 6000], "torque_nm": [500, 800, 1100]}, design="zip")
    rows = design_table(s)
    assert count_variants(s) == 3
    assert rows == [{"speed_rpm": 2000, "torque_nm": 500}, {"speed_rpm": 4000, "torque_nm": 800},
                    {"speed_rpm": 6000, "torque_nm": 1100}]


def test_sweep_both_doubles_the_rows_with_directions():
    s = make({"speed_rpm": [2000, 4000], "backlash_um": [0, 10]}, sweep={"factor": "speed_rpm",
                                                                         "direction": "both"})
    rows = design_table(s)
    assert count_variants(s) == len(rows) == 8
    assert [r["sweep_direction"] for r in rows] == ["up"] * 4 + ["down"] * 4
    assert [{k: v for k, v in r.items() if k != "sweep_direction"} for r in rows[:4]] == \
        [{k: v for k, v in r.items() if k != "sweep_direction"} for r in rows[4:]]


# ------------------------------------------------------------------------------------------- LHS, Sobol
CONT = {"speed_rpm": {"uniform": [2000, 14000]}, "torque_nm": {"uniform": [200, 1800]},
        "backlash_um": {"uniform": [0, 20]}}


@pytest.mark.parametrize("n", [7, 50])
def test_lhs_each_bin_of_each_factor_has_exactly_one_sample(n):
    s = make(CONT, design={"lhs": {"n": n, "seed": 3}})
    rows = design_table(s)
    assert len(rows) == count_variants(s) == n
    for name, spec in CONT.items():
        lo, hi = spec["uniform"]
        v = np.array([r[name] for r in rows])
        assert np.all((v >= lo) & (v < hi))
        bins = np.floor((v - lo) / (hi - lo) * n).astype(int)
        assert sorted(bins.tolist()) == list(range(n)), name


def test_lhs_reproducible_with_seed_and_seed_in_manifest():
    a = design_table(make(CONT, design={"lhs": {"n": 20, "seed": 11}}))
    b = design_table(make(CONT, design={"lhs": {"n": 20, "seed": 11}}))
    c = design_table(make(CONT, design={"lhs": {"n": 20, "seed": 12}}))
    assert a == b
    assert a != c
    s = make(CONT, design={"lhs": {"n": 20, "seed": 11}})
    m = new_manifest(s, 20, 1)
    assert m["seed"] == 11 and m["design"] == "lhs"
    assert s.resolved()["design"] == {"lhs": {"n": 20, "seed": 11}}


def test_lhs_over_discrete_levels_and_integer_factors():
    s = make({"waveform": ["trapezoid", "sinusoid"], "speed_rpm": {"uniform": [2000, 4000]}},
             design={"lhs": {"n": 10, "seed": 1}})
    rows = design_table(s)
    assert sorted(r["waveform"] for r in rows) == ["sinusoid"] * 5 + ["trapezoid"] * 5


def test_sobol_scrambled_in_range_reproducible():
    s = make(CONT, design={"sobol": {"n": 64, "seed": 5}})
    rows = design_table(s)
    assert len(rows) == 64
    for name, spec in CONT.items():
        lo, hi = spec["uniform"]
        v = np.array([r[name] for r in rows])
        assert np.all((v >= lo) & (v <= hi)), name
        # a scrambled Sobol set of 2^k points is balanced: each half of the range holds half the points
        assert np.sum(v < (lo + hi) / 2) == 32
    assert rows == design_table(make(CONT, design={"sobol": {"n": 64, "seed": 5}}))
    assert rows != design_table(make(CONT, design={"sobol": {"n": 64, "seed": 6}}))
    # scrambled: not the raw Sobol sequence (whose first point is the origin)
    assert rows[0]["speed_rpm"] != 2000.0


def test_loguniform_factor_in_range():
    s = make({"torque_nm": {"loguniform": [10, 1000]}}, design={"sobol": {"n": 32, "seed": 1}})
    v = np.array([r["torque_nm"] for r in design_table(s)])
    assert np.all((v >= 10) & (v <= 1000))
    assert np.sum(v < 100) == 16          # balanced in log space


# ------------------------------------------------------------------------------------- Saltelli / Sobol
def test_saltelli_layout():
    n, d = 16, 3
    s = make(CONT, design={"sensitivity": {"n": n, "seed": 2}})
    rows = design_table(s)
    assert len(rows) == count_variants(s) == n * (d + 2)
    names = list(CONT)
    blocks = [r["sample_block"] for r in rows]
    assert blocks == ["A"] * n + ["B"] * n + [f"AB{i + 1}" for i in range(d) for _ in range(n)]
    assert [r["sample_index"] for r in rows] == list(range(n)) * (d + 2)
    A = np.array([[r[k] for k in names] for r in rows[:n]])
    B = np.array([[r[k] for k in names] for r in rows[n:2 * n]])
    assert not np.any(A == B)
    for i in range(d):
        AB = np.array([[r[k] for k in names] for r in rows[(2 + i) * n:(3 + i) * n]])
        expect = A.copy()
        expect[:, i] = B[:, i]
        assert np.array_equal(AB, expect), i
    assert rows == design_table(make(CONT, design={"sensitivity": {"n": n, "seed": 2}}))


def _ishigami(x, a=7.0, b=0.1):
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


def test_sobol_indices_reproduce_ishigami():
    """Analytic indices of the Ishigami function (a = 7, b = 0.1) from the study's own Saltelli design:
    three unbounded parameters sampled uniformly on [-pi, pi], the rows fed through sobol_indices."""
    a, b = 7.0, 0.1
    V1 = 0.5 * (1 + b * math.pi ** 4 / 5) ** 2
    V2 = a ** 2 / 8
    V13 = b ** 2 * math.pi ** 8 * (1 / 18 - 1 / 50)
    V = V1 + V2 + V13
    S1_true = np.array([V1 / V, V2 / V, 0.0])
    ST_true = np.array([(V1 + V13) / V, V2 / V, V13 / V])
    np.testing.assert_allclose(S1_true, [0.3139, 0.4424, 0.0], atol=1e-4)
    np.testing.assert_allclose(ST_true, [0.5576, 0.4424, 0.2437], atol=1e-4)

    n, d = 4096, 3
    names = ["te_phase_deg", "stagger", "gamma_rs"]
    s = make({k: {"uniform": [-math.pi, math.pi]} for k in names},
             design={"sensitivity": {"n": n, "seed": 1, "bootstrap": 200}})
    rows = design_table(s)
    x = np.array([[r[k] for k in names] for r in rows])
    y = _ishigami(x, a, b)
    idx = sobol_indices(y, n, d, bootstrap=200, seed=1)
    assert idx["n_used"][0] == n
    for key, true in (("S1", S1_true), ("ST", ST_true)):
        est, lo, hi = idx[key], idx[f"{key}_lo"], idx[f"{key}_hi"]
        half = (hi - lo) / 2
        assert np.all(half > 0) and np.all(half < 0.06), (key, half)
        assert np.all(lo <= est) and np.all(est <= hi), key
        # bootstrap-consistent: the estimate is within twice its 95 % half-width of the truth
        assert np.all(np.abs(est - true) <= 2 * half + 1e-3), (key, est, true, half)
    # and with an independent sample of the same design machinery (another seed) the estimates agree
    s2 = make({k: {"uniform": [-math.pi, math.pi]} for k in names},
              design={"sensitivity": {"n": n, "seed": 7}})
    x2 = np.array([[r[k] for k in names] for r in design_table(s2)])
    idx2 = sobol_indices(_ishigami(x2, a, b), n, d, bootstrap=50, seed=2)
    np.testing.assert_allclose(idx2["S1"], S1_true, atol=0.06)
    np.testing.assert_allclose(idx2["ST"], ST_true, atol=0.06)


def test_sobol_indices_skip_non_finite_runs():
    n, d = 512, 3
    rng = np.random.default_rng(0)
    A = rng.uniform(-math.pi, math.pi, (n, d))
    B = rng.uniform(-math.pi, math.pi, (n, d))
    mats = [A, B] + [np.where(np.arange(d) == i, B, A) for i in range(d)]
    y = np.concatenate([_ishigami(m) for m in mats])
    y[2 * n + 5] = np.nan                    # one AB_1 run diverged: its sample index is dropped
    idx = sobol_indices(y, n, d, bootstrap=20, seed=0)
    assert idx["n_used"][0] == n - 1
    assert np.all(np.isfinite(idx["S1"])) and np.all(np.isfinite(idx["ST"]))


# ---------------------------------------------------------------------------------- named helix angles
def test_named_helix_angles_sit_exactly_on_case_2():
    s = make({"module_mm": [4.0, 4.7], "helix_angle_deg": ["beta0_sp", "beta0_rp", 16]})
    rows = design_table(s)
    seen = set()
    for i, r in enumerate(rows):
        gs, cols = resolve_row(s, r, i)
        summ = summary_columns(assemble(gs))
        assert cols["helix_angle_deg"] == gs.helix_angle_deg
        if r["helix_angle_deg"] == "beta0_sp":
            assert summ["case_sp"] == 2 and cols["helix_angle_level"] == "beta0_sp"
            assert gs.helix_angle_deg == pytest.approx(summ["beta0_deg_sp"], abs=1e-9)
            seen.add("sp")
        elif r["helix_angle_deg"] == "beta0_rp":
            assert summ["case_rp"] == 2 and cols["helix_angle_level"] == "beta0_rp"
            seen.add("rp")
        else:
            assert summ["case_sp"] == 1 and summ["case_rp"] == 1 and cols["helix_angle_level"] == "16"
    assert seen == {"sp", "rp"}
    # the angle is each variant's own: the module changes it
    a0 = resolve_row(s, rows[0], 0)[0].helix_angle_deg
    a3 = resolve_row(s, rows[3], 3)[0].helix_angle_deg
    assert a0 != a3


def test_a_variant_asked_for_again_is_the_same_and_its_columns_are_the_callers():
    """The runner checks every variant before the chunks ask for them again: the second answer is the
    first's gear set with a fresh column dict (changing it changes nothing kept), and another study
    object (other levels) never gets the first study's variants."""
    from herringbone.study.execute import variant

    a = make({"speed_rpm": [2000, 4000], "backlash_um": [0, 10]})
    first = [variant(a, i) for i in range(4)]
    first[0][1]["speed_rpm"] = -1.0
    again = [variant(a, i) for i in range(4)]
    for (g1, _), (g2, c2) in zip(first, again):
        assert g1 is g2 and c2 == {"speed_rpm": g2.speed_rpm, "backlash_um": g2.backlash_um}
    assert again[0][1] is not first[0][1] and again[0][1]["speed_rpm"] == 2000.0
    b = make({"speed_rpm": [3000, 5000], "backlash_um": [0, 10]})
    assert [variant(b, i)[0].speed_rpm for i in range(4)] == [3000.0, 3000.0, 5000.0, 5000.0]
    assert [variant(a, i)[0] for i in range(4)] == [g for g, _ in first]
