"""``simulate``: a batch of variants in, one result table out (the columns of docs/results.md).

This is the Python entry point for a batch outside a study. It accepts gear-set objects or a table of
parameter columns (on top of a base gear set), runs them through the Taichi ensemble
(:func:`herringbone.integrate.ensemble.run_batch`) or, on request, through the numpy/scipy reference
integrator, and returns a pandas DataFrame with one row per variant: every parameter, the derived
geometry, per-mesh and per-kind metrics, period, regime, dynamics, ``lyapunov_1_s`` where computed,
``status`` and ``status_detail``. Input is checked as strictly as a study file: an unknown column or
solver key is an InputError naming it.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import pandas as pd

from herringbone.errors import InputError, nearest
from herringbone.integrate.ensemble import run_batch
from herringbone.integrate.preparation import OPERATING_POINT_FIELDS, GeometryCache, ModelCache
from herringbone.integrate.reference import simulate_reference
from herringbone.model.assembly import Model
from herringbone.model.derived import summary_columns
from herringbone.parameters.gearset import PARAMETER_NAMES, GearSet, check_value
from herringbone.parameters.loading import gearset_from_mapping, gearset_mapping
from herringbone.parameters.run_settings import RunSettings, setting_names

RUN_SETTING_COLUMNS = setting_names(("run",))          # run settings a table may set per row
OUTPUT_GROUPS = ("summary", "harmonics", "poincare", "final_state")
METHODS = ("taichi", "reference", "rk4", "dop853")
CALL_OPTIONS = ("method", "settings", "threads", "initial_states", "time_series_rows", "decimate")


def _table_rows(table: Any) -> list[dict]:
    """Rows of a pandas DataFrame, a pyarrow Table or a dict of equal-length columns."""
    if hasattr(table, "to_pylist"):                      # pyarrow.Table
        return table.to_pylist()
    if isinstance(table, pd.DataFrame):
        if not table.columns.is_unique:
            return table.to_dict(orient="records")
        # each column as a list (numpy columns convert in C to the Python numbers pandas' records box
        # one by one), zipped into rows: the records' values at a fraction of their cost
        names = list(table.columns)
        cols = [_column_values(table[c]) for c in names]
        return [dict(zip(names, r)) for r in zip(*cols)]
    if isinstance(table, Mapping):
        cols = {k: list(v) for k, v in table.items()}
        n = {len(v) for v in cols.values()}
        if len(n) > 1:
            raise InputError("columns of the variant table have different lengths", key="variants")
        return [{k: cols[k][i] for k in cols} for i in range(n.pop() if n else 0)]
    raise InputError(f"cannot read variants from {type(table).__name__}: give a GearSet, a list of GearSets "
                     f"or mappings, a pandas DataFrame, a pyarrow Table or a dict of columns", key="variants")


def _column_values(col: pd.Series) -> list:
    """The values of a DataFrame column as ``to_dict(orient="records")`` gives them."""
    if isinstance(col.dtype, np.dtype) and col.dtype.kind in "fiub":
        return col.to_numpy().tolist()
    if isinstance(col.dtype, np.dtype) and col.dtype.kind == "O":
        # the stored objects, numpy scalars among them as Python numbers (what the records box)
        return [v.item() if isinstance(v, (np.number, np.bool_)) else v for v in col.to_numpy().tolist()]
    if isinstance(col.dtype, pd.StringDtype) and col.dtype.na_value is not pd.NA:
        return col.tolist()                     # str values, NaN where missing, as the records give them
    return col.to_frame().to_dict(orient="list")[col.name]


def _check_columns(rows: Sequence[Mapping]) -> None:
    """Every column a gear-set parameter or a run setting: a misspelt one is named, never dropped."""
    known = tuple(PARAMETER_NAMES) + RUN_SETTING_COLUMNS
    unknown = sorted({str(k) for r in rows for k in r if k not in known})
    if unknown:
        hints = [f"{u} (did you mean '{h}'?)" if (h := nearest(u, known)) else u for u in unknown]
        raise InputError(f"unknown column{'s' if len(unknown) > 1 else ''} {', '.join(hints)}: columns are "
                         f"gear-set parameters or run settings ({', '.join(RUN_SETTING_COLUMNS)})", key="variants")


def _base_parameters(gearset: str | Mapping | GearSet | None) -> dict:
    if gearset is None:
        return {}
    if isinstance(gearset, GearSet):
        return gearset.to_dict()
    raw, src, lines = gearset_mapping(gearset)
    try:
        return gearset_from_mapping(raw, source=src, lines=lines).to_dict()
    except InputError as exc:
        raise exc.located(key_prefix="gearset") from None


def _variants(variants: Any, base: dict, geometry: GeometryCache | None = None
              ) -> tuple[list[GearSet | None], list[dict], list[str]]:
    """(gear sets or None where invalid, run-setting overrides per row, error text per row).

    Rows equal but for the operating point (speed, backlash) are parsed and checked once; rows equal
    but for plain numbers (a design over inertias, stiffnesses, angles) are parsed once and the numbers
    of each further row checked on their own (:func:`_from_family`); ``geometry`` runs the physics
    check once per distinct geometry."""
    geometry = geometry or GeometryCache()
    parsed: dict = {}
    families: dict = {}
    layouts: dict = {}
    if isinstance(variants, GearSet):
        variants = [variants]
    if isinstance(variants, (list, tuple)) and all(isinstance(v, (GearSet, Mapping)) for v in variants):
        rows = list(variants)
        _check_columns([r for r in rows if not isinstance(r, GearSet)])
    else:
        rows = _table_rows(variants)
        # every row of a table has its columns (a table without rows has nothing to check)
        _check_columns([dict.fromkeys(rows[0])] if rows else [])
    out, runs, errs = [], [], []
    for i, row in enumerate(rows):
        if isinstance(row, GearSet):
            out.append(row)
            runs.append({})
            errs.append("")
            continue
        # a missing value: None, or a float that is NaN
        data = {k: v for k, v in row.items() if not (v is None or (isinstance(v, float) and v != v))}
        run = {k: data.pop(k) for k in RUN_SETTING_COLUMNS if k in data} if not _RUN_SET.isdisjoint(data) else {}
        if not _SCALAR_TYPES.issuperset(map(type, data.values())) and \
                any(isinstance(v, np.ndarray) for v in data.values()):
            data = {k: (list(v) if isinstance(v, np.ndarray) else v) for k, v in data.items()}
        if base and data.get("topology", base.get("topology")) != base.get("topology"):
            merged = data                 # another topology: the base's parameters do not apply
        else:
            merged = {**base, **data}
        try:
            key = _parse_key(merged, layouts)
            first = parsed.get(key) if key is not None else None
            if first is not None:
                gs = _with_operating_point(first, merged)
            else:
                fkey = _family_key(merged)
                family = families.get(fkey) if fkey is not None else None
                if family is not None:
                    gs = _from_family(family, merged, f"variant {i}")
                else:
                    gs = gearset_from_mapping(merged, source=f"variant {i}", check_physics=False)
                geometry(gs)
                if key is not None:
                    parsed[key] = gs
                if family is None and fkey is not None:
                    families[fkey] = (gs, merged)
            out.append(gs)
            errs.append("")
        except InputError as exc:
            out.append(None)
            errs.append(str(exc))
        runs.append(run)
    return out, runs, errs


def _parse_key(data: dict, layouts: dict | None = None):
    """The row's parameters other than the operating point (hashable), or None if they cannot be a key:
    names, value type names and values (lists as tuples), equal exactly when those of the rows are.
    ``layouts`` keeps, per tuple of row names, the key's names and the operating point's positions."""
    names = tuple(data)
    layouts = {} if layouts is None else layouts
    layout = layouts.get(names)
    if layout is None:
        drop = [i for i, k in enumerate(names) if k in OPERATING_POINT_FIELDS]
        layout = layouts[names] = (tuple(k for k in names if k not in OPERATING_POINT_FIELDS), drop[::-1])
    kept, drop = layout
    values = list(data.values())
    for i in drop:
        del values[i]
    values = tuple(values)
    try:
        key = (kept, tuple(map(_TYPE_NAME, values)), values)
        hash(key)
        return key
    except TypeError:
        pass
    try:
        key = (kept, tuple(map(_TYPE_NAME, values)), tuple(tuple(v) if isinstance(v, list) else v for v in values))
        hash(key)
    except TypeError:
        return None
    return key

_TYPE_NAME = operator.attrgetter("__class__.__name__")
_RUN_SET = frozenset(RUN_SETTING_COLUMNS)
_SCALAR_TYPES = frozenset((float, int, str, bool, list, type(None)))


# Parameters that gearset_from_values reads across fields (the topology, the number of halves, the
# model, the planet count that the pin-error lists are checked against): a family shares their values.
_CROSS_CHECKED = frozenset(("topology", "halves", "model", "n_planets"))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _family_key(data: dict):
    """The row's parameter names, value types and every value but its plain numbers (hashable), or None.

    gearset_from_values checks a plain number on its own (type and range, :func:`check_value`) and reads
    it in no check across parameters (those read names, None-ness and the values of :data:`_CROSS_CHECKED`
    and of lists), so rows with one family key pass or fail those checks alike."""
    values = tuple(data.values())
    types = tuple(map(_TYPE_NAME, values))
    try:
        key = (tuple(data), types,
               tuple(None if t in _PLAIN and k not in _CROSS_CHECKED else repr(v) if t == "list" else v
                     for k, t, v in zip(data, types, values)))
        hash(key)
    except TypeError:
        return None
    return key


_PLAIN = frozenset(("float", "int"))


def _from_family(family: tuple, data: dict, source: str) -> GearSet:
    """The gear set gearset_from_values makes of ``data``, from ``family`` = (gear set, its row) of the
    same family key: the numbers that differ are checked as gearset_from_values checks them, in the
    row's order (the first bad one is the error it would raise), the rest are the family's checked values."""
    first, raw = family
    changes = {}
    for k, v in data.items():
        r = raw[k]
        # equal values are the family's, but for the sign of a zero (0.0 and -0.0 are equal)
        if v == r and (v != 0 or not _is_number(v) or math.copysign(1.0, v) == math.copysign(1.0, r)):
            continue
        if not _is_number(v):
            continue                  # not a plain number: equal to the family's by the family key
        try:
            changes[k] = check_value(k, v)
        except InputError as exc:
            raise exc.located(source=source, lines=None) from None
    return _copy_with(first, changes)


def _copy_with(gs: GearSet, changes: dict) -> GearSet:
    """dataclasses.replace(gs, **changes) for checked values: GearSet has no __post_init__, and
    replace re-runs __init__ over all its fields, the larger part of parsing a row that repeats another."""
    new = object.__new__(GearSet)
    new.__dict__.update(gs.__dict__)
    new.__dict__.update(changes)
    return new


def _with_operating_point(first: GearSet, data: dict) -> GearSet:
    """``first`` (parsed and checked from a row equal to this one but for speed and backlash) with this
    row's speed and backlash, each validated as gearset_from_mapping validates it (the geometry does not
    read them, so the physics check of ``first`` holds)."""
    return _copy_with(first, {f: check_value(f, data[f]) if f in data else GearSet.__dataclass_fields__[f].default
                              for f in OPERATING_POINT_FIELDS})


def _parameter_row(gs: GearSet) -> dict:
    """gs.to_dict() (tuples as lists), read from the instance's fields in their order."""
    d = gs.__dict__
    return {f: list(v) if isinstance(v, tuple) else v for f in PARAMETER_NAMES for v in (d[f],)}


def _solver_options(solver: str | Mapping[str, Any] | None) -> tuple[str, RunSettings, dict]:
    """(method, base run settings, call options) from ``solver``; unknown keys are an InputError."""
    if solver is None:
        return "taichi", RunSettings(), {}
    if isinstance(solver, str):
        opts: dict = {"method": solver}
    elif isinstance(solver, Mapping):
        opts = dict(solver)
    else:
        raise InputError(f"expected a method name or a mapping, got {type(solver).__name__}", key="solver")
    method = opts.pop("method", "taichi")
    if method not in METHODS:
        raise InputError(f"unknown method {method!r} ({' | '.join(METHODS)})", key="solver.method")
    flat = {k: opts.pop(k) for k in list(opts) if k not in CALL_OPTIONS}
    base = opts.pop("settings", None)
    try:
        if isinstance(base, Mapping):
            try:
                base = RunSettings.from_mapping(base, scopes=("run",))
            except InputError as exc:
                raise exc.located(key_prefix="settings") from None
        elif base is not None and not isinstance(base, RunSettings):
            raise InputError(f"expected RunSettings or a mapping, got {type(base).__name__}", key="settings")
        base = base or RunSettings()
        if flat:
            RunSettings.from_mapping(flat, scopes=("run",))       # names and values checked here
            base = replace(base, **flat)
    except InputError as exc:
        raise exc.located(key_prefix="solver") from None
    return method, base, opts


def simulate(variants: Any, solver: str | Mapping[str, Any] | None = None,
             outputs: Iterable[str] | None = None, *, gearset: str | Mapping | GearSet | None = None):
    """Simulate a batch of variants; one row per variant, the columns of docs/results.md.

    variants: a GearSet, a list of GearSets or parameter mappings, or a table (pandas DataFrame,
      pyarrow Table, dict of columns) whose columns are gear-set parameter names (docs/model.md) or
      run settings (RunSettings fields such as transient_periods, steps_per_period), per row. Missing
      values (None, NaN) take the base's. An unknown column is an InputError naming it. Rows that are
      not a valid gear set come back with status 'failed' and the reason.
    solver: None or 'taichi' (the ensemble), 'reference' (numpy RK4, one variant at a time), 'dop853'
      (scipy, rtol 1e-10), or a mapping of {'method': one of those, any RunSettings field
      (steps_per_period, precision, lyapunov, memory_budget_mb, ...), 'settings': a RunSettings or
      mapping to start from, 'threads': int, 'initial_states': [...], 'time_series_rows': [...],
      'decimate': int}. An unknown key is an InputError naming it.
    outputs: extra column groups: 'harmonics' (harm_um_{mesh}_l{l}q{q}), 'poincare' (array columns
      poincare_defl_um, poincare_rate_mm_s of shape (P, meshes)), 'final_state' (final_q_m,
      final_qd_m_s arrays). The summary is always included.
    gearset: the base gear set of the table rows (a preset name, a YAML file, a mapping or a GearSet):
      a table of the varied columns alone is then enough.
    """
    method, base, opts = _solver_options(solver)
    want = set(outputs or ())
    bad = want - set(OUTPUT_GROUPS)
    if bad:
        raise InputError(f"unknown outputs {sorted(bad)}; choose from {', '.join(OUTPUT_GROUPS)}", key="outputs")
    base_params = _base_parameters(gearset)

    model_of = ModelCache()
    gsets, run_over, errs = _variants(variants, base_params, model_of.geometry)
    settings_of: dict = {}
    summaries: dict = {}
    # Per row: its model, summary columns and run settings, or why it failed (with the summary, if that
    # much was computed).
    ok_idx, models, settings, sums = [], [], [], []
    failed: dict[int, tuple[dict | None, str]] = {}
    for i, (gs, over, err) in enumerate(zip(gsets, run_over, errs)):
        if gs is None:
            failed[i] = (None, err)
            continue
        summary = None
        try:
            model = model_of(gs)
            summary = _summary(model, summaries)
            st = _row_settings(base, over, settings_of) if over else base
        except (InputError, ValueError, np.linalg.LinAlgError) as exc:
            failed[i] = (summary, str(exc))
            continue
        ok_idx.append(i)
        models.append(model)
        settings.append(st)
        sums.append(summary)

    if method == "taichi" and not want and not failed and models:
        return _frame_by_columns(gsets, sums, _run_batch(models, settings, opts))
    rows: list[dict] = [{} for _ in gsets]
    for i, (summary, err) in failed.items():
        if gsets[i] is None:
            rows[i] = {"status": "failed", "status_detail": err}
        else:
            rows[i] = {**_parameter_row(gsets[i]), **(summary or {}), "status": "failed", "status_detail": err}
    for i, summary in zip(ok_idx, sums):
        rows[i] = {**_parameter_row(gsets[i]), **summary}
    timings: dict = {}
    if ok_idx:
        if method == "taichi":
            timings = _run_taichi(models, settings, ok_idx, rows, want, opts)
        else:
            _run_reference(models, settings, ok_idx, rows, want, "dop853" if method == "dop853" else "rk4")
    frame = pd.DataFrame(rows)
    # Seconds of the ensemble's preparation, kernel and result reduction (bench/throughput.py reads them).
    frame.attrs["timings_s"] = dict(timings)
    return frame


def _run_batch(models, settings, opts):
    return run_batch(models, settings, initial_states=opts.get("initial_states"),
                     time_series_rows=opts.get("time_series_rows", ()), decimate=opts.get("decimate", 1),
                     threads=opts.get("threads"))


def _frame_by_columns(gsets, sums, res) -> pd.DataFrame:
    """The frame of a batch whose rows all ran, built column by column: the same frame as the rows'
    (``tests/test_simulate_frame.py``) without a dict per row. Columns that apply to some rows only
    (mixed topologies or meshes) are left out of the rows without them, so such a batch is joined row
    by row."""
    result = res.columns()
    keys = tuple(sums[0])
    if any(tuple(d) != keys for d in sums) or any(
            v is None for k, vals in result.items() if k != "lyapunov_1_s" for v in vals):
        frame = pd.DataFrame([{**_parameter_row(gs), **d, **r} for gs, d, r in zip(gsets, sums, res.rows())])
    else:
        cols: dict[str, list] = {}
        for f in PARAMETER_NAMES:
            vals = [gs.__dict__[f] for gs in gsets]
            cols[f] = [list(v) if isinstance(v, tuple) else v for v in vals]
        for k in keys:
            cols[k] = [d[k] for d in sums]
        if all(v is None for v in result["lyapunov_1_s"]):
            del result["lyapunov_1_s"]                 # as the rows leave it out where not computed
        cols.update(result)
        frame = pd.DataFrame(cols)
    # Seconds of the ensemble's preparation, kernel and result reduction (bench/throughput.py reads them).
    frame.attrs["timings_s"] = dict(res.timings)
    return frame


def _summary(model, cache: dict) -> dict:
    """summary_columns(model), computed once per geometry, mesh stiffness and load of a batch: of what
    it reads, speed enters only mesh_frequency_hz, set per row (the models of a batch are alive while
    ``cache`` is, so the id of a geometry names it)."""
    if type(model) is not Model:
        return summary_columns(model)
    key = (id(model.geometry), model.kinds, model.k_mean.tobytes(), model.kind_index.tobytes(), model.F0,
           model.n_dof)
    out = cache.get(key)
    if out is None:
        out = cache[key] = summary_columns(model)
        return out
    out = dict(out)
    out["mesh_frequency_hz"] = model.omega_m / (2.0 * math.pi)
    return out


def _row_settings(base: RunSettings, over: dict, cache: dict) -> RunSettings:
    """``base`` with a row's run-setting overrides: one object per distinct override."""
    try:
        key = tuple(sorted((k, type(v).__name__, v) for k, v in over.items()))
        hash(key)
    except TypeError:
        return replace(base, **over)
    st = cache.get(key)
    if st is None:
        st = cache[key] = replace(base, **over)
    return st


def _run_taichi(models, settings, ok_idx, rows, want, opts) -> dict:
    res = _run_batch(models, settings, opts)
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
