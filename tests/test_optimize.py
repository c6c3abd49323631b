"""Optimisation studies (``optimize:``): validation, a known answer, reproducibility and resume after SIGKILL.

Real Optuna, real kernels, real files and processes. Every study here is the paper's set with one kernel
shape (three planets, L = 8, Q = 4, f64), so the kernel compiles once per process.
"""

from __future__ import annotations

import json
import shutil
import signal
import sqlite3
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from conftest import herringbone_exe
from study_helpers import popen, run_inprocess, wait_for, write_study

from herringbone.errors import InputError
from herringbone.study.optimize import open_storage, pareto_mask
from herringbone.study.schema import load_study, study_from_mapping

# A valid optimisation, block style so that every key has its own line.
GOOD = """\
schema: 1
name: probe-opt
gearset: paper2016
set:
  speed_rpm: 12000
solver:
  steps_per_period: 64
  transient_periods: 200
  record_periods: 16
optimize:
  variables:
    stagger:
      uniform: [0, 1]
  objectives:
    - column: kv_max_sp
      reduce: max
  constraints:
    - column: sep_frac_sp
      reduce: max
      le: 0.5
  trials: 12
  trials_per_round: 4
  sampler:
    kind: tpe
    seed: 1
"""


def _sub(old: str, new: str, text: str = GOOD) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


# (id, study text, what the message must say, text of the line it must point at)
BAD = [
    ("unknown_objective_column", _sub("- column: kv_max_sp", "- column: kv_maxx_sp"),
     "optimize.objectives[0].column: unknown result column 'kv_maxx_sp' (did you mean 'kv_max_sp'?)",
     "kv_maxx_sp"),
    ("bounds_reversed", _sub("uniform: [0, 1]", "uniform: [1, 0]"),
     "optimize.variables.stagger.uniform: high must be greater than low", "uniform: [1, 0]"),
    ("constraint_on_missing_column", _sub("- column: sep_frac_sp", "- column: separation_sp"),
     "optimize.constraints[0].column: unknown result column 'separation_sp'", "separation_sp"),
    ("unknown_sampler", _sub("kind: tpe", "kind: annealing"),
     "optimize.sampler.kind: must be one of tpe, cmaes, nsga2, random", "kind: annealing"),
    ("unknown_variable", _sub("    stagger:\n", "    stager:\n"),
     "optimize.variables.stager: unknown design variable: not a gear-set parameter (did you mean 'stagger'?)",
     "stager:"),
    ("variable_out_of_range",
     _sub("    stagger:\n      uniform: [0, 1]", "    helix_angle_deg:\n      uniform: [10, 95]"),
     "optimize.variables.helix_angle_deg: must be < 90", "helix_angle_deg:"),
    ("quantile_above_one",
     _sub("      reduce: max\n  constraints", "      reduce: {quantile: 1.5}\n  constraints"),
     "optimize.objectives[0].reduce.quantile: must be <= 1", "quantile: 1.5"),
    ("constraint_without_bound", _sub("      le: 0.5\n", ""),
     "optimize.constraints[0]: give exactly one bound: le (at most) or ge (at least)", "- column: sep_frac_sp"),
    ("cmaes_with_constraints", _sub("kind: tpe", "kind: cmaes"),
     "optimize.sampler.kind: cmaes takes no constraints", "kind: cmaes"),
    ("factors_beside_optimize", GOOD + "factors:\n  torque_nm: [1000, 1500]\n",
     "factors: an optimize study has no factors, design or sweep", "factors:"),
    ("grid_without_levels", _sub("  objectives:", "  evaluate:\n    grid:\n      torque_nm: {uniform: [1, 2]}\n"
                                 "  objectives:"),
     "optimize.evaluate.grid.torque_nm: a grid needs levels", "torque_nm:"),
    ("rerun_recording", GOOD + "record:\n  rerun: save\n", "record.rerun: an optimize study writes no rerun",
     "rerun: save"),
    ("variable_also_set", _sub("  speed_rpm: 12000", "  speed_rpm: 12000\n  stagger: 0.5"),
     "optimize.variables.stagger: also fixed under 'set'", "    stagger:"),
]


def _line_of(text: str, marker: str) -> int:
    for n, line in enumerate(text.splitlines(), 1):
        if marker in line:
            return n
    raise AssertionError(marker)


def write_text(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_optimize_spec_names_file_line_and_key(case, tmp_path):
    """Checked at load, before anything runs: the message names the file, the line and the key path."""
    _, text, message, marker = case
    study = write_text(tmp_path / "bad.yaml", text)
    with pytest.raises(InputError) as exc:
        load_study(study)
    line = str(exc.value)
    assert "\n" not in line
    assert line.startswith(f"{study}:{_line_of(text, marker)}:"), line
    assert message in line, line


@pytest.mark.parametrize("cid", ["unknown_objective_column", "bounds_reversed"])
def test_bad_optimize_spec_through_the_console_script_exit_2_one_line_nothing_written(cid, tmp_path):
    _, text, message, marker = next(c for c in BAD if c[0] == cid)
    study = write_text(tmp_path / "bad.yaml", text)
    out = tmp_path / "out"
    proc = subprocess.run([herringbone_exe(), "run", str(study), "--out", str(out)], capture_output=True,
                          text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert f"{study}:{_line_of(text, marker)}:" in lines[0] and message in lines[0], lines[0]
    assert not out.exists() and not (tmp_path / "results").exists()


def test_good_spec_resolves_and_loads_back(tmp_path):
    """The resolved study.yaml of an optimisation loads back to the same study (fingerprint and all)."""
    s = load_study(write_text(tmp_path / "s.yaml", GOOD))
    again = study_from_mapping(s.resolved())
    assert again.optimize == s.optimize
    assert again.fingerprint() == s.fingerprint()
    v = s.optimize.variables[0]
    assert (v.kind, v.low, v.high) == ("float", 0.0, 1.0)


def test_pareto_mask_keeps_exactly_the_non_dominated_points():
    """Closed case: (1, 3), (2, 2), (3, 1) are the front; (2, 3) and (3, 3) are dominated; a maximised
    second objective flips the picture."""
    v = np.array([[1, 3], [2, 2], [3, 1], [2, 3], [3, 3]], dtype=float)
    assert pareto_mask(v, ["minimize", "minimize"]).tolist() == [True, True, True, False, False]
    assert pareto_mask(v, ["minimize", "maximize"]).tolist() == [True, False, False, False, False]


# ------------------------------------------------------------------------------------------ known answer
def test_optimiser_finds_the_stagger_of_the_phasing_rule_within_the_scan_resolution(tmp_path):
    """At 12 000 r/min the mesh frequency sits just above the in-phase planet mode (3672 Hz, 11 600 r/min,
    docs/model.md section 6). Stagger s removes harmonic l from the in-phase excitation where
    cos(pi l s) = 0 (docs/model.md (5.15)), so s = 0.5 takes the fundamental off that mode: a dense
    brute-force scan (101 staggers) has its minimum of peak Kv there, and CMA-ES finds it within the
    scan's resolution in 32 evaluations."""
    from herringbone.integrate.ensemble import run_batch

    s = load_study(write_text(tmp_path / "s.yaml", _sub("kind: tpe", "kind: cmaes").replace(
        "  constraints:\n    - column: sep_frac_sp\n      reduce: max\n      le: 0.5\n", "").replace(
        "trials: 12", "trials: 32").replace("seed: 1", "seed: 0")))
    from herringbone.parameters.loading import gearset_from_mapping

    staggers = np.linspace(0.0, 1.0, 101)
    scan = run_batch([gearset_from_mapping({**s.base, "stagger": float(x)}) for x in staggers], s.solver)
    kv = np.array([r["kv_max_sp"] for r in scan.rows()])
    i = int(np.argmin(kv))
    assert staggers[i] == pytest.approx(0.5)
    # the phasing rule is a strong effect here, not a tie: s = 0 is far worse
    assert kv[0] > kv[i] + 0.5

    out = tmp_path / "out"
    assert run_inprocess(tmp_path / "s.yaml", out) == 0
    trials = pd.read_parquet(out / "trials.parquet")
    assert len(trials) == 32 < len(staggers)
    best = json.loads((out / "manifest.json").read_text())["optimum"]["trials"][0]
    assert abs(best["params"]["stagger"] - 0.5) <= staggers[1] - staggers[0]
    assert best["values"]["max_kv_max_sp"] <= max(kv[i - 1], kv[i + 1])
    # the recorded objective is the ensemble's own number for that design
    again = run_batch([gearset_from_mapping({**s.base, "stagger": best["params"]["stagger"]})], s.solver)
    assert again.rows()[0]["kv_max_sp"] == best["values"]["max_kv_max_sp"]


# ------------------------------------------------------------------------------------------ resume
ROBUST = {
    "schema": 1, "name": "robust-probe", "gearset": "paper2016",
    "solver": {"steps_per_period": 64, "transient_periods": 200, "record_periods": 16},
    "optimize": {
        "variables": {"stagger": {"uniform": [0, 1]}, "helix_angle_deg": {"range": [12, 24, 0.5]},
                      "waveform": ["trapezoid", "sinusoid"]},
        "evaluate": {"grid": {"speed_rpm": {"linspace": [8000, 14000, 7]}},
                     "noise": {"torque_nm": {"uniform": [1200, 1800]}}, "noise_samples": 2},
        "objectives": [{"column": "kv_max_sp", "reduce": "max"},
                       {"column": "kv_max_rp", "reduce": {"quantile": 0.9}}],
        "constraints": [{"column": "sep_frac_sp", "reduce": "mean", "le": 0.2}],
        "trials": 20, "trials_per_round": 4,
        "sampler": {"kind": "tpe", "seed": 7, "startup_trials": 8},
    },
}


def _db_trials(out: Path) -> list[tuple]:
    study = load_study(out / "study.yaml")
    db = open_storage(out, study)
    return [(t.number, t.state.name, tuple(sorted(t.params.items())), t.values, t.user_attrs.get("constraints"))
            for t in sorted(db.get_trials(), key=lambda t: t.number)]


def _same_results(a: Path, b: Path) -> None:
    ta, tb = pd.read_parquet(a / "trials.parquet"), pd.read_parquet(b / "trials.parquet")
    pd.testing.assert_frame_equal(ta, tb)
    pd.testing.assert_frame_equal(pd.read_parquet(a / "summary.parquet"), pd.read_parquet(b / "summary.parquet"))
    ma, mb = (json.loads((d / "manifest.json").read_text()) for d in (a, b))
    assert ma["optimum"] == mb["optimum"]
    assert ma["importances"] == mb["importances"]
    assert _db_trials(a) == _db_trials(b)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """One uninterrupted run of the robust study (local, in this process)."""
    root = tmp_path_factory.mktemp("opt_ref")
    path = write_study(root / "robust.yaml", ROBUST)
    out = root / "out"
    assert run_inprocess(path, out) == 0
    return path, out


def test_reference_run_records_trials_optimum_and_round_timing(reference):
    """Every trial has its row (variables, objectives, constraint, the inner batch's summary); the
    optimum of two objectives is a Pareto front of feasible trials; each round is one ensemble call
    over every inner variant of its trials (4 trials x 7 speeds x 2 torques = 56)."""
    _, out = reference
    trials = pd.read_parquet(out / "trials.parquet")
    assert trials["trial"].tolist() == list(range(20))
    for col in ("stagger", "helix_angle_deg", "waveform", "max_kv_max_sp", "q0.9_kv_max_rp",
                "mean_sep_frac_sp_le", "feasible", "n_inner", "kv_max_sp_max", "speed_rpm_at_max_kv_max_sp"):
        assert col in trials, col
    assert (trials["n_inner"] == 14).all()
    assert np.allclose((trials["helix_angle_deg"] - 12) / 0.5 % 1, 0)           # on the step grid
    summary = pd.read_parquet(out / "summary.parquet")
    assert len(summary) == 20 * 14
    # the objective is the reduction of the inner rows it came from
    t3 = summary[summary["trial"] == 3]
    assert trials.loc[3, "max_kv_max_sp"] == t3["kv_max_sp"].max()
    assert trials.loc[3, "q0.9_kv_max_rp"] == np.quantile(t3["kv_max_rp"], 0.9)
    assert t3["torque_nm"].nunique() == 2 and t3["torque_nm"].between(1200, 1800).all()
    m = json.loads((out / "manifest.json").read_text())
    front = m["optimum"]
    assert front["kind"] == "pareto" and front["trials"]
    feas = trials[trials["feasible"]]
    vals = feas[["max_kv_max_sp", "q0.9_kv_max_rp"]].to_numpy()
    for t in front["trials"]:
        v = np.array(list(t["values"].values()))
        assert not np.any(np.all(vals <= v, axis=1) & np.any(vals < v, axis=1))
    assert [r["variants"] for r in m["rounds"]] == [56] * 5
    assert all(r["cpu_s"] > 0 and r["wall_s"] > 0 and isinstance(r["thread_cpu_s"], list) for r in m["rounds"])
    assert set(m["importances"]["max_kv_max_sp"]) == {"stagger", "helix_angle_deg", "waveform"}


@pytest.mark.slow
def test_sigkill_during_a_round_then_resume_gives_the_same_trials_and_optimum(reference, tmp_path):
    """A run killed by SIGKILL after its first rounds, resumed with --resume, asks, evaluates and stores
    the same trials (bit for bit) and the same Pareto front as the uninterrupted run with the same seed."""
    path, ref = reference
    out = tmp_path / "killed"
    proc = popen("run", path, "--out", out, "--no-report")
    wait_for(out / "chunks" / "000001.parquet", proc, timeout=300)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    m = json.loads((out / "manifest.json").read_text())
    assert not m["complete"]
    assert len(list((out / "chunks").glob("0*.parquet"))) < 5
    assert run_inprocess(path, out, resume=True) == 0
    _same_results(ref, out)


def test_kill_while_committing_a_round_is_repaired_from_its_chunk(reference, tmp_path):
    """A round written to chunks/ whose commit to the optimiser storage stopped half way (2 of its 4
    trials in optuna.db): --resume takes the round's values from its chunk, commits the missing trials
    and goes on to the same results."""
    path, ref = reference
    out = tmp_path / "half"
    out.mkdir()
    for name in ("study.yaml", "study.source.yaml"):
        shutil.copy(ref / name, out / name)
    (out / "chunks").mkdir()
    for f in (ref / "chunks").iterdir():
        if f.name.endswith(("000000.parquet", "000000.npz", "000001.parquet", "000001.npz")):
            shutil.copy(f, out / "chunks" / f.name)
    m = json.loads((ref / "manifest.json").read_text())
    m.update(complete=False, chunks_done=1, rounds=m["rounds"][:1])
    for k in ("optimum", "importances", "trial_counts"):
        m.pop(k)
    (out / "manifest.json").write_text(json.dumps(m))
    shutil.copy(ref / "optuna.db", out / "optuna.db")
    con = sqlite3.connect(out / "optuna.db")
    # the storage as a kill after the second trial of round 1 leaves it (Optuna cannot delete trials)
    ids = [r[0] for r in con.execute("select trial_id from trials where number >= 6")]
    for table in ("trial_params", "trial_values", "trial_user_attributes", "trial_system_attributes",
                  "trial_intermediate_values", "trial_heartbeats"):
        con.execute(f"delete from {table} where trial_id in ({','.join(map(str, ids))})")
    con.execute("delete from trials where number >= 6")
    con.commit()
    con.close()
    assert len(_db_trials(out)) == 6
    assert run_inprocess(path, out, resume=True) == 0
    _same_results(ref, out)
    # round 1 was not integrated again: its values came from its chunk
    rounds = json.loads((out / "manifest.json").read_text())["rounds"]
    assert [r["round"] for r in rounds] == [0, 2, 3, 4]


def test_nsga2_cmaes_and_random_run_and_repeat_from_their_seed(tmp_path):
    """NSGA-II, CMA-ES (one objective, its categorical variable sampled independently) and random
    sampling: two runs with the same seed give the same trials; a different seed gives other trials."""
    for kind in ("nsga2", "cmaes", "random"):
        d = yaml.safe_load(yaml.safe_dump(ROBUST))
        d["optimize"].update(trials=8, sampler={"kind": kind, "seed": 3})
        d["optimize"]["evaluate"] = {"grid": {"speed_rpm": [10000, 12000]}}
        if kind == "cmaes":
            d["optimize"]["objectives"] = d["optimize"]["objectives"][:1]
            d["optimize"]["constraints"] = []
        tables = []
        for seed, name in ((3, "a"), (3, "b"), (4, "c")):
            d["optimize"]["sampler"]["seed"] = seed
            p = write_study(tmp_path / f"{kind}_{name}.yaml", d)
            assert run_inprocess(p, tmp_path / f"{kind}_{name}") == 0
            tables.append(pd.read_parquet(tmp_path / f"{kind}_{name}" / "trials.parquet"))
        pd.testing.assert_frame_equal(tables[0], tables[1])
        assert not np.allclose(tables[0]["stagger"], tables[2]["stagger"])


def test_report_adds_history_pareto_front_and_importances(reference):
    from herringbone.sinks.report import write_report

    _, out = reference
    page = write_report(out)
    text = page.read_text()
    for name in ("optimization_history.png", "pareto_front.png", "param_importances.png"):
        assert (page.parent / name).exists(), name
        assert name in text
    assert "herringbone view paper2016" in text


@pytest.mark.slow
@pytest.mark.dask
def test_rounds_spread_over_two_dask_workers_give_the_same_trials(reference, tmp_path):
    """--workers 2: each round's inner variants split over two worker processes (one ensemble call
    each) give the same trials, values and optimum as the local run, bit for bit."""
    pytest.importorskip("distributed")
    path, ref = reference
    out = tmp_path / "dask"
    assert run_inprocess(path, out, workers=2) == 0
    _same_results(ref, out)
    rounds = json.loads((out / "manifest.json").read_text())["rounds"]
    assert all(r["workers"] == 2 and r["cpu_s"] > 0 for r in rounds)


def test_a_design_that_is_no_gear_set_is_a_failed_trial_with_its_reason(tmp_path):
    """Five planets cannot be equally spaced on 23 + 109 teeth: such trials fail (state FAIL in the table
    and in Optuna's storage, the reason in detail), the others run; a round of only such designs has no
    inner rows and the run still finishes, with no optimum."""
    from herringbone.sinks.report import write_report

    for levels, name in (([3, 5], "mixed"), ([5], "none")):
        d = yaml.safe_load(yaml.safe_dump(ROBUST))
        d["optimize"].update(trials=6, trials_per_round=3, sampler={"kind": "random", "seed": 3},
                             variables={"stagger": {"uniform": [0, 1]}, "n_planets": levels},
                             evaluate={"grid": {"speed_rpm": [10000, 12000]}})
        out = tmp_path / name
        assert run_inprocess(write_study(tmp_path / f"{name}.yaml", d), out) == 0
        trials = pd.read_parquet(out / "trials.parquet")
        five = trials["n_planets"] == 5
        assert five.any()
        assert (trials.loc[five, "state"] == "FAIL").all()
        assert trials.loc[five, "detail"].str.contains("5 planets cannot be equally spaced").all()
        assert (trials.loc[~five, "state"] == "COMPLETE").all()
        states = {n: s for n, s, *_ in _db_trials(out)}
        assert all((states[int(n)] == "FAIL") == f for n, f in zip(trials["trial"], five))
        optimum = json.loads((out / "manifest.json").read_text())["optimum"]
        assert (optimum["kind"] == "none") == (name == "none")
        assert write_report(out).exists()
