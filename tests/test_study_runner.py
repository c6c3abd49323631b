"""The study runner: results layout, chunking, sweeps, divergence, report, resume after kill -9, Ctrl-C.

Small studies of the paper's set (steps_per_period 64, short transients). The resume and interrupt tests
use real subprocesses of the console script; the rest run in this process where they can.
"""

from __future__ import annotations

import json
import random
import re
import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from study_helpers import (
    assert_arrays_identical,
    assert_frames_identical,
    assert_results_identical,
    cli,
    load_npz,
    one_line,
    popen,
    run_inprocess,
    study_dict,
    wait_for,
    write_study,
)

import herringbone.results
from herringbone.study.designs import design_table
from herringbone.study.execute import run_chunk
from herringbone.study.schema import load_study

pytestmark = pytest.mark.slow

MESHES = [f"{k}{p}{s}" for k in ("sp", "rp") for p in (1, 2, 3) for s in ("L", "R")]


# ------------------------------------------------------------------------------- layout, via the CLI
def layout_study() -> dict:
    return study_dict("layout", {"speed_rpm": [6000, 11600],
                                 "helix_angle_deg": [16, "beta0_sp", "beta0_rp"],
                                 "waveform": ["trapezoid", "sinusoid"]},
                      solver={"chunk_variants": 1},
                      outputs={"time_series": {"rows": [0, 7], "decimate": 4}})


@pytest.fixture(scope="module")
def layout_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("layout")
    path = write_study(root / "layout.yaml", layout_study())
    out = root / "out"
    proc = cli("run", path, "--out", out, timeout=900)
    assert proc.returncode == 0, proc.stderr
    return path, out, proc


def test_results_directory_layout(layout_run):
    path, out, proc = layout_run
    study = load_study(path)
    n = 12
    for name in ("manifest.json", "study.yaml", "variants.parquet", "summary.parquet", "arrays.npz",
                 "time_series.npz", "report/index.html"):
        assert (out / name).exists(), name
    chunks = sorted(p.name for p in (out / "chunks").iterdir() if not p.name.startswith("."))
    assert chunks == sorted([f"{i:06d}.npz" for i in range(n)] + [f"{i:06d}.parquet" for i in range(n)])
    # plain log lines (not a terminal), ending with the summary line
    assert re.search(r"done: 12 variants \(12 ok, 0 diverged, 0 failed\)", proc.stderr)
    assert "12/12 variants done" in proc.stderr

    resolved = yaml.safe_load((out / "study.yaml").read_text())
    assert resolved == json.loads(json.dumps(study.resolved()))
    assert resolved["solver"]["precision"] == "f64" and resolved["solver"]["initial_state"] == "static"
    assert resolved["outputs"]["harmonics"] == 8 and resolved["base_parameters"]["z_ring"] == 109
    assert (out / "study.source.yaml").read_text() == path.read_text()

    m = json.loads((out / "manifest.json").read_text())
    assert m["schema"] == 1 and m["complete"] is True
    assert m["fingerprint"] == study.fingerprint()
    assert "seed" in m and m["seed"] is None            # full factorial: no seed
    assert m["n_variants"] == n and m["n_chunks"] == n and m["chunks_done"] == n
    assert m["counts"] == {"ok": n, "diverged": 0, "failed": 0}
    for pkg in ("python", "herringbone", "taichi", "numpy", "scipy", "pyarrow", "pandas"):
        assert pkg in m["versions"], pkg
    assert "git_revision" in m and m["timings"]["compute_s"] > 0

    variants = pd.read_parquet(out / "variants.parquet")
    assert variants["variant"].tolist() == list(range(n))
    assert variants["helix_angle_deg"].astype(str).tolist() == [str(r["helix_angle_deg"]) for r in design_table(study)]


def test_summary_columns_and_arrays(layout_run):
    path, out, _ = layout_run
    study = load_study(path)
    rows = design_table(study)
    s = pd.read_parquet(out / "summary.parquet")
    n = len(rows)
    assert s["variant"].tolist() == list(range(n))
    # factor values (the named helix levels resolved, their labels kept)
    assert s["speed_rpm"].tolist() == [float(r["speed_rpm"]) for r in rows]
    assert s["waveform"].tolist() == [r["waveform"] for r in rows]
    assert s["helix_angle_level"].tolist() == [r["helix_angle_deg"] if isinstance(r["helix_angle_deg"], str)
                                               else f"{r['helix_angle_deg']:g}" for r in rows]
    derived = ["eps_alpha_sp", "eps_alpha_rp", "eps_beta", "beta_b_deg", "beta0_deg_sp", "beta0_deg_rp",
               "beta0_paper_deg_sp", "beta0_paper_deg_rp", "case_sp", "case_rp", "sw_phase_deg_sp",
               "sw_phase_deg_rp", "mesh_frequency_hz"]
    per_kind = [f"{m}_{k}" for m in ("kv_max", "kv_peak_mean", "kv_mean", "kv_rms", "kv_min", "kv_back_max",
                                     "dpp_um", "sep_frac", "back_frac") for k in ("sp", "rp")]
    per_mesh = [f"{m}_{mesh}" for m in ("kv_max", "kv_min", "dpp_um", "sep_frac") for mesh in MESHES]
    for c in derived + per_kind + per_mesh + ["period", "regime", "dynamics", "status", "status_detail"]:
        assert c in s.columns, c
    assert (s["status"] == "ok").all()
    assert np.all(np.isfinite(s[per_kind].to_numpy(dtype=float)))
    # mean Kv ~ 1 in a bounded steady state (docs/model.md section 5), the per-kind max is the max over the meshes
    assert np.allclose(s["kv_mean_sp"], 1.0, atol=0.05)
    np.testing.assert_array_equal(s["kv_max_sp"], s[[f"kv_max_{m}" for m in MESHES[:6]]].max(axis=1))
    # the named helix angles sit exactly on case 2 of their mesh
    sp = s[s["helix_angle_level"] == "beta0_sp"]
    rp = s[s["helix_angle_level"] == "beta0_rp"]
    assert len(sp) == len(rp) == 4
    assert (sp["case_sp"] == 2).all() and (sp["case_rp"] != 2).all()
    assert (rp["case_rp"] == 2).all() and (rp["case_sp"] != 2).all()
    assert (s[s["helix_angle_level"] == "16"][["case_sp", "case_rp"]] == 1).all().all()
    np.testing.assert_allclose(sp["helix_angle_deg"], sp["beta0_deg_sp"], rtol=1e-12)

    arrays = load_npz(out / "arrays.npz")
    P, m = 12, 12
    assert arrays["variant"].tolist() == list(range(n))
    assert arrays["poincare_defl_um"].shape == (n, P, m)
    assert arrays["poincare_rate_mm_s"].shape == (n, P, m)
    assert arrays["harmonics_um"].shape == (n, m, 8, 4)
    assert arrays["final_q_m"].shape == (n, 3 * 2 + 2 + 1) == arrays["final_qd_m_s"].shape
    for k, a in arrays.items():
        if k != "variant":
            assert a.dtype == np.float64 and np.all(np.isfinite(a)), k


def test_results_open_and_time_series_rows(layout_run):
    _, out, _ = layout_run
    res = herringbone.results.open(out)
    assert res.complete
    assert_frames_identical(res.summary, pd.read_parquet(out / "summary.parquet"))
    assert_arrays_identical(res.arrays, load_npz(out / "arrays.npz"))
    assert res.time_series_variants() == [0, 7]
    samples = 12 * 64 // 4
    for v in (0, 7):
        ts = res.time_series(v)
        assert sorted(ts) == ["delta_um", "force_n", "kv", "t_s"]
        assert ts["t_s"].shape == (samples,)
        for k in ("delta_um", "force_n", "kv"):
            assert ts[k].shape == (samples, 12), k
        assert np.all(np.diff(ts["t_s"]) > 0)
        # the stored series agrees with the summary's peak Kv (sampled, so not above it)
        assert ts["kv"][:, :6].max() <= res.row(v)["kv_max_sp"] + 1e-9
    for v in (1, 6, 11):
        with pytest.raises(KeyError):
            res.time_series(v)
    keys = load_npz(out / "time_series.npz")
    assert {int(k[2:9]) for k in keys} == {0, 7}
    assert res.mesh_names() == MESHES


def test_report_command_writes_page_and_pngs(layout_run, tmp_path):
    _, out, _ = layout_run
    d = tmp_path / "copy"
    shutil.copytree(out, d)
    shutil.rmtree(d / "report")
    proc = cli("report", d, timeout=200)
    assert proc.returncode == 0, proc.stderr
    page = d / "report" / "index.html"
    assert proc.stdout.strip() == str(page)
    text = page.read_text()
    imgs = re.findall(r"<img src='([^']+)'", text)
    for name in ("kv_vs_speed.png", "tw_vs_sw.png", "bifurcation.png", "helix_map.png", "campbell.png"):
        assert name in imgs, name
    for name in imgs:
        png = d / "report" / name
        assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert "12 variants (12 ok" in text


def test_report_of_a_missing_directory_is_one_line(tmp_path):
    proc = cli("report", tmp_path / "nothing", timeout=60)
    assert proc.returncode == 2
    assert "no such results directory" in one_line(proc.stderr)


def test_chunking_does_not_change_results(layout_run, tmp_path):
    path, out, _ = layout_run
    data = layout_study()
    data["solver"]["chunk_variants"] = 7
    p7 = write_study(tmp_path / "seven.yaml", data)
    assert run_inprocess(p7, tmp_path / "seven") == 0
    assert json.loads((tmp_path / "seven" / "manifest.json").read_text())["n_chunks"] == 2
    assert_results_identical(out, tmp_path / "seven")


# ------------------------------------------------------------------------------ refusals, via the CLI
def test_existing_complete_directory_needs_resume_or_restart(layout_run, tmp_path):
    path, out, _ = layout_run
    d = tmp_path / "again"
    shutil.copytree(out, d)
    before = (d / "summary.parquet").read_bytes()
    proc = cli("run", path, "--out", d, "--no-report", timeout=120)
    assert proc.returncode == 2
    line = one_line(proc.stderr)
    assert str(path) in line and "already holds the complete results" in line and "--restart" in line
    assert (d / "summary.parquet").read_bytes() == before
    # --resume on a complete run has nothing to do and changes no result
    proc = cli("run", path, "--out", d, "--resume", "--no-report", timeout=200)
    assert proc.returncode == 0, proc.stderr
    assert_results_identical(out, d)


def test_changed_study_refuses_to_resume_unless_restart(layout_run, tmp_path):
    _, out, _ = layout_run
    d = tmp_path / "changed"
    shutil.copytree(out, d)
    before = sorted(p.name for p in d.rglob("*"))
    data = layout_study()
    data["factors"] = {"speed_rpm": [6000, 11600]}
    data["outputs"] = {}
    changed = write_study(tmp_path / "changed.yaml", data)
    for flags in (["--resume"], []):
        proc = cli("run", changed, "--out", d, *flags, "--no-report", timeout=120)
        assert proc.returncode == 2, proc.stderr
        line = one_line(proc.stderr)
        assert "different study" in line and "--restart" in line and str(changed) in line
    assert sorted(p.name for p in d.rglob("*")) == before
    proc = cli("run", changed, "--out", d, "--restart", "--no-report", timeout=200)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((d / "manifest.json").read_text())
    assert m["fingerprint"] == load_study(changed).fingerprint() and m["n_variants"] == 2
    assert not (d / "time_series.npz").exists() and not (d / "report").exists()
    assert pd.read_parquet(d / "summary.parquet")["speed_rpm"].tolist() == [6000.0, 11600.0]


def test_out_directory_that_is_not_results_is_refused(tmp_path):
    p = write_study(tmp_path / "s.yaml", study_dict("foreign", {"speed_rpm": [6000]}))
    d = tmp_path / "foreign"
    d.mkdir()
    (d / "notes.txt").write_text("mine")
    proc = cli("run", p, "--out", d, timeout=120)
    assert proc.returncode == 2
    assert "not a herringbone results directory" in one_line(proc.stderr)
    assert sorted(x.name for x in d.iterdir()) == ["notes.txt"]


# -------------------------------------------------------------------------------- sweeps, in process
def sweep_study(direction="both", chunk=2) -> dict:
    return study_dict("sweep", {"speed_rpm": [9000, 10000, 11000, 12000], "backlash_um": [0, 10]},
                      set={"torque_nm": 600}, sweep={"factor": "speed_rpm", "direction": direction},
                      solver={"chunk_variants": chunk})


@pytest.fixture(scope="module")
def sweep_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    p = write_study(root / "sweep.yaml", sweep_study())
    assert run_inprocess(p, root / "out") == 0
    return p, root / "out"


def test_sweep_runs_both_branches_and_continues_the_state(sweep_run):
    p, out = sweep_run
    study = load_study(p)
    s = pd.read_parquet(out / "summary.parquet")
    assert len(s) == 16
    assert s["sweep_direction"].tolist() == ["up"] * 8 + ["down"] * 8
    assert (s["status"] == "ok").all()
    for (direction, b), sub in s.groupby(["sweep_direction", "backlash_um"]):
        sub = sub.sort_values("speed_rpm", ascending=(direction == "up"))
        # the first level starts from the static equilibrium, every later one from its neighbour
        assert sub["initial_state"].tolist() == ["static"] + ["previous"] * 3, (direction, b)
        assert sub["speed_rpm"].tolist() == ([9000.0, 10000.0, 11000.0, 12000.0] if direction == "up"
                                             else [12000.0, 11000.0, 10000.0, 9000.0])
    arrays = load_npz(out / "arrays.npz")
    # recompute two steps of one branch by hand: the same bits
    up10 = s[(s["sweep_direction"] == "up") & (s["backlash_um"] == 10)].sort_values("speed_rpm")
    v0, v1 = int(up10["variant"].iloc[0]), int(up10["variant"].iloc[1])
    first = run_chunk(study, [v0])
    assert first.frame["kv_max_sp"].to_numpy().tobytes() == s.loc[v0, ["kv_max_sp"]].to_numpy(float).tobytes()
    assert np.array_equal(first.arrays["final_q_m"][0], arrays["final_q_m"][v0])
    n = arrays["final_q_m"].shape[1]
    init = [(arrays["final_q_m"][v0][:n].copy(), arrays["final_qd_m_s"][v0][:n].copy())]
    second = run_chunk(study, [v1], init)
    assert second.frame["initial_state"].iloc[0] == "previous"
    for c in ("kv_max_sp", "kv_max_rp", "dpp_um_sp", "kv_min_rp"):
        assert second.frame[c].iloc[0] == s.loc[v1, c], c
    assert np.array_equal(second.arrays["poincare_defl_um"][0], arrays["poincare_defl_um"][v1])
    # a continued point differs from a fresh start at the same speed (the state was really carried over)
    fresh = run_chunk(study, [v1])
    assert not np.array_equal(fresh.arrays["poincare_defl_um"][0], arrays["poincare_defl_um"][v1])


def test_sweep_chunking_does_not_change_results(sweep_run, tmp_path):
    _, out = sweep_run
    p = write_study(tmp_path / "sweep1.yaml", sweep_study(chunk=1))
    assert run_inprocess(p, tmp_path / "one") == 0
    assert_results_identical(out, tmp_path / "one")


def test_sweep_down_only(tmp_path):
    p = write_study(tmp_path / "down.yaml", sweep_study(direction="down", chunk=8))
    assert run_inprocess(p, tmp_path / "down") == 0
    s = pd.read_parquet(tmp_path / "down" / "summary.parquet")
    assert len(s) == 8 and (s["sweep_direction"] == "down").all()
    top = s[s["speed_rpm"] == 12000.0]
    assert (top["initial_state"] == "static").all()
    assert (s[s["speed_rpm"] < 12000.0]["initial_state"] == "previous").all()


# ---------------------------------------------------------------------------- divergence, in process
def test_diverging_variant_is_marked_and_isolated(tmp_path):
    """Undamped, linear (no backlash) at the global resonance with a 1 mm transmission error: the
    response grows without bound. It shares a chunk with healthy variants, which are unaffected."""
    common = dict(set={"damping_ratio_mesh": 0.0, "damping_ratio_twist": 0.0, "backlash_um": 0.0},
                  solver={"chunk_variants": 4})
    with_bad = write_study(tmp_path / "bad.yaml", study_dict(
        "div", {"speed_rpm": [6000, 11600], "te_amplitude_um": [0, 1000]}, **common))
    without = write_study(tmp_path / "good.yaml", study_dict(
        "div", {"speed_rpm": [6000, 11600], "te_amplitude_um": [0]}, **common))
    assert run_inprocess(with_bad, tmp_path / "A") == 0
    assert run_inprocess(without, tmp_path / "B") == 0
    a = herringbone.results.open(tmp_path / "A")
    b = herringbone.results.open(tmp_path / "B")
    s = a.summary
    bad = s[(s["speed_rpm"] == 11600.0) & (s["te_amplitude_um"] == 1000.0)]
    assert bad["status"].tolist() == ["diverged"]
    assert np.isfinite(bad["diverged_at_s"].iloc[0]) and bad["diverged_at_s"].iloc[0] > 0
    assert isinstance(bad["status_detail"].iloc[0], str) and bad["status_detail"].iloc[0]
    assert a.manifest["counts"] == {"ok": 3, "diverged": 1, "failed": 0}
    others = s[s["variant"] != int(bad["variant"].iloc[0])]
    assert (others["status"] == "ok").all()
    # the te = 0 rows equal the run without the diverging variant, bit for bit
    zero = s[s["te_amplitude_um"] == 0.0].reset_index(drop=True)
    va = zero["variant"].to_numpy()
    assert_frames_identical(zero, b.summary, ignore=("variant",))
    pos = {int(v): k for k, v in enumerate(a.arrays["variant"])}
    for k in ("poincare_defl_um", "harmonics_um", "final_q_m"):
        got = a.arrays[k][[pos[int(v)] for v in va]]
        assert got.tobytes() == b.arrays[k].tobytes(), k


# ----------------------------------------------------------------------- sampling designs, in process
def test_lhs_study_stores_its_seed(tmp_path):
    p = write_study(tmp_path / "lhs.yaml", study_dict(
        "lhs", {"speed_rpm": {"uniform": [5000, 9000]}, "backlash_um": {"uniform": [0, 10]}},
        design={"lhs": {"n": 3, "seed": 42}}))
    assert run_inprocess(p, tmp_path / "out") == 0
    m = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert m["seed"] == 42 and m["design"] == "lhs" and m["counts"]["ok"] == 3
    assert yaml.safe_load((tmp_path / "out" / "study.yaml").read_text())["design"] == {"lhs": {"n": 3, "seed": 42}}
    s = pd.read_parquet(tmp_path / "out" / "summary.parquet")
    rows = design_table(load_study(p))
    assert s["speed_rpm"].tolist() == [r["speed_rpm"] for r in rows]


def test_sensitivity_study_reports_indices(tmp_path):
    p = write_study(tmp_path / "sens.yaml", study_dict(
        "sens", {"speed_rpm": {"uniform": [5000, 9000]}, "torque_nm": {"uniform": [800, 1600]}},
        design={"sensitivity": {"n": 8, "seed": 1, "outputs": ["kv_max_sp"], "bootstrap": 20}}))
    assert run_inprocess(p, tmp_path / "out") == 0
    m = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert m["n_variants"] == 8 * 4
    sens = m["sensitivity"]["kv_max_sp"]
    assert set(sens) == {"speed_rpm", "torque_nm", "_n_used"} and sens["_n_used"] == 8
    for f in ("speed_rpm", "torque_nm"):
        assert set(sens[f]) == {"S1", "ST", "S1_lo", "S1_hi", "ST_lo", "ST_hi"}
    s = pd.read_parquet(tmp_path / "out" / "summary.parquet")
    assert s["sample_block"].tolist() == ["A"] * 8 + ["B"] * 8 + ["AB1"] * 8 + ["AB2"] * 8


# --------------------------------------------------------------------- resume after kill -9, Ctrl-C
def resume_study() -> dict:
    """16 variants in 8 chunks of about a second each."""
    return study_dict("resume", {"speed_rpm": [5000, 6000, 7000, 8000, 9000, 10000, 11000, 12000],
                                 "backlash_um": [0, 10]},
                      solver={"chunk_variants": 2, "transient_periods": 10000, "record_periods": 24},
                      outputs={"time_series": {"rows": [3, 12], "decimate": 8}})


@pytest.fixture(scope="module")
def resume_reference(tmp_path_factory):
    root = tmp_path_factory.mktemp("resume")
    p = write_study(root / "resume.yaml", resume_study())
    proc = cli("run", p, "--out", root / "A", "--no-report", timeout=900)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((root / "A" / "manifest.json").read_text())
    assert m["n_chunks"] == 8
    per_chunk = m["timings"]["compute_s"] / m["n_chunks"]
    return p, root / "A", per_chunk


def _done_chunks(d: Path) -> int:
    return len(list((d / "chunks").glob("[0-9]*.parquet"))) if (d / "chunks").exists() else 0


def test_resume_after_kill_9_at_a_random_moment_is_bit_identical(resume_reference, tmp_path):
    p, ref, per_chunk = resume_reference
    rng = random.Random(20261213)
    B = tmp_path / "B"
    kills = 0
    for attempt in range(2):           # killed during the first run, and again during the first resume
        args = ["run", p, "--out", B, "--no-report"] + (["--resume"] if attempt else [])
        before = _done_chunks(B)
        proc = popen(*args)
        wait_for(B / "chunks" / f"{before:06d}.parquet", proc)
        time.sleep(rng.uniform(0.0, 2.5 * per_chunk))
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            kills += 1
        proc.communicate(timeout=600)
        if attempt == 0:
            assert proc.returncode == -signal.SIGKILL, "the first run ended before the kill"
            m = json.loads((B / "manifest.json").read_text())
            assert not m["complete"] and not (B / "summary.parquet").exists()
            partial = herringbone.results.open(B)          # an unfinished run is readable
            assert not partial.complete and len(partial.summary) == 2 * _done_chunks(B)
            assert 1 <= _done_chunks(B) < 8
    assert kills >= 1
    proc = cli("run", p, "--out", B, "--resume", "--no-report", timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert "resuming:" in proc.stderr
    m = json.loads((B / "manifest.json").read_text())
    assert m["complete"] and m["chunks_done"] == 8 and m["counts"]["ok"] == 16
    assert_results_identical(ref, B)
    # the merged results also match chunk for chunk
    for i in range(8):
        assert_arrays_identical(load_npz(ref / "chunks" / f"{i:06d}.npz"), load_npz(B / "chunks" / f"{i:06d}.npz"))


def test_sigint_stops_after_the_chunk_in_flight_and_resume_completes(resume_reference, tmp_path):
    p, ref, _ = resume_reference
    B = tmp_path / "B"
    proc = popen("run", p, "--out", B, "--no-report")
    wait_for(B / "chunks" / "000000.parquet", proc)
    proc.send_signal(signal.SIGINT)
    at_signal = _done_chunks(B)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert "stopping after the chunk in flight" in err
    assert "--resume" in err and f"--out {B}" in err
    done = _done_chunks(B)
    assert at_signal <= done <= at_signal + 1 and done < 8
    m = json.loads((B / "manifest.json").read_text())
    assert not m["complete"] and m["chunks_done"] == done
    assert re.search(rf"stopped: {done} of 8 chunks", err)
    proc = cli("run", p, "--out", B, "--resume", "--no-report", timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert f"resuming: {done} of 8 chunks already done" in proc.stderr
    assert_results_identical(ref, B)


def test_mixed_model_study_killed_then_resumed_is_bit_identical(tmp_path):
    """The translational model's chunks (their support, bearing and orbit columns, the state columns of
    their time series) survive a kill -9 and a resume like the rotational ones: the resumed run of a
    study with both models gives the bits of an uninterrupted one."""
    p = write_study(tmp_path / "mixed.yaml", study_dict(
        "mixed-resume", {"model": ["rotational", "translational"], "speed_rpm": [6000, 8000, 10000, 12000]},
        solver={"chunk_variants": 1, "transient_periods": 1500},
        outputs={"time_series": {"rows": [1, 6], "decimate": 8}}))
    A = tmp_path / "A"
    proc = cli("run", p, "--out", A, "--no-report", timeout=900)
    assert proc.returncode == 0, proc.stderr
    s = pd.read_parquet(A / "summary.parquet")
    assert sorted(s["model"].unique()) == ["rotational", "translational"]
    assert s.loc[s["model"] == "translational", "k_gamma_dyn_rp"].notna().all()
    B = tmp_path / "B"
    proc = popen("run", p, "--out", B, "--no-report")
    wait_for(B / "chunks" / "000000.parquet", proc)
    if proc.poll() is None:
        proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=600)
    assert proc.returncode == -signal.SIGKILL, "the first run ended before the kill"
    assert 1 <= _done_chunks(B) < 8
    proc = cli("run", p, "--out", B, "--resume", "--no-report", timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert "resuming:" in proc.stderr
    assert_results_identical(A, B)


def test_resume_counts_chunks_from_the_files(tmp_path):
    """A kill between a chunk's files and the manifest update: the resumed manifest counts the files."""
    p = write_study(tmp_path / "s.yaml", study_dict("count", {"speed_rpm": [6000, 8000]},
                                                     solver={"chunk_variants": 1}))
    d = tmp_path / "out"
    assert run_inprocess(p, d) == 0
    m = json.loads((d / "manifest.json").read_text())
    m.update(complete=False, chunks_done=1)          # as if killed before the second manifest write
    (d / "manifest.json").write_text(json.dumps(m))
    (d / "summary.parquet").unlink()
    assert run_inprocess(p, d, resume=True) == 0
    m = json.loads((d / "manifest.json").read_text())
    assert m["complete"] and m["chunks_done"] == 2 and m["counts"]["ok"] == 2
