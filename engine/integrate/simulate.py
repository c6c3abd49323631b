"""``simulate``: a batch of variants in, one result table out (MODEL.md section 7 column names).

This is the entry point the study runner and users call. It accepts gear-set objects or a table of
parameter columns, runs them through the Taichi ensemble (:func:`herringbone.integrate.ensemble.run_batch`) or, on
request, through the numpy/scipy reference integrator, and returns a pandas DataFrame with one row per
variant: every parameter, the derived geometry, per-mesh and per-kind metrics, period, regime, dynamics,
``lyapunov_1_s`` where computed, ``status`` and ``status_detail``.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from herringbone.errors import InputError
from herringbone.parameters.gearset import PARAMETER_NAMES, GearSet, gearset_from_mapping
from herringbone.parameters.run_settings import RunSettings
from herringbone.model.stiffness import tw_first_harmonic_phase

RUN_SETTING_COLUMNS = ("initial_state", "transient_periods", "record_periods", "steps_per_period", "period_tol")
OUTPUT_GROUPS = ("summary", "harmonics", "poincare", "final_state")


def _is_missing(v: Any) -> bool:
    if v is None:
        return True
    try:
        return isinstance(v, float) and math.isnan(v)
    except TypeError:
        return False


def _table_rows(table: Any) -> list[dict]:
    """Rows of a pandas DataFrame, a pyarrow Table or a dict of equal-length columns."""
    if hasattr(table, "to_pylist"):                      # pyarrow.Table
        return table.to_pylist()
    if hasattr(table, "to_dict") and hasattr(table, "columns"):   # pandas.DataFrame
        return table.to_dict(orient="records")
    if isinstance(table, Mapping):
        cols = {k: list(v) for k, v in table.items()}
        n = {len(v) for v in cols.values()}
        if len(n) > 1:
            raise InputError("columns of the variant table have different lengths")
        return [{k: cols[k][i] for k in cols} for i in range(n.pop() if n else 0)]
    raise TypeError(f"cannot read variants from {type(table).__name__}")


def _variants(variants: Any, geometry=None) -> tuple[list[GearSet | None], list[dict], list[str]]:
    """(gear sets or None where invalid, run-setting overrides per row, error text per row).

    ``geometry``: a :class:`herringbone.integrate.preparation.GeometryCache`, so that the physics check
    runs once per distinct geometry."""
    from herringbone.integrate.preparation import GeometryCache

    geometry = geometry or GeometryCache()
    if isinstance(variants, GearSet):
        variants = [variants]
    if isinstance(variants, (list, tuple)) and all(isinstance(v, (GearSet, Mapping)) for v in variants):
        rows = list(variants)
    else:
        rows = _table_rows(variants)
    out, runs, errs = [], [], []
    parsed: dict = {}
    for i, row in enumerate(rows):
        if isinstance(row, GearSet):
            out.append(row)
            runs.append({})
            errs.append("")
            continue
        data = {k: v for k, v in row.items() if not _is_missing(v)}
        run = {k: data.pop(k) for k in RUN_SETTING_COLUMNS if k in data}
        data = {k: (list(v) if isinstance(v, np.ndarray) else v) for k, v in data.items() if k in PARAMETER_NAMES}
        try:
            key = _parse_key(data)
            base = parsed.get(key) if key is not None else None
            if base is not None:
                gs = _with_operating_point(base, data)
            else:
                gs = gearset_from_mapping(data, source=f"variant {i}", check_physics=False)
                geometry(gs)
                if key is not None:
                    parsed[key] = gs
            out.append(gs)
            errs.append("")
        except InputError as exc:
            if exc.source is None:
                exc = exc.located(source=f"variant {i}")
            out.append(None)
            errs.append(str(exc))
        runs.append(run)
    return out, runs, errs


def _parse_key(data: dict):
    """The row's parameters other than speed and backlash (hashable), or None if they cannot be a key."""
    from herringbone.integrate.preparation import OPERATING_POINT_FIELDS

    try:
        key = tuple((k, type(v).__name__, tuple(v) if isinstance(v, list) else v)
                    for k, v in data.items() if k not in OPERATING_POINT_FIELDS)
        hash(key)
    except TypeError:
        return None
    return key


def _with_operating_point(base: GearSet, data: dict) -> GearSet:
    """``base`` (parsed and checked from a row equal to this one but for speed and backlash) with this
    row's speed and backlash, validated as gearset_from_mapping validates them (geometry does not read
    them, so the physics check of ``base`` holds)."""
    import copy

    from herringbone.integrate.preparation import OPERATING_POINT_FIELDS
    from herringbone.parameters.gearset import _coerce

    gs = copy.copy(base)
    for f in OPERATING_POINT_FIELDS:
        val = _coerce(f, data[f]) if f in data else GearSet.__dataclass_fields__[f].default
        object.__setattr__(gs, f, val)
    return gs


def derived_columns(gs: GearSet, model, cache: dict | None = None) -> dict:
    """Derived geometry of one variant (MODEL.md 7): contact ratios, helix cases, critical angles.

    ``cache``: a dict kept over a batch, holding the geometry part once per geometry object."""
    geo = model.geometry
    if cache is not None:
        part = cache.get(id(geo))
        if part is None or part[0] is not geo:
            part = cache[id(geo)] = (geo, _geometry_columns(geo))
        out = dict(part[1])
    else:
        out = _geometry_columns(geo)
    out["mesh_frequency_hz"] = model.omega_m / (2.0 * math.pi)
    out["n_dof"] = model.n_dof
    return out


def _geometry_columns(geo) -> dict:
    out = {"eps_beta": next(iter(geo.meshes.values())).eps_beta, "beta_b_deg": geo.beta_b_deg}
    for kind, mg in geo.meshes.items():
        sfx = f"_{kind}" if kind else ""
        out[f"eps_alpha{sfx}"] = mg.eps_alpha
        out[f"beta0_deg{sfx}"] = mg.beta0_deg
        out[f"beta0_paper_deg{sfx}"] = mg.beta0_paper_deg
        out[f"case{sfx}"] = mg.case
        out[f"sw_phase_deg{sfx}"] = math.degrees(tw_first_harmonic_phase(mg.eps_alpha, mg.eps_beta))
    return out


def simulate(variants: Any, solver: str | Mapping[str, Any] | None = None,
             outputs: Iterable[str] | None = None):
    """Simulate a batch of variants; one row per variant, MODEL.md section 7 columns.

    variants: a GearSet, a list of GearSets or parameter mappings, or a table (pandas DataFrame,
      pyarrow Table, dict of columns) whose columns are MODEL.md 7 parameter names; run-setting columns
      (initial_state, transient_periods, record_periods, steps_per_period, period_tol) apply per row.
      Rows that are not a valid gear set come back with status 'failed' and the reason.
    solver: None or 'taichi' (the ensemble, f64), 'reference' (numpy RK4, one variant at a time),
      'dop853' (scipy, rtol 1e-10), or a mapping {'method': ..., 'precision': 'f64'|'f32',
      'lyapunov': bool, 'settings': RunSettings or mapping, 'memory_budget_mb': float,
      'threads': int, 'initial_states': [...], 'time_series_rows': [...], 'decimate': int}.
    outputs: extra column groups: 'harmonics' (harm_um_{mesh}_l{l}q{q}), 'poincare' (array columns
      poincare_defl_um, poincare_rate_mm_s of shape (P, meshes)), 'final_state' (final_q_m,
      final_qd_m_s arrays). The summary is always included.
    """
    import pandas as pd


    opts: dict[str, Any] = {}
    if isinstance(solver, str):
        opts["method"] = solver
    elif solver is not None:
        opts = dict(solver)
    method = opts.pop("method", "taichi")
    want = set(outputs or ())
    bad = want - set(OUTPUT_GROUPS)
    if bad:
        raise InputError(f"unknown outputs {sorted(bad)}; choose from {', '.join(OUTPUT_GROUPS)}", key="outputs")
    base = opts.pop("settings", None)
    if isinstance(base, Mapping):
        base = RunSettings.from_mapping(base)
    base = base or RunSettings()

    from herringbone.integrate.preparation import ModelCache

    model_of = ModelCache()
    geometry = model_of.geometry
    derived_cache: dict = {}
    settings_cache: dict = {}
    gsets, run_over, errs = _variants(variants, geometry)
    rows: list[dict] = [{} for _ in gsets]
    ok_idx, models, settings = [], [], []
    for i, (gs, over, err) in enumerate(zip(gsets, run_over, errs)):
        if gs is None:
            rows[i] = {"status": "failed", "status_detail": err}
            continue
        row = dict(gs.to_dict())
        if row.get("planet_angles_deg") is not None:
            row["planet_angles_deg"] = list(row["planet_angles_deg"])
        try:
            model = model_of(gs)
            row.update(derived_columns(gs, model, derived_cache))
            st = _row_settings(base, over, settings_cache) if over else base
        except (InputError, ValueError, np.linalg.LinAlgError) as exc:
            row.update(status="failed", status_detail=str(exc))
            rows[i] = row
            continue
        rows[i] = row
        ok_idx.append(i)
        models.append(model)
        settings.append(st)

    timings: dict = {}
    if ok_idx:
        if method == "taichi":
            timings = _run_taichi(models, settings, ok_idx, rows, want, opts)
        elif method in ("reference", "rk4", "dop853"):
            _run_reference(models, settings, ok_idx, rows, want, "dop853" if method == "dop853" else "rk4")
        else:
            raise InputError(f"unknown solver {method!r} (taichi | reference | dop853)", key="solver")
    frame = pd.DataFrame(rows)
    # Seconds of the ensemble's preparation, kernel and result reduction (bench/throughput.py reads them).
    frame.attrs["timings_s"] = dict(timings)
    return frame


def _row_settings(base: RunSettings, over: dict, cache: dict) -> RunSettings:
    """The run settings of one table row: ``base`` with its overrides, one object per distinct override."""
    try:
        key = tuple(sorted((k, type(v).__name__, v) for k, v in over.items()))
        hash(key)
    except TypeError:
        return RunSettings.from_mapping({**_settings_dict(base), **over})
    st = cache.get(key)
    if st is None:
        st = cache[key] = RunSettings.from_mapping({**_settings_dict(base), **over})
    return st


def _settings_dict(st: RunSettings) -> dict:
    from dataclasses import asdict

    return asdict(st)


def _run_taichi(models, settings, ok_idx, rows, want, opts) -> dict:
    from herringbone.integrate.ensemble import run_batch

    res = run_batch(models, settings, precision=opts.get("precision", "f64"), lyapunov=opts.get("lyapunov", False),
                    initial_states=opts.get("initial_states"), time_series_rows=opts.get("time_series_rows", ()),
                    decimate=opts.get("decimate", 1),
                    memory_budget_mb=opts.get("memory_budget_mb", 256.0), threads=opts.get("threads"))
    for k, (i, row) in enumerate(zip(ok_idx, res.rows())):
        rows[i].update(row)
        m = models[k].n_meshes
        P = res.runs[k].record_periods
        if "harmonics" in want:
            rows[i].update(_harm_columns(models[k].mesh_names, res.harmonics_um[k, :m]))
        if "poincare" in want:
            rows[i]["poincare_defl_um"] = res.poincare_defl_um[k, :P, :m].copy()
            rows[i]["poincare_rate_mm_s"] = res.poincare_rate_mm_s[k, :P, :m].copy()
        if "final_state" in want:
            q, qd = res.final_state(k)
            rows[i]["final_q_m"], rows[i]["final_qd_m_s"] = q, qd
    return res.timings


def _run_reference(models, settings, ok_idx, rows, want, method) -> None:
    from herringbone.integrate.reference import simulate_reference

    for k, i in enumerate(ok_idx):
        ref = simulate_reference(models[k], settings[k], method=method)
        rows[i].update(ref.row)
        rows[i]["initial_state"] = ref.run.initial_state
        if "harmonics" in want:
            rows[i].update(_harm_columns(models[k].mesh_names, ref.harmonics_um))
        if "poincare" in want:
            rows[i]["poincare_defl_um"] = ref.poincare_defl_um
            rows[i]["poincare_rate_mm_s"] = ref.poincare_rate_mm_s
        if "final_state" in want:
            rows[i]["final_q_m"], rows[i]["final_qd_m_s"] = ref.final_state


def _harm_columns(names: Sequence[str], harm: np.ndarray) -> dict:
    out = {}
    for j, nm in enumerate(names):
        for l in range(harm.shape[1]):
            for q in range(harm.shape[2]):
                out[f"harm_um_{nm}_l{l + 1}q{q + 1}"] = float(harm[j, l, q])
    return out
