"""Time series of translational rows (docs/model.md section 8): the bodies' translations and the support
forces of (8.19), (8.20) at the recorded samples, from the Taichi ensemble and from the numpy reference,
against each other, against the on-the-fly maxima of the result columns and against the carrier's
torque balance (8.8); their decimation; rotational rows untouched; the rerun recording of them read back
from the .rrd file."""

from __future__ import annotations

import numpy as np
import pytest
from rrd_helpers import read as read_rrd

from herringbone.integrate.ensemble import run_batch
from herringbone.integrate.reference import simulate_reference
from herringbone.integrate.translational_series import (
    BEARING_PREFIX,
    ROTATION_PREFIX,
    SUPPORT_PREFIX,
    TRANSLATION_PREFIX,
    series_group,
    state_from_series,
    translation_coords,
)
from herringbone.model.assembly import assemble
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings

# Every test here runs a Taichi kernel (the shapes of tests/test_translational_dynamics.py).
pytestmark = pytest.mark.slow

SHORT = RunSettings(transient_periods=4, record_periods=12)
MESH_KEYS = ("t_s", "delta_um", "kv", "force_n")


def _paper_tr():
    """paper2016, translational, a 20 um tangential error on pin 1 (the sun orbits) and stagger 0.5
    (the halves' mesh forces out of phase: the planets and the sun move axially)."""
    return load_gearset("paper2016", {"model": "translational", "planet_pin_error_tangential_um": [20.0, 0.0, 0.0],
                                      "stagger": 0.5})


def _lp99():
    """Lin & Parker's set with a 2 um transmission error: every body on bearings, the ring too."""
    return load_gearset("lin_parker_1999", {"te_amplitude_um": 2.0})


MAKERS = {"paper2016": _paper_tr, "lin_parker_1999": _lp99}


@pytest.fixture(scope="module")
def batch():
    """One ensemble call recording both translational rows and a rotational one, every step kept."""
    return run_batch([_paper_tr(), _lp99(), load_gearset("paper2016")], SHORT, time_series_rows=[0, 1, 2])


@pytest.fixture(scope="module")
def references():
    return {name: simulate_reference(make(), SHORT, keep_series=True) for name, make in MAKERS.items()}


def _groups(series):
    return {p: series_group(series, p) for p in (TRANSLATION_PREFIX, ROTATION_PREFIX, SUPPORT_PREFIX, BEARING_PREFIX)}


@pytest.mark.parametrize("v, name", [(0, "paper2016"), (1, "lin_parker_1999")])
def test_ensemble_series_equal_the_reference_series(batch, references, v, name):
    """At equal RK4 steps the kernel's stored samples and the reference's give the same translations
    and support forces: every series to 1e-10 of the largest value of its kind (um for translations,
    N for forces), with the same names, and the mesh series as before."""
    ens, ref = batch.series[v], references[name].series
    ns = ens["t_s"].size
    assert ns == SHORT.record_periods * batch.runs[v].steps_per_period
    extra = sorted(k for k in ens if k not in MESH_KEYS)
    assert extra and extra == sorted(k for k in ref if k not in MESH_KEYS + ("stiffness_n_m",))
    for key in MESH_KEYS:
        np.testing.assert_allclose(ens[key], ref[key][:ns], rtol=0, atol=1e-10 * np.abs(ref[key]).max())
    for prefix, group in _groups(ens).items():
        scale = max(np.abs(ref[prefix + k]).max() for k in group)
        assert scale > 0
        for k, arr in group.items():
            assert arr.shape == (ns,)
            assert np.abs(arr - ref[prefix + k][:ns]).max() <= 1e-10 * scale, (prefix + k)


def test_every_translation_of_the_model_is_named(batch):
    """Each translational coordinate the supports leave has its series, named by body and direction
    (planet zeta, eta as radial, tangential), and equals that coordinate of the stored state: the last
    recorded sample of LP99 is one step before the final state, which differs from it by less than the
    largest change over a step; with the turning coordinates (rotation_um_*) the series hold the
    whole state."""
    model = batch.models[1]
    tr = series_group(batch.series[1], TRANSLATION_PREFIX)
    names = dict(translation_coords(model))
    assert set(tr) == set(names)
    assert {"sun_x", "sun_y", "ring_x", "ring_y", "carrier_x", "carrier_y", "p1_radial", "p1_tangential",
            "p3_tangential"} <= set(tr)
    assert not any(k.endswith("_z") for k in tr)             # spur: no axial coordinates
    q = state_from_series(model, batch.series[1])
    assert q.shape == (tr["sun_x"].size, model.n_coords)
    for k, i in names.items():
        np.testing.assert_array_equal(q[:, i], tr[k] * 1e-6)
    step = np.abs(np.diff(q, axis=0)).max(axis=0)
    assert np.all(np.abs(q[-1] - batch.final_q_m[1, :model.n_coords]) <= 2 * step + 1e-18)
    rot = series_group(batch.series[1], ROTATION_PREFIX)
    assert set(rot) == {"sun_L", "p1_L", "p2_L", "p3_L", "carrier", "ring_u"}
    paper = series_group(batch.series[0], TRANSLATION_PREFIX)
    assert {"sun_z", "p1_z", "p2_z", "p3_z", "p1_radial"} <= set(paper)
    assert "ring_x" not in paper                             # the paper set's ring is rigid


@pytest.mark.parametrize("v", [0, 1])
def test_series_maxima_are_the_on_the_fly_result_columns(batch, v):
    """The kernel reduces (8.19)-(8.22) during the run from the same samples: the maxima of the stored
    support and bearing forces, the sun orbit and the axial peak-to-peak equal the result columns to
    round-off (1e-12 relative)."""
    row = batch.rows()[v]
    g = _groups(batch.series[v])
    for k, arr in g[SUPPORT_PREFIX].items():
        ref = row[f"support_force_max_n_{k}"]
        assert abs(np.abs(arr).max() - ref) <= 1e-12 * max(ref, 1.0), k
    for k, arr in g[BEARING_PREFIX].items():
        ref = row[f"bearing_force_max_n_{k}"]
        assert abs(arr.max() - ref) <= 1e-12 * ref, k
    tr = g[TRANSLATION_PREFIX]
    orbit = np.hypot(tr["sun_x"], tr["sun_y"]).max()
    assert abs(orbit - row["sun_orbit_um"]) <= 1e-12 * row["sun_orbit_um"]
    axial = [k for k in tr if k.endswith("_z")]
    assert bool(axial) == (v == 0)
    for k in axial:
        ref = row[f"axial_pp_um_{k[:-2]}"]
        assert ref > 1e-3 and abs(np.ptp(tr[k]) - ref) <= 1e-12 * ref, k


def test_pin_forces_carry_the_carrier_torque(batch):
    """The carrier's only loads are its output torque T_1 (8.8) and the pin springs: over the record
    window the summed tangential pin forces average T_1 / r_c (to 1 %, the carrier's oscillation), and
    the radial ones are small beside them."""
    for v in (0, 1):
        model = batch.models[v]
        sup = series_group(batch.series[v], SUPPORT_PREFIX)
        N = model.gearset.n_planets
        tang = sum(sup[f"p{n}_tangential"] for n in range(1, N + 1))
        target = model.T1 / model.lumped.r_c
        assert abs(abs(tang.mean()) - target) <= 0.01 * target, (v, tang.mean(), target)


def test_decimated_series_are_every_kth_sample(batch):
    """decimate = 3 keeps every third recorded sample of the same run, bit for bit (the lanes never
    mix, so a pack of one gives the same numbers as the batch)."""
    dec = run_batch([_lp99()], SHORT, time_series_rows=[0], decimate=3).series[0]
    full = batch.series[1]
    assert set(dec) == set(full)
    for k in full:
        np.testing.assert_array_equal(dec[k], full[k][::3], err_msg=k)


def test_rotational_rows_keep_only_the_mesh_series(batch):
    """A rotational row in the same call stores the four mesh series only, (samples, meshes) each."""
    ser = batch.series[2]
    assert set(ser) == set(MESH_KEYS)
    assert ser["kv"].shape == (SHORT.record_periods * batch.runs[2].steps_per_period, 12)
    assert assemble(load_gearset("paper2016")).n_meshes == 12


# ------------------------------------------------------------------------------------ recordings
def _time_ns(e):
    import pyarrow as pa

    return np.asarray(e["table"].column("time").combine_chunks().cast(pa.int64()))


@pytest.mark.parametrize("v, name", [(0, "paper2016"), (1, "lin_parker_1999")])
def test_recording_of_the_bodies_reads_back_as_the_stored_series(batch, tmp_path, v, name):
    """The .rrd of a translational row, read back from disk with rerun's reader: below
    variants/NAME/bodies the lateral and axial translations, bearing loads and support forces are the
    stored float64 series bit for bit on the stored times, each line named; the sun centre's orbit is
    the (sun_x, sun_y) path and a point per sample (float32, rerun's position type), and its distance
    from the axis peaks at the sun_orbit_um column."""
    pytest.importorskip("rerun")
    from herringbone.sinks.rerun_sink import body_groups, record_series

    ts = batch.series[v]
    model = batch.models[v]
    path = record_series(tmp_path / "run.rrd", ts, mesh_names=model.mesh_names, T_m=model.T_m, name=name)
    rec = read_rrd(path, tables=True)
    base = f"/variants/{name}"
    t_ns = np.round(ts["t_s"] * 1e9).astype(np.int64)
    np.testing.assert_array_equal(np.array(rec[f"{base}/kv"]["table"].column("Scalars:scalars").to_pylist()),
                                  ts["kv"])
    groups = body_groups(ts)
    expected = {"translation_um/lateral", "bearing_force_n", "support_force_n"} | (
        {"translation_um/axial"} if v == 0 else set())
    assert set(groups) == expected
    for ent, series in groups.items():
        e = rec[f"{base}/bodies/{ent}"]
        assert e["static"]["SeriesLines:names"] == list(series)
        np.testing.assert_array_equal(_time_ns(e), t_ns)
        vals = np.array(e["table"].column("Scalars:scalars").to_pylist(), dtype=np.float64)
        np.testing.assert_array_equal(vals, np.stack(list(series.values()), axis=1))
    lat = groups["translation_um/lateral"]
    xy = np.stack([lat["sun_x"], lat["sun_y"]], axis=1)
    (strip,) = rec[f"{base}/bodies/sun_orbit/path"]["static"]["LineStrips2D:strips"]
    np.testing.assert_array_equal(np.array(strip, dtype=np.float32), xy.astype(np.float32))
    c = rec[f"{base}/bodies/sun_orbit/centre"]
    np.testing.assert_array_equal(_time_ns(c), t_ns)
    pts = np.array(c["table"].column("Points2D:positions").to_pylist(), dtype=np.float32)
    np.testing.assert_array_equal(pts.reshape(-1, 2), xy.astype(np.float32))
    r = np.array(rec[f"{base}/bodies/sun_orbit/radius_um"]["table"].column("Scalars:scalars").to_pylist())
    assert abs(r.max() - batch.rows()[v]["sun_orbit_um"]) <= 1e-12 * r.max()
    leaves = {p[len(f"{base}/bodies/"):] for p in rec if p.startswith(f"{base}/bodies/")}
    assert leaves == expected | {"sun_orbit/path", "sun_orbit/centre", "sun_orbit/radius_um"}


def test_recording_of_a_rotational_row_has_no_bodies(batch, tmp_path):
    """A rotational row records its mesh series only: no entity below bodies/."""
    pytest.importorskip("rerun")
    from herringbone.sinks.rerun_sink import record_series

    model = batch.models[2]
    rec = read_rrd(record_series(tmp_path / "rot.rrd", batch.series[2], mesh_names=model.mesh_names, T_m=model.T_m),
                   tables=True)
    assert "/variants/run/delta_um" in rec
    assert not any("/bodies" in p for p in rec)


def test_results_directory_keeps_the_body_series(batch, tmp_path):
    """A results directory stores the series keys as they come (ts{v}_{name}, as a study's chunk names
    them) and the reader gives every body series back bit for bit, from the chunks of an unfinished run
    and from time_series.npz of a finished one."""
    import json

    import pandas as pd

    import herringbone.results
    from herringbone.results.store import ResultsDir

    d = tmp_path / "results"
    rd = ResultsDir(d)
    d.mkdir()
    (d / "study.yaml").write_text("name: translational-series\n")
    (d / "manifest.json").write_text(json.dumps({"complete": False}))
    arrays = {"variant": np.array([0, 1], dtype=np.int64)}
    for v in (0, 1):
        for name, arr in batch.series[v].items():
            arrays[f"ts{v:07d}_{name}"] = np.asarray(arr)
    frame = pd.DataFrame([{"variant": v, "status": batch.status[v]} for v in (0, 1)])
    rd.write_chunk(0, frame, arrays)
    for complete in (False, True):
        if complete:
            rd.write_final(rd.merge_chunks())
            (d / "manifest.json").write_text(json.dumps({"complete": True}))
        res = herringbone.results.open(d)
        assert res.time_series_variants() == [0, 1]
        for v in (0, 1):
            got = res.time_series(v)
            assert set(got) == set(batch.series[v])
            assert any(k.startswith(BEARING_PREFIX) for k in got)
            for name, arr in batch.series[v].items():
                np.testing.assert_array_equal(got[name], arr, err_msg=f"{complete} {v} {name}")


TR_STUDY = """\
schema: 1
name: tr-series-study
gearset: paper2016
set: {model: translational}
factors:
  planet_pin_error_tangential_um: {planet: 1, values: [0, 20]}
design: full_factorial
solver: {transient_periods: 4, record_periods: 12}
outputs: {poincare_points: 12, time_series: {rows: [0, 1], decimate: 2}}
"""


def test_a_translational_study_records_and_views_its_bodies(tmp_path):
    """`herringbone run --rerun save` of a translational study (a pin-error factor, stored as text):
    time_series.npz holds the body series, the recording's bodies entities equal them bit for bit,
    and the viewer opened on the directory draws the sun at magnification x its stored translation."""
    import subprocess

    from conftest import herringbone_exe

    import herringbone.results

    (tmp_path / "tr.yaml").write_text(TR_STUDY)
    out = tmp_path / "out"
    p = subprocess.run([herringbone_exe(), "run", str(tmp_path / "tr.yaml"), "--out", str(out), "--no-report",
                        "--rerun", "save"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    res = herringbone.results.open(out)
    rec = read_rrd(out / "recording.rrd", tables=True)
    for v in (0, 1):
        ts = res.time_series(v)
        bearing = series_group(ts, BEARING_PREFIX)
        assert set(bearing) == {"carrier", "p1", "p2", "p3"}
        e = rec[f"/variants/v{v:07d}/bodies/bearing_force_n"]
        np.testing.assert_array_equal(np.array(e["table"].column("Scalars:scalars").to_pylist()),
                                      np.stack(list(bearing.values()), axis=1))
        assert abs(np.hypot(ts[TRANSLATION_PREFIX + "sun_x"], ts[TRANSLATION_PREFIX + "sun_y"]).max()
                   - res.row(v)["sun_orbit_um"]) <= 0.05 * res.row(v)["sun_orbit_um"]     # decimated by 2
    from herringbone.viewer.app import ViewerApp, source_from_dir
    from herringbone.viewer.cli import free_port

    app = ViewerApp(source_from_dir(out), port=free_port("127.0.0.1", 8621), start_loop=False, warm_up=False)
    try:
        app.select(1)
        d = app.data
        assert d.status == "stored time series" and d.bearing_bodies == ("carrier", "p1", "p2", "p3")
        app.magnification = 200.0
        app.sim_t = 0.0
        app.render()
        ts = d.series
        ang = d.kin.w_c * float(ts["t_s"][0])
        x, y = ts[TRANSLATION_PREFIX + "sun_x"][0], ts[TRANSLATION_PREFIX + "sun_y"][0]
        want = 200.0 * 1e-3 * np.array([np.cos(ang) * x - np.sin(ang) * y, np.sin(ang) * x + np.cos(ang) * y])
        np.testing.assert_allclose(app.last_pose.sun_offset[:2], want, rtol=1e-12)
    finally:
        app.stop()
