"""Rerun recordings of a results directory: ``record_results(DIR, mode=...)``.

The recording is a view built from the results directory after (or without) a run: ``summary.parquet``,
``arrays.npz`` and ``time_series.npz`` stay the record, and ``herringbone record DIR`` rebuilds the
``.rrd`` from them at any time. Entity paths, timelines and the blueprint are documented in
``docs/recordings.md``.

Layout (a few dozen entities whatever the number of variants):

- ``meta``: a static text document naming the study, the herringbone and rerun-sdk versions; the same
  facts as the recording property ``herringbone``.
- ``study/...``: one row per variant on the ``variant`` timeline (and on the sweep axis timeline, e.g.
  ``speed_rpm``): grouped summary scalars, a status log, the Poincare section of every variant, peak Kv
  and the bifurcation diagram per factor level, TW against SW.
- ``variants/vNNNNNNN/...``: for each variant with a stored time series: deflection, Kv, mesh force
  and mesh stiffness of every half-mesh on the ``time`` and ``mesh_cycle`` timelines, the Poincare
  section and phase portrait of the chosen mesh, and a text document with its parameters and status;
  a translational variant adds ``bodies/...``: its translations, support and bearing forces, the sun
  centre's orbit (``log_bodies``).

``record_series`` writes the same per-variant series of one integrated row (``run_batch``,
``simulate_reference``) to an .rrd without a results directory.

A ``rr.RecordingStream`` object is used throughout (no global recording state), so recording works
in-process next to other code.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import rerun as _rerun  # noqa: F401 - without rerun-sdk this module does not import (the run skips recording)

import herringbone.results.reader as results_mod
from herringbone import __version__
from herringbone.integrate.translational_series import BEARING_PREFIX, SUPPORT_PREFIX, TRANSLATION_PREFIX, series_group
from herringbone.model.assembly import assemble
from herringbone.sinks.common import DEFAULT_VIEWER_URL, RerunMode, factor_names, fmt_value, parse_rerun_mode
from herringbone.study.designs import resolve_row

APP_ID = "herringbone"
DEFAULT_FILE = "recording.rrd"
MAX_LEVEL_GROUPS = 64          # per-level entities at most (beyond: grouped by the first factor only)
MAX_BLUEPRINT_VARIANTS = 12    # variant tabs in the blueprint (all recorded variants are in the file)

# Summary scalars recorded for every variant, grouped into a few entities: entity -> column stems.
SUMMARY_GROUPS = {
    "kv_peak": ("kv_max", "kv_peak_mean"),
    "kv_mean": ("kv_mean", "kv_rms", "kv_min"),
    "kv_back": ("kv_back_max",),
    "dpp_um": ("dpp_um",),
    "contact_fractions": ("sep_frac", "back_frac"),
    "period": ("period",),
}
_KIND_SUFFIXES = ("_sp", "_rp", "")


# ------------------------------------------------------------------------------------ helpers
def _ns(t_s: np.ndarray) -> np.ndarray:
    """Seconds -> int64 nanoseconds (rounded), the resolution of a rerun duration timeline."""
    return np.round(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)


def duration_index(name: str, t_s: np.ndarray):
    import rerun as rr

    return rr.TimeColumn(name, duration=_ns(t_s).astype("timedelta64[ns]"))


def axis_scale(values: np.ndarray) -> int:
    """Decimal digits d so that round(value * 10**d) keeps distinct values distinct (sequence timeline)."""
    v = np.unique(np.asarray(values, dtype=np.float64))
    for d in range(0, 7):
        if np.unique(np.round(v * 10.0 ** d)).size == v.size:
            return d
    return 6


def axis_timeline_name(axis: str, digits: int) -> str:
    return axis if digits == 0 else f"{axis}_e-{digits}"


def variant_path(v: int) -> str:
    return f"variants/v{int(v):07d}"


def _slug(text: str) -> str:
    out = "".join(c if (c.isalnum() or c in "._-") else "_" for c in str(text))
    return out or "_"


def _versions() -> dict:
    import rerun as rr

    return {"rerun_sdk": rr.__version__, "herringbone": __version__}


def sweep_axis(res) -> str | None:
    """The control parameter of the study plots: speed_rpm when it varies, else the first numeric factor."""
    s = res.summary
    cand = (["speed_rpm"] if "speed_rpm" in s.columns else []) + factor_names(res)
    for name in cand:
        # pandas' own dtypes (a pin-error factor is text, StringDtype) are not numpy's: ask pandas
        if (name in s.columns and pd.api.types.is_numeric_dtype(s[name]) and not pd.api.types.is_bool_dtype(s[name])
                and s[name].nunique() > 1):
            return name
    return None


def level_groups(res, axis: str | None) -> list[tuple[str, np.ndarray]]:
    """(label, row indices) per combination of the factors other than the sweep axis."""
    s = res.summary
    others = ["helix_angle_level" if f == "helix_angle_deg" and "helix_angle_level" in s.columns else f
              for f in factor_names(res) if f != axis] + ["sweep_direction"]
    others = [f for f in others if f in s.columns and s[f].nunique() > 1]
    if not others:
        return [("all", np.arange(len(s)))]
    n_groups = s.groupby(others, sort=False).ngroups
    if n_groups > MAX_LEVEL_GROUPS:
        others = others[:1]
        if s[others[0]].nunique() > MAX_LEVEL_GROUPS:
            return [("all", np.arange(len(s)))]
    out = []
    for key, idx in s.groupby(others, sort=True).indices.items():
        key = key if isinstance(key, tuple) else (key,)
        label = ",".join(f"{f}={fmt_value(k)}" for f, k in zip(others, key))
        out.append((_slug(label), np.sort(np.asarray(idx))))
    return out


def _markdown_table(pairs) -> str:
    lines = ["| name | value |", "|---|---|"]
    lines += [f"| {k} | {fmt_value(v)} |" for k, v in pairs]
    return "\n".join(lines)


def variant_text(res, row: dict) -> str:
    factors = [(f, row[f]) for f in factor_names(res) if f in row]
    if "helix_angle_level" in row:
        factors.append(("helix_angle_level", row["helix_angle_level"]))
    status = [(k, row.get(k)) for k in ("status", "status_detail", "diverged_at_s", "period", "regime",
                                        "dynamics", "lyapunov_1_s", "steps_per_period", "transient_periods",
                                        "record_periods", "initial_state") if k in row]
    stems = ("kv_max", "kv_peak_mean", "kv_mean", "kv_min", "kv_back_max", "dpp_um", "sep_frac", "back_frac")
    kv = [(st + k, row[st + k]) for st in stems for k in _KIND_SUFFIXES if st + k in row]
    return (f"# variant {int(row['variant'])}\n\n## factors\n\n{_markdown_table(factors)}\n\n"
            f"## status\n\n{_markdown_table(status)}\n\n## peaks\n\n{_markdown_table(kv)}\n")


def status_line(row: dict) -> str:
    parts = [f"v{int(row['variant'])}", str(row.get("status", "?"))]
    for k in ("dynamics", "regime"):
        if k in row and row[k] is not None:
            parts.append(str(row[k]))
    if "period" in row:
        parts.append(f"P{int(row['period'])}")
    kv = [row[k] for k in ("kv_max_sp", "kv_max_rp", "kv_max") if k in row]
    if kv:
        parts.append(f"Kv_max={max(float(x) for x in kv):.4g}")
    if row.get("status_detail"):
        parts.append(f"({row['status_detail']})")
    return " ".join(parts)


def _gearset_of(res, v: int):
    """The GearSet of variant v from the resolved base parameters and the design row (no Study needed)."""
    class _Base:                     # resolve_row reads only .base and .path of the study
        base = dict(res.study.get("base_parameters") or {})
        path = str(res.path / "study.yaml")

    design = pd.read_parquet(res.path / "variants.parquet")
    row = design[design["variant"] == v].iloc[0].to_dict()
    row.pop("variant", None)
    row = {k: (val.item() if isinstance(val, np.generic) else val) for k, val in row.items()
           if not (isinstance(val, float) and math.isnan(val))}
    for k, val in row.items():          # a column mixing numbers and named levels is stored as text
        if isinstance(val, str):
            try:
                row[k] = float(val)
            except ValueError:
                pass
    gs, _ = resolve_row(_Base, row, v)
    return gs


# ---------------------------------------------------------------------------------- the content
def log_meta(rec, res) -> None:
    import rerun as rr

    ver = _versions()
    man = res.manifest
    info = {**ver, "study": str(man.get("study", res.study.get("name", ""))),
            "fingerprint": str(man.get("fingerprint", "")), "results_dir": str(res.path.resolve()),
            "n_variants": str(len(res.summary)), "git_revision": str(man.get("git_revision", ""))}
    rec.send_property("herringbone", rr.AnyValues(**info))
    rec.send_recording_name(f"{info['study']} ({info['n_variants']} variants)")
    text = "# herringbone recording\n\n" + _markdown_table(info.items()) + (
        "\n\nThis recording is a view of the results directory; summary.parquet and the npz arrays are "
        "the record. Rebuild it with `herringbone record DIR`.\n")
    rec.log("meta", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)


def log_study(rec, res, mesh: int) -> dict:
    """Summaries of all variants in a few entities. Returns facts the blueprint needs."""
    import rerun as rr

    s = res.summary
    V = len(s)
    if V == 0:
        return {"axis": None, "groups": [], "summary": [], "tw_sw": False}
    variant_idx = rr.TimeColumn("variant", sequence=s["variant"].to_numpy(np.int64))
    axis = sweep_axis(res)
    indexes = [variant_idx]
    ax_tl = None
    if axis is not None:
        digits = axis_scale(s[axis].to_numpy())
        ax_tl = axis_timeline_name(axis, digits)
        ax_seq = np.round(s[axis].to_numpy(np.float64) * 10.0 ** digits).astype(np.int64)
        indexes.append(rr.TimeColumn(ax_tl, sequence=ax_seq))

    summary_paths = []
    for ent, stems in SUMMARY_GROUPS.items():
        cols = [st + k for st in stems for k in _KIND_SUFFIXES if st + k in s.columns]
        if not cols:
            continue
        vals = s[cols].to_numpy(np.float64)
        path = f"study/summary/{ent}"
        rec.log(path, rr.SeriesPoints(names=cols, marker_sizes=[2.0] * len(cols)), static=True)
        rec.send_columns(path, indexes=indexes, columns=rr.Scalars.columns(scalars=vals))
        summary_paths.append(path)

    rows = s.to_dict("records")
    levels = ["WARN" if r.get("status") != "ok" else "INFO" for r in rows]
    rec.send_columns("study/status", indexes=indexes,
                     columns=rr.TextLog.columns(text=[status_line(r) for r in rows], level=levels))

    pdf, prt = res.arrays.get("poincare_defl_um"), res.arrays.get("poincare_rate_mm_s")
    P = 0
    if pdf is not None and pdf.ndim == 3 and pdf.shape[0] == V:
        P = pdf.shape[1]
        xy = np.stack([pdf[:, :, mesh], prt[:, :, mesh]], axis=-1).reshape(V * P, 2)
        rec.log("study/poincare", rr.Points2D.from_fields(radii=rr.Radius.ui_points(3.0)), static=True)
        rec.send_columns("study/poincare", indexes=indexes,
                         columns=rr.Points2D.columns(positions=xy).partition([P] * V))

    kv_col = next((c for c in ("kv_max", "kv_max_sp") if c in s.columns), None)
    groups = []
    if axis is not None:
        for label, idx in level_groups(res, axis):
            sub = s.iloc[idx]
            order = np.argsort(sub[axis].to_numpy(), kind="stable")
            idx = idx[order]
            sub = s.iloc[idx]
            gi = [rr.TimeColumn("variant", sequence=sub["variant"].to_numpy(np.int64)),
                  rr.TimeColumn(ax_tl, sequence=np.round(sub[axis].to_numpy(np.float64)
                                                          * 10.0 ** digits).astype(np.int64))]
            base = f"study/levels/{label}"
            kv_cols = [c for c in ("kv_max_sp", "kv_max_rp", "kv_max") if c in s.columns]
            if kv_cols:
                rec.log(f"{base}/kv_peak", rr.SeriesLines(names=[f"{c} {label}" for c in kv_cols]), static=True)
                rec.send_columns(f"{base}/kv_peak", indexes=gi,
                                 columns=rr.Scalars.columns(scalars=sub[kv_cols].to_numpy(np.float64)))
            if P:
                rec.log(f"{base}/bifurcation", rr.SeriesPoints(colors=[[40, 90, 200]] * P, marker_sizes=[1.5] * P,
                                                                names=[f"section {k}" for k in range(P)]),
                        static=True)
                rec.send_columns(f"{base}/bifurcation", indexes=gi,
                                 columns=rr.Scalars.columns(scalars=pdf[idx, :, mesh]))
            groups.append(base)

    tw_sw = False
    if "waveform" in s.columns and kv_col and {"trapezoid", "sinusoid"} <= set(s["waveform"].unique()):
        others = [f for f in factor_names(res) + ["sweep_direction"] if f != "waveform" and f in s.columns]
        tw = s[s["waveform"] == "trapezoid"]
        sw = s[s["waveform"] == "sinusoid"]
        pair = tw.merge(sw, on=others, suffixes=("_tw", "_sw")) if others else None
        if pair is not None and len(pair):
            x = pair[f"{kv_col}_tw"].to_numpy(np.float64)
            y = pair[f"{kv_col}_sw"].to_numpy(np.float64)
            rec.log("study/tw_vs_sw/points", rr.Points2D(np.stack([x, y], axis=1), radii=rr.Radius.ui_points(4.0),
                                                         labels=[f"v{a}/v{b}" for a, b in
                                                                 zip(pair["variant_tw"], pair["variant_sw"])]),
                    static=True)
            lo, hi = float(min(x.min(), y.min())), float(max(x.max(), y.max()))
            rec.log("study/tw_vs_sw/diagonal", rr.LineStrips2D([[[lo, lo], [hi, hi]]], colors=[[128, 128, 128]]),
                    static=True)
            if axis is not None and axis in pair.columns:
                rec.log("study/tw_vs_sw/ratio", rr.SeriesLines(names=[f"{kv_col} SW/TW"]), static=True)
                order = np.argsort(pair[axis].to_numpy(), kind="stable")
                rec.send_columns("study/tw_vs_sw/ratio",
                                 indexes=[rr.TimeColumn("variant",
                                                        sequence=pair["variant_tw"].to_numpy(np.int64)[order]),
                                          rr.TimeColumn(ax_tl, sequence=np.round(pair[axis].to_numpy(np.float64)[order]
                                                                                 * 10.0 ** digits).astype(np.int64))],
                                 columns=rr.Scalars.columns(scalars=(y / x)[order]))
            tw_sw = True
    return {"axis": axis, "axis_timeline": ax_tl, "groups": groups, "summary": summary_paths, "tw_sw": tw_sw}


BRANCH_COLORS = {"stable": [31, 119, 180], "unstable": [150, 150, 150]}
SPECIAL_COLORS = {"fold": [214, 39, 40], "period_doubling": [148, 103, 189], "neimark_sacker": [44, 160, 44]}


def branch_tables(res):
    """(branches, special points) of a continuation study, or (None, None)."""
    p = Path(res.path) / "branches.parquet"
    if not p.exists():
        return None, None
    sp = Path(res.path) / "special_points.parquet"
    return pd.read_parquet(p), (pd.read_parquet(sp) if sp.exists() else pd.DataFrame())


def log_branches(rec, res) -> bool:
    """Continuation branches as a 2D diagram (speed_rpm, peak Kv): stable segments in colour, unstable
    ones grey, special points labelled by type. Returns whether there were branches."""
    import rerun as rr

    br, sp = branch_tables(res)
    if br is None or br.empty:
        return False
    y = next(c for c in ("kv_max_rp", "kv_max", "kv_max_sp") if c in br.columns)
    strips = {"stable": [], "unstable": []}
    for _, sub in br.groupby("branch", sort=True):
        x, v, st = (sub["speed_rpm"].to_numpy(np.float64), sub[y].to_numpy(np.float64),
                    sub["stable"].to_numpy(bool))
        start = 0
        for j in range(1, len(x) + 1):
            if j == len(x) or st[j] != st[start]:
                seg = np.stack([x[max(start - 1, 0):j], v[max(start - 1, 0):j]], axis=1)
                if len(seg) > 1:
                    strips["stable" if st[start] else "unstable"].append(seg)
                start = j
    for kind, segs in strips.items():
        if segs:
            rec.log(f"study/branches/{kind}",
                    rr.LineStrips2D(segs, colors=[BRANCH_COLORS[kind]] * len(segs),
                                    radii=rr.Radius.ui_points(2.0 if kind == "stable" else 1.0)),
                    static=True)
    if sp is not None and not sp.empty and y in sp.columns:
        kinds = sp["type"].astype(str).tolist() if "type" in sp else sp["bifurcation"].astype(str).tolist()
        rec.log("study/branches/special", rr.Points2D(np.stack([sp["speed_rpm"].to_numpy(np.float64),
                                                                 sp[y].to_numpy(np.float64)], axis=1),
                                                       colors=[SPECIAL_COLORS.get(k, [0, 0, 0]) for k in kinds],
                                                       labels=[f"{k} {s:.0f} r/min" for k, s in
                                                               zip(kinds, sp["speed_rpm"])],
                                                       radii=rr.Radius.ui_points(6.0)), static=True)
    rec.log("study/branches/axes", rr.TextDocument(f"x: speed_rpm, y: {y}; stable branch segments blue, unstable "
                                                     f"grey; special points: fold red, period doubling purple, "
                                                     f"Neimark-Sacker green"), static=True)
    return True


def log_variant(rec, res, v: int, mesh: int) -> str:
    """Time series, stiffness, Poincare section, phase portrait and parameters of one recorded variant."""
    import rerun as rr

    base = variant_path(v)
    names = res.mesh_names()
    ts = res.time_series(v)
    t = np.asarray(ts["t_s"], dtype=np.float64)
    row = res.row(v)
    gs = _gearset_of(res, v)
    model = assemble(gs)
    T_m = float(model.T_m)
    idx = log_series(rec, base, ts, names, T_m)
    k_gn_m = model.stiffness(t) / 1e9
    rec.log(f"{base}/stiffness_gn_m", rr.SeriesLines(names=list(model.mesh_names)), static=True)
    rec.send_columns(f"{base}/stiffness_gn_m", indexes=idx, columns=rr.Scalars.columns(scalars=k_gn_m))

    # Poincare section of the chosen mesh: 2D points (float32 for display) and the float64 values.
    r = int(np.flatnonzero(res.arrays["variant"] == v)[0])
    pdf = res.arrays["poincare_defl_um"][r]
    prt = res.arrays["poincare_rate_mm_s"][r]
    P = pdf.shape[0]
    sec = [rr.TimeColumn("section", sequence=np.arange(P, dtype=np.int64))]
    rec.log(f"{base}/poincare/points", rr.Points2D(np.stack([pdf[:, mesh], prt[:, mesh]], axis=1),
                                                   radii=rr.Radius.ui_points(4.0), colors=[[220, 60, 30]]), static=True)
    rec.send_columns(f"{base}/poincare/defl_um", indexes=sec, columns=rr.Scalars.columns(scalars=pdf))
    rec.send_columns(f"{base}/poincare/rate_mm_s", indexes=sec, columns=rr.Scalars.columns(scalars=prt))

    # Phase portrait of the chosen mesh: deflection against its rate (central differences of the series).
    if "delta_um" in ts and t.size > 2:
        d = np.asarray(ts["delta_um"], dtype=np.float64)[:, mesh]
        rate_mm_s = np.gradient(d, t) * 1e-3
        rec.log(f"{base}/phase_portrait", rr.LineStrips2D([np.stack([d, rate_mm_s], axis=1)],
                                                          colors=[[60, 120, 200]], radii=rr.Radius.ui_points(1.0)),
                static=True)
    rec.log(f"{base}/info", rr.TextDocument(variant_text(res, row) + f"\nmesh period T_m = {T_m:.6e} s; "
                                            f"Poincare and phase portrait of mesh {names[mesh]}\n",
                                            media_type=rr.MediaType.MARKDOWN), static=True)
    return base


def log_series(rec, base: str, ts: dict, mesh_names, T_m: float) -> list:
    """The mesh series (deflection, Kv, force) of one variant and, for a translational one, its bodies
    (:func:`log_bodies`), on the ``time`` and ``mesh_cycle`` timelines. Returns those two indexes."""
    import rerun as rr

    t = np.asarray(ts["t_s"], dtype=np.float64)
    idx = [duration_index("time", t), duration_index("mesh_cycle", t / T_m)]
    for name in ("delta_um", "kv", "force_n"):
        if name not in ts:
            continue
        rec.log(f"{base}/{name}", rr.SeriesLines(names=list(mesh_names)), static=True)
        rec.send_columns(f"{base}/{name}", indexes=idx,
                         columns=rr.Scalars.columns(scalars=np.asarray(ts[name], dtype=np.float64)))
    log_bodies(rec, base, ts, idx)
    return idx


def body_groups(ts: dict) -> dict[str, dict[str, np.ndarray]]:
    """The body series of a stored time series, by entity below ``bodies/`` ({} for a rotational
    variant): lateral and axial translations, support forces and bearing loads (docs/results.md)."""
    tr = series_group(ts, TRANSLATION_PREFIX)
    out = {"translation_um/lateral": {k: v for k, v in tr.items() if not k.endswith("_z")},
           "translation_um/axial": {k: v for k, v in tr.items() if k.endswith("_z")},
           "bearing_force_n": series_group(ts, BEARING_PREFIX),
           "support_force_n": series_group(ts, SUPPORT_PREFIX)}
    return {k: v for k, v in out.items() if v}


def log_bodies(rec, base: str, ts: dict, idx: list) -> bool:
    """The bodies of a translational variant below ``{base}/bodies``: translations (um), bearing loads
    and support forces (N) as time series, one entity per group with a named line per quantity; the sun
    centre's orbit as a 2D path (static) and as a point moving on the time timelines, and its distance
    from the bearing axis (um). Returns whether there was anything to log."""
    import rerun as rr

    groups = body_groups(ts)
    if not groups:
        return False
    for ent, series in groups.items():
        names = list(series)
        rec.log(f"{base}/bodies/{ent}", rr.SeriesLines(names=names), static=True)
        vals = np.stack([np.asarray(series[k], dtype=np.float64) for k in names], axis=1)
        rec.send_columns(f"{base}/bodies/{ent}", indexes=idx, columns=rr.Scalars.columns(scalars=vals))
    lat = groups.get("translation_um/lateral", {})
    if "sun_x" in lat and "sun_y" in lat:
        xy = np.stack([lat["sun_x"], lat["sun_y"]], axis=1).astype(np.float64)
        o = f"{base}/bodies/sun_orbit"
        rec.log(f"{o}/path", rr.LineStrips2D([xy], colors=[[60, 120, 200]], radii=rr.Radius.ui_points(1.0)),
                static=True)
        rec.log(f"{o}/centre", rr.Points2D.from_fields(radii=rr.Radius.ui_points(5.0), colors=[[220, 60, 30]]),
                static=True)
        rec.send_columns(f"{o}/centre", indexes=idx,
                         columns=rr.Points2D.columns(positions=xy).partition([1] * len(xy)))
        rec.log(f"{o}/radius_um", rr.SeriesLines(names=["sun_orbit_um"]), static=True)
        rec.send_columns(f"{o}/radius_um", indexes=idx,
                         columns=rr.Scalars.columns(scalars=np.hypot(xy[:, 0], xy[:, 1])))
    return True


def record_series(path: str | Path, series: dict, *, mesh_names, T_m: float, name: str = "run",
                  recording_id: str | None = None) -> str:
    """A recording of one integrated variant without a results directory: the series of
    ``run_batch(..., time_series_rows=[v]).series[v]`` (or ``simulate_reference(..., keep_series=True)``)
    below ``variants/{name}``, the same entities a study's recorded variant has for its series and its
    bodies, with a blueprint. Returns the path of the .rrd written."""
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    base = f"variants/{_slug(name)}"
    rec = rr.RecordingStream(APP_ID, recording_id=recording_id or f"series-{_slug(name)}")
    rec.save(tmp, default_blueprint=_series_blueprint(base, series))
    try:
        log_series(rec, base, series, mesh_names, float(T_m))
        rec.flush()
    finally:
        rec.disconnect()
    os.replace(tmp, path)
    return str(path)


def _series_blueprint(base: str, series: dict):
    import rerun.blueprint as rrb

    tabs = [rrb.Vertical(_series_view(origin=f"{base}/delta_um", name="deflection (um)"),
                         _series_view(origin=f"{base}/kv", name="Kv = F/F0"),
                         _series_view(origin=f"{base}/force_n", name="mesh force (N)"), name="meshes")]
    bodies = bodies_view(base, series)
    if bodies is not None:
        tabs.append(bodies)
    return rrb.Blueprint(rrb.Tabs(*tabs, active_tab=0), rrb.TimePanel(timeline="time", play_state="paused"),
                         collapse_panels=False)


BODY_VIEW_NAMES = {"translation_um/lateral": "lateral translations (um)", "translation_um/axial": "axial (um)",
                   "bearing_force_n": "bearing loads (N)", "support_force_n": "support forces (N)"}


def bodies_view(base: str, ts: dict, name: str = "bodies"):
    """The blueprint container of a translational variant's bodies (None for a rotational one)."""
    import rerun.blueprint as rrb

    groups = body_groups(ts)
    if not groups:
        return None
    series = [_series_view(origin=f"{base}/bodies/{ent}", name=BODY_VIEW_NAMES[ent]) for ent in groups]
    lat = groups.get("translation_um/lateral", {})
    right = []
    if "sun_x" in lat and "sun_y" in lat:
        right = [rrb.Spatial2DView(origin=f"{base}/bodies/sun_orbit", contents=["$origin/path", "$origin/centre"],
                                   name="sun centre orbit (x, y in um)"),
                 _series_view(origin=f"{base}/bodies/sun_orbit/radius_um", name="sun centre from its axis (um)")]
    if right:
        return rrb.Horizontal(rrb.Vertical(*series), rrb.Vertical(*right), column_shares=[3, 2], name=name)
    return rrb.Vertical(*series, name=name)


# ---------------------------------------------------------------------------------- the blueprint
def _series_view(**kw):
    """A time-series view showing the whole x range of its data (not a window around the time cursor)."""
    import rerun as rr
    import rerun.blueprint as rrb

    whole = rr.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
    return rrb.TimeSeriesView(axis_x=rrb.TimeAxis(view_range=whole), **kw)


def blueprint(res, facts: dict, recorded: list[int], mesh_name: str):
    import rerun.blueprint as rrb

    study_views = []
    if facts["groups"]:
        study_views.append(_series_view(origin="study/levels",
                                              contents=[f"/{g}/kv_peak" for g in facts["groups"]],
                                              name=f"peak Kv against {facts['axis']} per level"))
        study_views.append(_series_view(origin="study/levels",
                                              contents=[f"/{g}/bifurcation" for g in facts["groups"]],
                                              name=f"bifurcation: {mesh_name} deflection (um) at t = n T_m",
                                              plot_legend=rrb.PlotLegend(visible=False)))
    if facts["tw_sw"]:
        study_views.append(rrb.Spatial2DView(origin="study/tw_vs_sw", name="peak Kv: SW against TW"))
    if facts.get("branches"):
        study_views.append(rrb.Spatial2DView(origin="study/branches",
                                             name="continuation: stable (blue) and unstable (grey) orbits"))
    study_views.append(rrb.Spatial2DView(origin="study/poincare", name=f"Poincare section per variant ({mesh_name})"))
    for p in facts["summary"]:
        study_views.append(_series_view(origin=p, name=p.rsplit("/", 1)[-1]))
    study_views.append(rrb.TextLogView(origin="study/status", name="status"))
    study_views.append(rrb.TextDocumentView(origin="meta", name="recording"))
    tabs = [rrb.Grid(*study_views, name="study")]
    for v in recorded[:MAX_BLUEPRINT_VARIANTS]:
        b = variant_path(v)
        tabs.append(rrb.Horizontal(
            rrb.Vertical(_series_view(origin=f"{b}/delta_um", name="deflection (um)"),
                         _series_view(origin=f"{b}/kv", name="Kv = F/F0"),
                         _series_view(origin=f"{b}/force_n", name="mesh force (N)"),
                         _series_view(origin=f"{b}/stiffness_gn_m", name="mesh stiffness (GN/m)")),
            rrb.Vertical(rrb.Spatial2DView(origin=f"{b}/poincare", contents=["$origin/points"],
                                           name=f"Poincare {mesh_name} (um, mm/s)"),
                         rrb.Spatial2DView(origin=f"{b}/phase_portrait", name=f"phase portrait {mesh_name}"),
                         rrb.TextDocumentView(origin=f"{b}/info", name="parameters and status")),
            column_shares=[3, 2], name=f"v{v}"))
        bodies = bodies_view(b, res.time_series(v), name=f"v{v} bodies")
        if bodies is not None:
            tabs.append(bodies)
    timeline = facts.get("axis_timeline") or "variant"
    return rrb.Blueprint(rrb.Tabs(*tabs, active_tab=0), rrb.TimePanel(timeline=timeline, play_state="paused"),
                         collapse_panels=False)


# --------------------------------------------------------------------------------------- the sink
def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def record_results(out_dir, mode: str = "save", *, out: str | Path | None = None, mesh: int | str = 0,
                   variants: list[int] | None = None, recording_id: str | None = None) -> str | None:
    """Build the recording of a results directory. Returns the .rrd path (the file is always written).

    mode: ``save`` (the file only), ``spawn`` (also a viewer started here, where a display exists) or
    ``connect=ADDR`` (also streamed to a running viewer at ADDR, e.g. rerun+http://127.0.0.1:9876/proxy).
    variants: the variants with stored time series to record in full (default: all of them); every
    variant is in the study summaries whatever this says.
    """
    import rerun as rr

    res = results_mod.open(out_dir)
    names = res.mesh_names()
    if isinstance(mesh, str):
        if mesh not in names:
            raise ValueError(f"unknown mesh {mesh!r}; meshes: {', '.join(names)}")
        mesh = names.index(mesh)
    if not 0 <= int(mesh) < max(1, len(names)):
        raise ValueError(f"mesh index {mesh} out of range; meshes: {', '.join(names)}")
    mesh = int(mesh)
    path = Path(out) if out else Path(out_dir) / DEFAULT_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    recorded = res.time_series_variants()
    if variants is not None:
        missing = sorted(set(int(v) for v in variants) - set(recorded))
        if missing:
            raise ValueError(f"variants {missing} have no stored time series; recorded: {recorded}")
        recorded = [v for v in recorded if v in set(int(x) for x in variants)]
    mesh_name = names[mesh] if names else str(mesh)
    rid = recording_id or f"{res.manifest.get('fingerprint', 'study')}"
    # The blueprint needs facts of the content (axis, level groups): computed without logging.
    bp = blueprint(res, _facts(res), recorded, mesh_name)
    live_url = None
    parsed = mode if isinstance(mode, RerunMode) else parse_rerun_mode(mode, allow_off=False)
    mode = parsed.kind
    if mode == "spawn":
        if has_display():
            live_url = DEFAULT_VIEWER_URL
        else:
            print("herringbone: no display for a rerun viewer; wrote the recording file only", file=sys.stderr)
    elif mode == "connect":
        live_url = parsed.url

    # The file first, on a stream of its own: a viewer that is slow or absent never holds it up.
    rec = rr.RecordingStream(APP_ID, recording_id=rid)
    rec.save(tmp, default_blueprint=bp)
    try:
        _log_all(rec, res, recorded, mesh)
        rec.flush()
    finally:
        rec.disconnect()
    os.replace(tmp, path)
    if live_url is not None:
        _live(rid, live_url, bp, res, recorded, mesh, spawn=(mode == "spawn"))
    return str(path)


def _log_all(rec, res, recorded: list[int], mesh: int) -> None:
    log_meta(rec, res)
    log_study(rec, res, mesh)
    log_branches(rec, res)
    for v in recorded:
        log_variant(rec, res, v, mesh)


def _live(rid: str, url: str, bp, res, recorded: list[int], mesh: int, *, spawn: bool,
          timeout_s: float = 15.0) -> None:
    """The same content streamed to a viewer (spawned here, or already running at url)."""
    import rerun as rr

    rec = rr.RecordingStream(APP_ID, recording_id=rid)
    try:
        if spawn:
            rr.spawn(port=9876, connect=False, recording=rec)
        rec.set_sinks(rr.GrpcSink(url), default_blueprint=bp)
        _log_all(rec, res, recorded, mesh)
        rec.flush(timeout_sec=timeout_s)
    except (RuntimeError, OSError) as exc:
        print(f"herringbone: could not stream the recording to {url}: {exc}", file=sys.stderr)
    finally:
        rec.disconnect()


def _facts(res) -> dict:
    s = res.summary
    axis = sweep_axis(res) if len(s) else None
    ax_tl = axis_timeline_name(axis, axis_scale(s[axis].to_numpy())) if axis else None
    groups = [f"study/levels/{label}" for label, _ in level_groups(res, axis)] if axis else []
    summary = [f"study/summary/{ent}" for ent, stems in SUMMARY_GROUPS.items()
               if any(st + k in s.columns for st in stems for k in _KIND_SUFFIXES)]
    tw_sw = bool("waveform" in s.columns and {"trapezoid", "sinusoid"} <= set(s["waveform"].unique())
                 and len([f for f in factor_names(res) if f != "waveform"]))
    return {"axis": axis, "axis_timeline": ax_tl, "groups": groups, "summary": summary, "tw_sw": tw_sw,
            "branches": branch_tables(res)[0] is not None}
