"""Studies of the translational model (docs/studies.md, "The translational model in a study"; docs/model.md
section 8): input checks at the file's line, a study mixing both models whose rotational rows are those of a
rotational study bit for bit and whose translational rows are engine.simulate's, the static load-sharing
rule of a floating sun with three planets, the result columns and the report's load-sharing figures."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import yaml
from study_helpers import cli, run_inprocess, write_study

import herringbone.results as results
from herringbone.integrate.simulate import simulate

# One short window for every kernel test here: the checks compare runs, they need no settled response.
SOLVER = {"steps_per_period": 64, "transient_periods": 20, "record_periods": 12}


def _study(name: str, factors: dict, **extra) -> dict:
    return {"schema": 1, "name": name, "gearset": "paper2016", "factors": factors, "solver": dict(SOLVER), **extra}


# ------------------------------------------------------------------ input checks (no kernel)
BAD = [
    ("pin_list_length", {"set": {"model": "translational"}},
     {"planet_pin_error_tangential_um": [[0, 0, 0], [20, 0]]},
     "factors.planet_pin_error_tangential_um[1]: expected 3 values"),
    ("pin_list_not_a_list", {"set": {"model": "translational"}},
     {"planet_pin_error_radial_um": [0, 20]},
     "factors.planet_pin_error_radial_um[0]: expected a list of one error per planet"),
    ("pin_planet_missing", {"set": {"model": "translational"}},
     {"planet_pin_error_tangential_um": {"planet": 4, "values": [0, 20]}},
     "factors.planet_pin_error_tangential_um.planet: planet 4 does not exist (n_planets = 3)"),
    ("pin_planet_missing_for_one_n", {"set": {"model": "translational"}},
     {"n_planets": [4, 3], "planet_pin_error_tangential_um": {"planet": 4, "values": [10]}},
     "planet 4 does not exist (n_planets = 3)"),
    ("negative_stiffness", {"set": {"model": "translational"}},
     {"bearing_stiffness_sun_n_m": [0, -1.0e9]},
     "factors.bearing_stiffness_sun_n_m[1]: a support stiffness must be >= 0"),
    ("pin_error_with_rotational", {},
     {"planet_pin_error_tangential_um": {"planet": 1, "values": [0, 20]}},
     "used only by model: translational"),
    ("shooting_refuses_translational_factor", {"solver": {"method": "shooting"}},
     {"model": ["rotational", "translational"]},
     "factors.model: solver.method shooting does not solve model 'translational'"),
    ("continuation_refuses_translational_base",
     {"set": {"model": "translational"}, "solver": {"method": "continuation"}, "sweep": "up"},
     {"speed_rpm": [6000, 7000]},
     "set.model: solver.method continuation does not solve model 'translational'"),
]


def _bad_study(tmp_path, name, extra, factors):
    d = _study(name, factors)
    for k, v in extra.items():
        if k == "solver":
            d["solver"].update(v)
        else:
            d[k] = v
    return write_study(tmp_path / "bad.yaml", d)


# through the console script: these four (one per kind of check); the rest in-process, the same path
CLI_CASES = ("pin_list_length", "negative_stiffness", "pin_error_with_rotational",
             "shooting_refuses_translational_factor")


@pytest.mark.parametrize("name, extra, factors, expect", [b for b in BAD if b[0] in CLI_CASES],
                         ids=[b[0] for b in BAD if b[0] in CLI_CASES])
def test_bad_translational_study_input_is_one_located_line_and_exit_2(tmp_path, name, extra, factors, expect):
    """A faulty study of the translational model stops before anything runs: one line naming the file,
    the line of the offending key, its key path and the problem, exit status 2, no traceback."""
    path = _bad_study(tmp_path, name, extra, factors)
    r = cli("run", path, "--out", tmp_path / "out")
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("[Taichi]")]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"herringbone: error: {path}:"), lines[0]
    assert expect in lines[0], lines[0]
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name, extra, factors, expect", [b for b in BAD if b[0] not in CLI_CASES],
                         ids=[b[0] for b in BAD if b[0] not in CLI_CASES])
def test_bad_translational_study_input_names_file_line_and_key(tmp_path, name, extra, factors, expect):
    """The same checks as the console script runs (loading, then every variant), without a process:
    an InputError whose one line starts with the file and the line number of the key."""
    from herringbone.errors import InputError
    from herringbone.study.runner import check_variants
    from herringbone.study.schema import load_study

    path = _bad_study(tmp_path, name, extra, factors)
    with pytest.raises(InputError) as exc:
        check_variants(load_study(path))
    text = str(exc.value)
    assert "\n" not in text
    assert text.startswith(f"{path}:") and text.split(":")[1].isdigit(), text
    assert expect in text, text


def test_pin_error_factor_follows_the_number_of_planets():
    """The one-planet form puts the level on that planet and zero on the others for each variant's own
    number of planets; the explicit form keeps each level's list."""
    from herringbone.study.designs import resolve_row
    from herringbone.study.schema import study_from_mapping

    st = study_from_mapping(_study("p", {"planet_pin_error_tangential_um": {"planet": 2, "values": [0, 30]},
                                         "n_planets": [3, 4]}, set={"model": "translational"}))
    from herringbone.study.designs import design_table

    rows = design_table(st)
    got = [resolve_row(st, r, i) for i, r in enumerate(rows)]
    assert [g.planet_pin_error_tangential_um for g, _ in got] == [
        (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), (0.0, 30.0, 0.0), (0.0, 30.0, 0.0, 0.0)]
    assert [c["planet_pin_error_tangential_um_level"] for _, c in got] == [0.0, 0.0, 30.0, 30.0]
    assert got[3][1]["planet_pin_error_tangential_um"] == "0, 30, 0, 0"
    st2 = study_from_mapping(_study("q", {"planet_pin_error_radial_um": [[5, 0, 0], [0, 0, -5]]},
                                    set={"model": "translational"}))
    g2 = [resolve_row(st2, r, i)[0].planet_pin_error_radial_um for i, r in enumerate(design_table(st2))]
    assert g2 == [(5.0, 0.0, 0.0), (0.0, 0.0, -5.0)]


# ------------------------------------------------------------------ runs (Taichi kernels)
SPEEDS = [3000, 11600]


@pytest.fixture(scope="module")
def mixed_runs(tmp_path_factory):
    """A study of both models side by side, and the same study with the rotational model alone."""
    tmp = tmp_path_factory.mktemp("mixed")
    mixed = write_study(tmp / "mixed.yaml", _study("mixed", {"model": ["rotational", "translational"],
                                                               "speed_rpm": SPEEDS}))
    rot = write_study(tmp / "rot.yaml", _study("rot", {"speed_rpm": SPEEDS}))
    assert run_inprocess(mixed, tmp / "mixed") == 0
    assert run_inprocess(rot, tmp / "rot") == 0
    return results.open(tmp / "mixed"), results.open(tmp / "rot")


@pytest.mark.slow
def test_rotational_rows_of_a_mixed_study_equal_a_rotational_study_bit_for_bit(mixed_runs):
    """Mixing in translational variants (other kernel shapes in the same chunk) changes no bit of the
    rotational rows: every shared column and every array row is identical."""
    mixed, rot = mixed_runs
    s = mixed.summary
    mr = s[s["model"] == "rotational"].reset_index(drop=True)
    rr = rot.summary
    assert len(mr) == len(rr) == len(SPEEDS)
    assert (mr["status"] == "ok").all()
    shared = [c for c in rr.columns if c not in ("variant",)]
    pd.testing.assert_frame_equal(mr[shared], rr[shared], check_exact=True)
    rows = s.index[s["model"] == "rotational"].to_numpy()
    m = rot.arrays["poincare_defl_um"].shape[2]
    for name in ("poincare_defl_um", "harmonics_um"):
        a = mixed.arrays[name][rows][:, :, :m] if name == "poincare_defl_um" else mixed.arrays[name][rows][:, :m]
        assert np.array_equal(a, rot.arrays[name], equal_nan=True), name
    n = 9                                # the rotational paper set's coordinates
    assert np.array_equal(mixed.arrays["final_q_m"][rows][:, :n], rot.arrays["final_q_m"][:, :n])


@pytest.mark.slow
def test_translational_rows_of_a_study_equal_engine_simulate(mixed_runs):
    """The study's translational rows are what herringbone.simulate gives for the same variants and
    settings: the peak Kv, the load-sharing factors, the bearing forces and the sun orbit, exactly."""
    mixed, _ = mixed_runs
    s = mixed.summary
    tr = s[s["model"] == "translational"].reset_index(drop=True)
    cols = mixed.translational_columns()
    assert {"k_gamma_sp", "k_gamma_dyn_sp", "k_gamma_dyn_rp", "sun_orbit_um", "bearing_force_max_n_p1",
            "bearing_force_max_n_carrier", "axial_pp_um_sun"} <= set(cols)
    assert mixed.manifest["models"] == {"rotational": len(SPEEDS), "translational": len(SPEEDS)}
    assert set(mixed.manifest["translational_columns"]) == set(cols)
    # rotational rows carry the columns as NaN
    assert s.loc[s["model"] == "rotational", cols].isna().all().all()
    sim = simulate(pd.DataFrame({"model": ["translational"] * len(SPEEDS), "speed_rpm": SPEEDS}),
                   solver=dict(SOLVER), gearset="paper2016")
    for c in cols + ["kv_max_sp", "kv_max_rp", "dpp_um_sp"]:
        assert np.array_equal(tr[c].to_numpy(float), sim[c].to_numpy(float)), c
    assert (tr["status"] == "ok").all()


@pytest.fixture(scope="module")
def pin_run(tmp_path_factory):
    """Floating sun, three planets, a tangential error on planet 1 (the mixed study's kernel shape)."""
    tmp = tmp_path_factory.mktemp("pin")
    path = write_study(tmp / "pin.yaml", _study(
        "pin", {"planet_pin_error_tangential_um": {"planet": 1, "values": [0, 10, 40]}, "speed_rpm": [500, 1000]},
        set={"model": "translational"}))
    # steps per period from the highest mode (about 3500 at 500 r/min): 64 would not resolve the bearings
    d = yaml.safe_load(path.read_text())
    del d["solver"]["steps_per_period"]
    write_study(path, d)
    assert run_inprocess(path, tmp / "out") == 0
    return results.open(tmp / "out")


@pytest.mark.slow
def test_floating_sun_with_three_planets_shares_equally_whatever_one_pin_error(pin_run):
    """docs/model.md (8.14): with N = 3 and a floating sun the sun's two force balances and its torque
    fix the three planet forces, so k_gamma = 1 (to 1e-6) for 0, 10 and 40 um on pin 1, while the
    static sun offset (the orbit) grows with the error; at 500 r/min the dynamic factor stays near 1."""
    s = pin_run.summary
    assert (s["status"] == "ok").all()
    assert np.all(np.abs(s["k_gamma_sp"] - 1.0) < 1e-6)
    assert np.all(np.abs(s["k_gamma_rp"] - 1.0) < 1e-6)
    low = s[s["speed_rpm"] == 500].sort_values("planet_pin_error_tangential_um_level")
    orbit = low["sun_orbit_um"].to_numpy()
    assert orbit[0] < orbit[1] < orbit[2]
    assert orbit[2] > 20.0                 # the sun follows a 40 um pin error over a large part of it
    assert np.all(low["k_gamma_dyn_sp"] < 1.1)
    # the planet forces do not see the error at all: the sun's offset takes it up
    assert np.allclose(low["bearing_force_max_n_p1"], low["bearing_force_max_n_p1"].iloc[0], rtol=1e-6)


@pytest.mark.slow
def test_report_draws_load_sharing_and_bearing_figures(pin_run, mixed_runs):
    """The report of a study with translational rows draws the load-sharing figure (k_gamma_dyn against
    speed, static k_gamma as reference) and the bearing-force and sun-orbit figure; the Campbell diagram
    of a mixed study shows the translational model's modes."""
    from herringbone.sinks.report import write_report

    for res in (pin_run, mixed_runs[0]):
        page = write_report(res.path)
        rep = res.path / "report"
        for name in ("load_sharing.png", "bearing_forces.png", "campbell.png"):
            assert (rep / name).stat().st_size > 10_000, name
        text = page.read_text()
        assert "load_sharing.png" in text and "bearing_forces.png" in text
    assert "Campbell diagram: modes of the translational model" in (mixed_runs[0].path / "report"
                                                                    / "index.html").read_text()


def test_pin_error_factors_load_back_from_the_resolved_study(tmp_path):
    """study.yaml (the resolved study a results directory keeps) reloads to the same study, fingerprint
    included, for both pin-error forms."""
    from herringbone.study.schema import load_study, study_from_mapping

    st = study_from_mapping(_study("r", {"planet_pin_error_radial_um": [[5, 0, 0], [0, 0, -5]],
                                         "planet_pin_error_tangential_um": {"planet": 3, "linspace": [0, 40, 3]}},
                                   set={"model": "translational"}))
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(st.resolved(), sort_keys=False))
    again = load_study(path)
    assert again.fingerprint() == st.fingerprint()
    assert [f.planet for f in again.factors] == [None, 3]


def test_optimize_objective_reads_load_sharing_columns(tmp_path):
    """An optimisation may minimise a load-sharing column of the translational model; with model a
    design variable, its columns are known objectives too, while a pin error is no design variable."""
    from herringbone.errors import InputError
    from herringbone.study.schema import study_from_mapping

    opt = {"variables": {"bearing_stiffness_planet_n_m": {"uniform": [5.0e8, 2.0e9]}},
           "evaluate": {"grid": {"speed_rpm": [3000, 6000]}},
           "objectives": [{"column": "k_gamma_dyn_sp", "reduce": "max"}], "trials": 2}
    st = study_from_mapping({"schema": 1, "name": "o", "gearset": "paper2016", "set": {"model": "translational"},
                             "optimize": opt})
    assert st.optimize.objectives[0].column == "k_gamma_dyn_sp"
    mixed = dict(opt, variables={"model": ["rotational", "translational"]},
                 objectives=[{"column": "bearing_force_max_n_p1"}])
    assert study_from_mapping({"schema": 1, "name": "m", "gearset": "paper2016", "optimize": mixed})
    # a pin error as a tolerance: drawn per trial, laid on planet 1 for the variant's own planets
    from herringbone.study.designs import resolve_row
    from herringbone.study.optimize import _noise_rows

    noisy = study_from_mapping({"schema": 1, "name": "n", "gearset": "paper2016", "set": {"model": "translational"},
                                "optimize": dict(opt, evaluate={"grid": {"speed_rpm": [3000]}, "noise": {
                                    "planet_pin_error_tangential_um": {"planet": 1, "uniform": [10, 50]}},
                                    "noise_samples": 3})})
    draws = [r["planet_pin_error_tangential_um"] for r in _noise_rows(noisy, 0)]
    assert len(draws) == 3 and all(10 <= e <= 50 for e in draws)
    gs, cols = resolve_row(noisy, {"bearing_stiffness_planet_n_m": 1e9, "speed_rpm": 3000,
                                   "planet_pin_error_tangential_um": draws[0]}, 0)
    assert gs.planet_pin_error_tangential_um == (draws[0], 0.0, 0.0)
    with pytest.raises(InputError, match="optimize.variables.planet_pin_error_tangential_um: a pin error"):
        study_from_mapping({"schema": 1, "name": "p", "gearset": "paper2016", "set": {"model": "translational"},
                            "optimize": dict(opt, variables={"planet_pin_error_tangential_um": [[1, 0, 0]]})})


@pytest.mark.slow
def test_optimisation_minimises_the_largest_dynamic_load_sharing_factor(tmp_path):
    """Two trials of an optimisation over the planet-bearing stiffness with a 25 um pin error as noise:
    each trial's objective is the largest k_gamma_dyn_sp of its inner rows (two speeds), the best trial
    is the one with the smaller value, and its inner rows are the rows of engine.simulate."""
    d = {"schema": 1, "name": "opt-ks", "gearset": "paper2016", "set": {"model": "translational"},
         "solver": dict(SOLVER),
         "optimize": {"variables": {"bearing_stiffness_planet_n_m": [5.0e8, 2.0e9]},
                      "evaluate": {"grid": {"speed_rpm": [3000, 6000],
                                            "planet_pin_error_tangential_um": {"planet": 1, "values": [25]}}},
                      "objectives": [{"column": "k_gamma_dyn_sp", "reduce": "max"}],
                      "trials": 2, "trials_per_round": 2, "sampler": {"kind": "random", "seed": 3}}}
    path = write_study(tmp_path / "opt.yaml", d)
    assert run_inprocess(path, tmp_path / "out") == 0
    trials = pd.read_parquet(tmp_path / "out" / "trials.parquet")
    inner = pd.read_parquet(tmp_path / "out" / "summary.parquet")
    assert len(trials) == 2 and np.all(np.isfinite(trials["max_k_gamma_dyn_sp"]))
    for _, t in trials.iterrows():
        sub = inner[inner["trial"] == t["trial"]]
        assert len(sub) == 2
        assert t["max_k_gamma_dyn_sp"] == sub["k_gamma_dyn_sp"].max()
    k = trials.loc[trials["max_k_gamma_dyn_sp"].idxmin(), "bearing_stiffness_planet_n_m"]
    best = inner[inner["bearing_stiffness_planet_n_m"] == k].sort_values("speed_rpm")
    sim = simulate(pd.DataFrame({"speed_rpm": [3000.0, 6000.0], "bearing_stiffness_planet_n_m": [k, k]}),
                   solver=dict(SOLVER),
                   gearset={**_paper_translational(), "planet_pin_error_tangential_um": [25.0, 0.0, 0.0]})
    assert np.array_equal(best["k_gamma_dyn_sp"].to_numpy(float), sim["k_gamma_dyn_sp"].to_numpy(float))


def _paper_translational() -> dict:
    from herringbone.parameters.loading import load_gearset

    return load_gearset("paper2016", {"model": "translational"}).to_dict(drop_none=True)


def test_variant_table_alone_rebuilds_pin_error_variants():
    """variants.parquet holds a one-planet level as p<planet>=<um> and a whole list as text, so a reader
    with the base parameters alone (as a recording is) rebuilds the same gear sets as the study."""
    from herringbone.study.designs import design_table, resolve_row
    from herringbone.study.runner import _cell
    from herringbone.study.schema import study_from_mapping

    st = study_from_mapping(_study("v", {"planet_pin_error_tangential_um": {"planet": 2, "values": [0, 20]},
                                         "planet_pin_error_radial_um": [[5, 0, 0, 0]], "n_planets": [4]},
                                   set={"model": "translational"}))

    class Stand:                                  # what a recording has: the base parameters and a path
        base = st.base
        path = "study.yaml"

    for i, row in enumerate(design_table(st)):
        written = {k: _cell(v, 2 if k == "planet_pin_error_tangential_um" else None) for k, v in row.items()}
        assert isinstance(written["planet_pin_error_tangential_um"], str)
        assert resolve_row(Stand, written, i) == resolve_row(st, row, i)
    assert resolve_row(Stand, {"planet_pin_error_tangential_um": "p2=20", "n_planets": 4,
                               "planet_pin_error_radial_um": "[5.0, 0.0, 0.0, 0.0]"}, 0)[0] \
        .planet_pin_error_tangential_um == (0.0, 20.0, 0.0, 0.0)


def test_sensitivity_outputs_may_be_load_sharing_columns_of_a_translational_study():
    """A Sobol design of a translational study may analyse k_gamma_dyn_sp and the sun orbit; a rotational
    study has no such columns and refuses them at the output's key."""
    from herringbone.errors import InputError
    from herringbone.study.schema import study_from_mapping

    design = {"sensitivity": {"n": 8, "seed": 1, "outputs": ["k_gamma_dyn_sp", "sun_orbit_um"]}}
    factors = {"bearing_stiffness_sun_n_m": {"uniform": [0, 2.0e9]}, "speed_rpm": {"uniform": [3000, 6000]}}
    st = study_from_mapping({"schema": 1, "name": "s", "gearset": "paper2016", "set": {"model": "translational"},
                             "factors": factors, "design": design})
    assert st.design.outputs == ("k_gamma_dyn_sp", "sun_orbit_um")
    with pytest.raises(InputError, match=r"design.sensitivity.outputs\[0\]: unknown result column"):
        study_from_mapping({"schema": 1, "name": "s", "gearset": "paper2016",
                            "factors": {"speed_rpm": {"uniform": [3000, 6000]}}, "design": design})


def test_support_factor_mixing_numbers_and_rigid_is_a_numeric_column(tmp_path):
    """bearing_stiffness_sun_n_m: [0, 1e9, rigid] (floating, on a bearing, held): the summary column is
    N/m with rigid as infinity, so the rows of such a study form one numeric Parquet column."""
    from herringbone.results.store import write_parquet
    from herringbone.study.designs import design_table, resolve_row
    from herringbone.study.schema import study_from_mapping

    st = study_from_mapping(_study("k", {"bearing_stiffness_sun_n_m": [0, 1.0e9, "rigid"]},
                                   set={"model": "translational"}))
    rows = [resolve_row(st, r, i) for i, r in enumerate(design_table(st))]
    assert [g.bearing_stiffness_sun_n_m for g, _ in rows] == [0.0, 1.0e9, "rigid"]
    frame = pd.DataFrame.from_records([c for _, c in rows])
    write_parquet(tmp_path / "s.parquet", frame)
    back = pd.read_parquet(tmp_path / "s.parquet")["bearing_stiffness_sun_n_m"].to_numpy()
    assert back[0] == 0.0 and back[1] == 1.0e9 and np.isinf(back[2])
