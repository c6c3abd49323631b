"""The results directory as the runner leaves it: an interrupted orbit study is readable, the convergence
probe refines each probe from its own steps, and one run at a time holds the directory (real processes)."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
from study_helpers import cli, one_line, popen, run_inprocess, study_dict, wait_for, write_study

import herringbone.results
from herringbone.errors import InputError
from herringbone.results.store import ResultsDir
from herringbone.study.runner import run_study
from herringbone.study.schema import study_from_mapping

pytestmark = pytest.mark.slow


class _InterruptAfterFirstChunk(io.StringIO):
    """A progress stream that sends this process SIGINT when the first chunk is reported, as a user's
    Ctrl-C would arrive: the runner stops after that chunk and leaves an unfinished results directory."""

    def write(self, text):
        if "variants done" in text and not getattr(self, "sent", False):
            self.sent = True
            os.kill(os.getpid(), signal.SIGINT)
        return super().write(text)


def test_interrupted_continuation_study_is_readable(tmp_path):
    """An unfinished continuation run holds chunks/NNNNNN.parquet next to chunks/branches_NNNNNN.parquet;
    reading it merges the summaries of the done chunks only (the branch tables are not summaries: they
    used to be read as such and the open failed on a missing branches_NNNNNN.npz)."""
    study = study_from_mapping({
        "schema": 1, "name": "orbits-interrupted", "gearset": "paper2016", "set": {"torque_nm": 400},
        "factors": {"damping_ratio_mesh": [0.02, 0.05], "speed_rpm": {"linspace": [9000, 10000, 2]}},
        "sweep": {"factor": "speed_rpm", "direction": "up"},
        "solver": {"method": "continuation", "continuation_step_rpm": 250, "chunk_variants": 2}})
    out = tmp_path / "out"
    assert run_study(study, out, stream=_InterruptAfterFirstChunk()) == 130
    names = sorted(p.name for p in (out / "chunks").iterdir())
    assert "000000.parquet" in names and "branches_000000.parquet" in names and "000001.parquet" not in names
    res = herringbone.results.open(out)
    assert not res.complete
    assert sorted(res.summary["variant"]) == [0, 1]                # the first branch: its two speeds
    assert list(res.arrays["variant"]) == [0, 1]
    assert res.summary["orbit_converged"].notna().all()
    assert set(ResultsDir(out).merge_table("branches")["speed_rpm"].round()) >= {9000.0}


def test_convergence_probe_refines_each_variant_from_its_own_steps(tmp_path):
    """A study that varies steps_per_period: each probe of the convergence check is run at its own steps
    per period and at twice that (the probe used to take the first variant's settings for all)."""
    p = write_study(tmp_path / "s.yaml", study_dict("probe-steps", {"steps_per_period": [64, 96]},
                                                     solver={"convergence_check": True}))
    out = tmp_path / "out"
    assert run_inprocess(p, out) == 0
    conv = json.loads((out / "manifest.json").read_text())["convergence"]
    assert conv["variants"] == [0, 1]
    assert [r["steps_per_period"] for r in conv["table"]] == [64, 96]
    assert [r["steps_refined"] for r in conv["table"]] == [128, 192]
    assert conv["max_rel_change"] < 1e-2


def test_stale_lock_of_a_dead_run_is_taken_over(tmp_path):
    """A lock file left by a run that died (its pid no longer exists, so no process holds the flock) does
    not block the next run; the lock file then names the pid of the run holding it."""
    p = write_study(tmp_path / "s.yaml", study_dict("stale", {"speed_rpm": [6000]}))
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    (out / ".lock").write_text(f"{dead}\n")
    assert run_inprocess(p, out) == 0
    assert json.loads((out / "manifest.json").read_text())["complete"]
    with ResultsDir(out).lock():
        assert (out / ".lock").read_text().strip() == str(os.getpid())
        with pytest.raises(InputError, match=rf"pid {os.getpid()}\)"):
            ResultsDir(out).lock()


def test_second_run_on_a_live_results_directory_is_refused(tmp_path):
    """Two `herringbone run` on the same --out: while the first one runs, a second (and a --resume) exits
    with status 2 and one line naming the first one's pid, and writes nothing; once the first is killed
    (SIGKILL: its lock file stays, with its pid), --resume takes the lock over and completes the study.
    The first run is paused (SIGSTOP) after its first chunk, so it is alive for as long as the check takes."""
    p = write_study(tmp_path / "s.yaml", study_dict(
        "locked", {"speed_rpm": {"linspace": [5000, 9000, 12]}}, solver={"chunk_variants": 1}))
    out = tmp_path / "out"
    first = popen("run", p, "--out", out, "--no-report")
    try:
        wait_for(out / "chunks" / "000000.parquet", first)
        first.send_signal(signal.SIGSTOP)
        before = {q.name: q.stat().st_mtime_ns for q in out.iterdir() if q.is_file()}
        for extra in ([], ["--resume"]):
            proc = cli("run", p, "--out", out, "--no-report", *extra)
            assert proc.returncode == 2, proc.stderr
            line = one_line(proc.stderr)
            assert f"(pid {first.pid})" in line and str(out) in line, line
        after = {q.name: q.stat().st_mtime_ns for q in out.iterdir() if q.is_file()}
        assert {k: v for k, v in after.items() if k in ("study.yaml", "study.source.yaml", "variants.parquet")} \
            == {k: v for k, v in before.items() if k in ("study.yaml", "study.source.yaml", "variants.parquet")}
        assert first.poll() is None, "the first run ended before the second was tried"
        assert not (out / "summary.parquet").exists()
    finally:
        first.send_signal(signal.SIGKILL)
        first.communicate(timeout=60)
    assert (out / ".lock").read_text().strip() == str(first.pid)       # a stale lock, left by the kill
    proc = cli("run", p, "--out", out, "--no-report", "--resume", timeout=900)
    assert proc.returncode == 0, proc.stderr
    m = json.loads((out / "manifest.json").read_text())
    assert m["complete"] and m["counts"]["ok"] == 12
    s = herringbone.results.open(out).summary
    assert np.array_equal(s["variant"].to_numpy(), np.arange(12))
