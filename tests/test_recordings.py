"""Rerun recordings (issue 5): the .rrd written by ``herringbone run --rerun save`` and rebuilt by
``herringbone record DIR`` is read back with rerun's own reader (``rerun.chunk.RrdReader``) and checked
against summary.parquet and the npz arrays: entity paths, timeline lengths, values to the stored precision
(float64 series stay float64; Points2D positions are float32 by rerun's type), the blueprint, the metadata.
"""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import herringbone_exe

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402
from rrd_helpers import read  # noqa: E402

pytestmark = pytest.mark.slow

TINY = """\
schema: 1
name: tiny-recording
gearset: paper2016
factors:
  speed_rpm: {linspace: [4000, 14000, 3]}
  waveform: [trapezoid, sinusoid]
design: full_factorial
solver: {transient_periods: 30, record_periods: 12, steps_per_period: 64}
outputs: {poincare_points: 12, harmonics: 4, subharmonics: 2, time_series: {rows: [0, 3], decimate: 2}}
"""
RECORDED = (0, 3)


def run(*args, env=None, check=True):
    p = subprocess.run([herringbone_exe(), *args], capture_output=True, text=True, timeout=300, env=env)
    if check:
        assert p.returncode == 0, p.stderr
    return p


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    """A 6-variant study run once with ``--rerun save`` (the recording written after the run)."""
    base = tmp_path_factory.mktemp("rec")
    study = base / "tiny.yaml"
    study.write_text(TINY)
    out = base / "out"
    p = run("run", str(study), "--out", str(out), "--no-report", "--rerun", "save")
    assert "recording:" in p.stderr
    return out


@pytest.fixture(scope="module")
def res(study_dir):
    import herringbone.results

    return herringbone.results.open(study_dir)


def column(entity: dict, name: str, sort_by: str | None = None):
    import pyarrow as pa

    table = pa.Table.from_batches(entity["batches"])
    if sort_by is not None:
        table = table.sort_by(sort_by)
    return table.column(name).to_pylist()


def nanos(entity: dict, name: str, sort_by: str) -> np.ndarray:
    """A duration timeline as int64 nanoseconds (to_pylist would round to microseconds)."""
    import pyarrow as pa

    table = pa.Table.from_batches(entity["batches"]).sort_by(sort_by)
    return np.asarray(table.column(name).combine_chunks().cast(pa.int64()))


@pytest.fixture(scope="module")
def rec(study_dir):
    return read(study_dir / "recording.rrd")


def test_run_writes_recording_with_blueprint_and_metadata(study_dir, res):
    path = study_dir / "recording.rrd"
    assert path.exists() and path.stat().st_size > 0
    reader = RrdReader(path)
    (recording,) = reader.recordings()
    assert recording.application_id == "herringbone"
    assert len(reader.blueprints()) == 1
    blueprint_chunks = reader.stream(store=reader.blueprints()[0]).to_chunks()
    assert any("container" in c.entity_path or "view" in c.entity_path for c in blueprint_chunks)
    props = read(path)["/__properties/herringbone"]["static"]
    import herringbone

    assert props["rerun_sdk"] == [rr.__version__]
    assert props["herringbone"] == [herringbone.__version__]
    assert props["fingerprint"] == [res.manifest["fingerprint"]]


def test_entity_paths_are_few_and_documented(rec, res):
    paths = set(rec)
    for v in RECORDED:
        b = f"/variants/v{v:07d}"
        for leaf in ("delta_um", "kv", "force_n", "stiffness_gn_m", "poincare/points", "poincare/defl_um",
                     "poincare/rate_mm_s", "phase_portrait", "info"):
            assert f"{b}/{leaf}" in paths, leaf
    for p in ("/meta", "/study/status", "/study/poincare", "/study/summary/kv_peak", "/study/summary/period",
              "/study/levels/waveform_trapezoid/kv_peak", "/study/levels/waveform_sinusoid/bifurcation",
              "/study/tw_vs_sw/points", "/study/tw_vs_sw/diagonal"):
        assert p in paths, p
    assert not any(p.startswith("/variants/") and not any(p.startswith(f"/variants/v{v:07d}/") for v in RECORDED)
                   for p in paths)
    assert len(paths) < 60
    doc = Path(__file__).resolve().parents[1] / "docs" / "recordings.md"
    if doc.exists():
        text = doc.read_text()
        for leaf in ("delta_um", "stiffness_gn_m", "study/levels", "study/tw_vs_sw", "mesh_cycle"):
            assert leaf in text


def test_time_series_match_the_arrays(rec, res):
    for v in RECORDED:
        ts = res.time_series(v)
        t = ts["t_s"]
        for name in ("delta_um", "kv", "force_n"):
            e = rec[f"/variants/v{v:07d}/{name}"]
            times = nanos(e, "time", "time")
            assert times.size == t.size
            np.testing.assert_array_equal(times, np.round(t * 1e9).astype(np.int64))
            vals = np.array(column(e, "Scalars:scalars", "time"), dtype=np.float64)
            assert vals.shape == ts[name].shape
            np.testing.assert_array_equal(vals, ts[name])          # float64 kept bit for bit
            assert e["static"]["SeriesLines:names"] == res.mesh_names()


def test_stiffness_and_mesh_cycle_timeline(rec, res, study_dir):
    from herringbone.model.assembly import assemble
    from herringbone.study.execute import variant
    from herringbone.study.schema import load_study

    study = load_study(study_dir / "study.source.yaml")
    for v in RECORDED:
        model = assemble(variant(study, v)[0])
        t = res.time_series(v)["t_s"]
        e = rec[f"/variants/v{v:07d}/stiffness_gn_m"]
        k = np.array(column(e, "Scalars:scalars", "time"))
        np.testing.assert_allclose(k, model.stiffness(t) / 1e9, rtol=1e-12)
        cyc = nanos(e, "mesh_cycle", "time")
        np.testing.assert_array_equal(cyc, np.round(t / model.T_m * 1e9).astype(np.int64))
        # the record window starts after the transient: mesh cycles from transient_periods on
        assert abs(cyc[0] / 1e9 - res.row(v)["transient_periods"]) < 1.0


def test_poincare_and_phase_portrait(rec, res):
    pdf, prt = res.arrays["poincare_defl_um"], res.arrays["poincare_rate_mm_s"]
    V, P, m = pdf.shape
    e = rec["/study/poincare"]
    assert column(e, "variant", "variant") == res.summary["variant"].tolist()
    pts = np.array(column(e, "Points2D:positions", "variant"), dtype=np.float32)
    assert pts.shape == (V, P, 2)
    np.testing.assert_array_equal(pts[..., 0], pdf[:, :, 0].astype(np.float32))
    np.testing.assert_array_equal(pts[..., 1], prt[:, :, 0].astype(np.float32))
    for v in RECORDED:
        r = int(np.flatnonzero(res.arrays["variant"] == v)[0])
        b = f"/variants/v{v:07d}"
        d = np.array(column(rec[f"{b}/poincare/defl_um"], "Scalars:scalars", "section"))
        np.testing.assert_array_equal(d, pdf[r])
        q = np.array(column(rec[f"{b}/poincare/rate_mm_s"], "Scalars:scalars", "section"))
        np.testing.assert_array_equal(q, prt[r])
        p2 = np.array(rec[f"{b}/poincare/points"]["static"]["Points2D:positions"], dtype=np.float32)
        np.testing.assert_array_equal(p2[:, 0], pdf[r, :, 0].astype(np.float32))
        strip = rec[f"{b}/phase_portrait"]["static"]["LineStrips2D:strips"]
        assert len(strip) == 1 and len(strip[0]) == res.time_series(v)["t_s"].size
        np.testing.assert_array_equal(np.array(strip[0])[:, 0], res.time_series(v)["delta_um"][:, 0].astype(np.float32))
        (info,) = rec[f"{b}/info"]["static"]["TextDocument:text"]
        assert f"variant {v}" in info and "status" in info and str(res.row(v)["waveform"]) in info


def test_study_summaries_match_summary_parquet(rec, res):
    s = res.summary
    e = rec["/study/summary/kv_peak"]
    names = e["static"]["SeriesPoints:names"]
    assert set(names) >= {"kv_max_sp", "kv_max_rp", "kv_peak_mean_sp", "kv_peak_mean_rp"}
    vals = np.array(column(e, "Scalars:scalars", "variant"))
    np.testing.assert_array_equal(vals, s[names].to_numpy(np.float64))
    assert column(e, "speed_rpm", "variant") == [int(round(x)) for x in s["speed_rpm"]]
    per = np.array(column(rec["/study/summary/period"], "Scalars:scalars", "variant"))[:, 0]
    np.testing.assert_array_equal(per, s["period"].to_numpy(np.float64))
    text = column(rec["/study/status"], "TextLog:text", "variant")
    assert len(text) == len(s)
    for line, (_, row) in zip(text, s.iterrows()):
        assert line[0].startswith(f"v{row['variant']} {row['status']}")
    # peak Kv against speed and the bifurcation diagram, per waveform level
    for level in ("trapezoid", "sinusoid"):
        sub = s[s["waveform"] == level].sort_values("speed_rpm")
        kv = rec[f"/study/levels/waveform_{level}/kv_peak"]
        assert column(kv, "speed_rpm", "speed_rpm") == [int(round(x)) for x in sub["speed_rpm"]]
        np.testing.assert_array_equal(np.array(column(kv, "Scalars:scalars", "speed_rpm")),
                                      sub[["kv_max_sp", "kv_max_rp"]].to_numpy(np.float64))
        bif = np.array(column(rec[f"/study/levels/waveform_{level}/bifurcation"], "Scalars:scalars", "speed_rpm"))
        rows = [int(np.flatnonzero(res.arrays["variant"] == v)[0]) for v in sub["variant"]]
        np.testing.assert_array_equal(bif, res.arrays["poincare_defl_um"][rows, :, 0])
    # TW against SW: one point per (speed) pair
    pts = np.array(rec["/study/tw_vs_sw/points"]["static"]["Points2D:positions"])
    tw = s[s["waveform"] == "trapezoid"].sort_values("speed_rpm")
    sw = s[s["waveform"] == "sinusoid"].sort_values("speed_rpm")
    assert pts.shape == (len(tw), 2)
    np.testing.assert_array_equal(np.sort(pts[:, 0]), np.sort(tw["kv_max_sp"].to_numpy(np.float32)))
    np.testing.assert_array_equal(np.sort(pts[:, 1]), np.sort(sw["kv_max_sp"].to_numpy(np.float32)))


def test_record_rebuilds_without_rerunning(study_dir, rec, tmp_path):
    manifest = (study_dir / "manifest.json").read_text()
    chunk_times = {p: p.stat().st_mtime_ns for p in (study_dir / "chunks").iterdir()}
    out = tmp_path / "again.rrd"
    p = run("record", str(study_dir), "--out", str(out))      # not re-run: the manifest and chunks stay as they were
    assert p.stdout.strip() == str(out)
    assert (study_dir / "manifest.json").read_text() == manifest
    assert {p: p.stat().st_mtime_ns for p in (study_dir / "chunks").iterdir()} == chunk_times
    again = read(out)
    assert set(again) == set(rec)
    for path in ("/variants/v0000003/kv", "/study/summary/kv_peak"):
        assert column(again[path], "Scalars:scalars", "variant" if "study" in path else "time") == \
            column(rec[path], "Scalars:scalars", "variant" if "study" in path else "time")
    assert len(RrdReader(out).blueprints()) == 1
    # the default file in the results directory, and another Poincare mesh
    run("record", str(study_dir), "--mesh", "rp1L", "--out", str(tmp_path / "rp.rrd"))
    pts = np.array(column(read(tmp_path / "rp.rrd")["/study/poincare"], "Points2D:positions", "variant"))
    import herringbone.results

    r = herringbone.results.open(study_dir)
    k = r.mesh_names().index("rp1L")
    np.testing.assert_array_equal(pts[..., 0], r.arrays["poincare_defl_um"][:, :, k].astype(np.float32))


def test_record_rejects_bad_input(study_dir, tmp_path):
    p = run("record", str(tmp_path / "missing"), check=False)
    assert p.returncode == 2 and "no such results directory" in p.stderr
    p = run("record", str(study_dir), "--mesh", "xx9", "--out", str(tmp_path / "x.rrd"), check=False)
    assert p.returncode == 2 and "unknown mesh" in p.stderr
    p = run("record", str(study_dir), "--mode", "bogus", check=False)
    assert p.returncode == 2 and "--mode" in p.stderr


def test_open_without_display_says_so(study_dir):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    p = run("open", str(study_dir), env=env, check=False)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and "display" in p.stderr


def test_in_process_recording_leaves_no_global_state(study_dir, tmp_path):
    from herringbone.sinks.rerun_sink import record_results

    before = rr.get_global_data_recording()
    path = record_results(study_dir, out=tmp_path / "inproc.rrd")
    assert rr.get_global_data_recording() is before
    assert Path(path).exists() and not Path(str(path) + ".part").exists()
    assert isinstance(path, str)


def test_record_subset_of_variants(study_dir, tmp_path):
    from herringbone.sinks.rerun_sink import record_results

    only = read(Path(record_results(study_dir, out=tmp_path / "v3.rrd", variants=[3])))
    assert any(p.startswith("/variants/v0000003/") for p in only)
    assert not any(p.startswith("/variants/v0000000/") for p in only)
    bare = read(Path(record_results(study_dir, out=tmp_path / "none.rrd", variants=[])))
    assert not any(p.startswith("/variants/") for p in bare) and "/study/poincare" in bare
    with pytest.raises(ValueError, match="no stored time series"):
        record_results(study_dir, out=tmp_path / "bad.rrd", variants=[2])


def test_connect_streams_to_a_running_grpc_server(study_dir, tmp_path):
    """``--mode connect=ADDR`` against the wheel's own viewer binary serving gRPC on 127.0.0.1 (no GUI)."""
    import signal
    import socket

    from herringbone.sinks.rerun_cli import viewer_binary

    exe = viewer_binary()
    if exe is None:
        pytest.skip("no rerun binary in the rerun-sdk wheel")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = subprocess.Popen([exe, "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 300        # only a rerun server that never starts ends this wait
        while True:
            with socket.socket() as c:
                if c.connect_ex(("127.0.0.1", port)) == 0:
                    break
            assert server.poll() is None, f"the rerun gRPC server exited ({server.returncode}) before listening"
            if time.monotonic() > deadline:
                pytest.fail(f"waited 300 s for the rerun gRPC server to listen on port {port}; it never did")
            time.sleep(0.2)
        p = run("record", str(study_dir), "--mode", f"connect=127.0.0.1:{port}", "--out", str(tmp_path / "c.rrd"))
        assert "could not stream" not in p.stderr
        assert (tmp_path / "c.rrd").exists()
    finally:
        os.kill(server.pid, signal.SIGTERM)
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.kill(server.pid, signal.SIGKILL)
            server.wait()


HELIX_SWEEP = """\
schema: 1
name: tiny-helix-levels
gearset: paper2016
set: {torque_nm: 800}
factors:
  speed_rpm: {linspace: [4000, 12000, 2]}
  helix_angle_deg: [16, beta0_sp]
design: full_factorial
solver: {transient_periods: 10, record_periods: 4, steps_per_period: 64}
outputs: {poincare_points: 4, time_series: {rows: [1]}}
"""


def test_named_helix_levels_rebuild_the_variant_gear_set(tmp_path):
    """variants.parquet stores a column mixing numbers and named levels as text: the stiffness of a
    beta0_sp variant is rebuilt from it (the level groups are named after the levels)."""
    import herringbone.results
    from herringbone.model.assembly import assemble
    from herringbone.study.execute import variant
    from herringbone.study.schema import load_study

    study = tmp_path / "helix.yaml"
    study.write_text(HELIX_SWEEP)
    out = tmp_path / "out"
    run("run", str(study), "--out", str(out), "--no-report")
    run("record", str(out))
    rec = read(out / "recording.rrd")
    assert {"/study/levels/helix_angle_level_16/kv_peak",
            "/study/levels/helix_angle_level_beta0_sp/bifurcation"} <= set(rec)
    res = herringbone.results.open(out)
    model = assemble(variant(load_study(study), 1)[0])
    t = res.time_series(1)["t_s"]
    k = np.array(column(rec["/variants/v0000001/stiffness_gn_m"], "Scalars:scalars", "time"))
    np.testing.assert_allclose(k, model.stiffness(t) / 1e9, rtol=1e-12)


CONTINUATION = """
schema: 1
name: rec-continuation
gearset: paper2016
set: {torque_nm: 400}
factors:
  speed_rpm: {linspace: [9000, 12000, 4]}
sweep: {factor: speed_rpm, direction: up}
solver: {method: continuation, continuation_step_rpm: 150}
"""


def test_continuation_branches_recorded_stable_and_unstable_apart(tmp_path):
    """A continuation study's branches are in the recording as two line sets, the stable orbits and the
    unstable ones, whose vertices are branch points of branches.parquet with that stability; the fold
    pair is among the special points."""
    import pandas as pd

    study = tmp_path / "cont.yaml"
    study.write_text(CONTINUATION)
    out = tmp_path / "out"
    run("run", str(study), "--out", str(out), "--no-report", "--rerun", "save")
    rec = read(out / "recording.rrd")
    assert {"/study/branches/stable", "/study/branches/unstable", "/study/branches/special"} <= set(rec)
    br = pd.read_parquet(out / "branches.parquet")
    for kind, flag in (("stable", True), ("unstable", False)):
        strips = rec[f"/study/branches/{kind}"]["static"]["LineStrips2D:strips"]
        pts = {(np.float32(x), np.float32(y)) for strip in strips for x, y in strip}   # rerun's 2D type is f32
        rows = br[br["stable"] == flag]
        own = {(np.float32(x), np.float32(y)) for x, y in zip(rows["speed_rpm"], rows["kv_max_rp"])}
        assert own and own <= pts
    labels = rec["/study/branches/special"]["static"]["Points2D:labels"]
    assert sum(lab.startswith("fold") for lab in labels) == 2
