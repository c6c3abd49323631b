"""One chunk of a study: rebuild its variants from the study, integrate them, return rows and arrays.

A chunk is a pure function of (study, variant indices, initial states), so it gives the same bits in
this process, in a resumed run and on a Dask worker.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from herringbone.integrate.ensemble import run_batch
from herringbone.model.derived import summary_columns
from herringbone.parameters.run_settings import FACTOR_SETTINGS, RunSettings
from herringbone.study.designs import design_table, resolve_row
from herringbone.study.orbit_chunks import run_orbit_chunk
from herringbone.study.schema import Study


@dataclass
class ChunkOutput:
    frame: object                  # pandas DataFrame, one row per variant of the chunk
    arrays: dict                   # name -> ndarray, first axis the chunk's variants
    compute_s: float
    tables: dict = field(default_factory=dict)   # name -> DataFrame (continuation: branches, special_points)


_TABLES: dict[str, tuple] = {}
# The study object last seen, its design rows and its variants as resolved so far: the runner checks
# every variant before the first chunk and the chunks then ask for them again (the study is frozen, so
# the same object always resolves to the same variants; the fingerprint is a hash of the whole study).
_LAST: dict = {"study": None, "rows": (), "resolved": {}}
RESOLVED_CACHE_MAX = 65536          # variants kept per study (a few kB each); beyond, resolved again


def _table(study: Study) -> tuple:
    """The study's design rows, built once per process (per study fingerprint)."""
    if study is _LAST["study"]:
        return _LAST["rows"]
    key = study.fingerprint()
    if key not in _TABLES:
        if len(_TABLES) > 4:
            _TABLES.clear()
        _TABLES[key] = tuple(design_table(study))
    _LAST.update(study=study, rows=_TABLES[key], resolved={})
    return _TABLES[key]


def variant(study: Study, index: int):
    """(GearSet, factor columns) of one variant."""
    rows = _table(study)
    done = _LAST["resolved"]
    out = done.get(index)
    if out is None:
        out = resolve_row(study, rows[index], index)
        if len(done) < RESOLVED_CACHE_MAX:
            done[index] = out
    return out[0], dict(out[1])          # the gear set is frozen; the columns are the caller's to change


def run_settings_for(study: Study, cols: dict) -> RunSettings:
    """The study's settings with the variant's own values of the run settings that are factors."""
    varied = {k: cols[k] for k in FACTOR_SETTINGS if k in cols}
    return replace(study.solver, **varied) if varied else study.solver


def chunk_variants(study: Study, indices) -> tuple[list, list[dict], list[RunSettings]]:
    """Gear sets, factor columns and run settings of the variants ``indices`` of a study."""
    gearsets, cols, settings = [], [], []
    for i in indices:
        gs, c = variant(study, i)
        gearsets.append(gs)
        cols.append(c)
        settings.append(run_settings_for(study, c))
    return gearsets, cols, settings


def run_chunk(study: Study, indices: list[int], initial_states: list | None = None,
              series_rows: tuple[int, ...] = ()) -> ChunkOutput:
    """Integrate the variants ``indices`` (global variant numbers) of a study."""
    if study.solver.method in ("shooting", "continuation"):
        t0 = time.perf_counter()
        gearsets, factor_cols, settings = chunk_variants(study, indices)
        orb = run_orbit_chunk(study, list(indices), gearsets, factor_cols, settings, initial_states)
        return ChunkOutput(frame=orb.frame, arrays=orb.arrays, compute_s=time.perf_counter() - t0, tables=orb.tables)

    t0 = time.perf_counter()
    gearsets, factor_cols, settings = chunk_variants(study, indices)
    local_series = [k for k, i in enumerate(indices) if i in series_rows]
    ts = study.outputs.time_series
    res = run_batch(gearsets, settings, initial_states=initial_states, time_series_rows=local_series,
                    decimate=ts.decimate)
    rows = res.rows()
    records = []
    for k, i in enumerate(indices):
        rec = {"variant": int(i)}
        rec.update(factor_cols[k])
        rec.update(summary_columns(res.models[k]))
        rec.update(rows[k])
        rec["diverged_at_s"] = float(res.diverged_at_s[k])
        if initial_states is not None and initial_states[k] is not None:
            rec["initial_state"] = "previous"
        records.append(rec)
    frame = pd.DataFrame.from_records(records)
    P_keep = study.outputs.poincare_points
    pd_um, pr = res.poincare_defl_um, res.poincare_rate_mm_s
    if P_keep is not None and P_keep < pd_um.shape[1]:
        pd_um, pr = pd_um[:, -P_keep:], pr[:, -P_keep:]
    arrays = {
        "variant": np.asarray(indices, dtype=np.int64),
        "poincare_defl_um": pd_um,
        "poincare_rate_mm_s": pr,
        "harmonics_um": res.harmonics_um,
        "final_q_m": res.final_q_m,
        "final_qd_m_s": res.final_qd_m_s,
    }
    for k in local_series:
        g = int(indices[k])
        series = res.series.get(k, {})
        keep = None
        if ts.periods is not None:
            keep = max(1, ts.periods * res.runs[k].steps_per_period // ts.decimate)
        for name, arr in series.items():
            arr = np.asarray(arr)
            arrays[f"ts{g:07d}_{name}"] = arr[-keep:] if keep else arr
    return ChunkOutput(frame=frame, arrays=arrays, compute_s=time.perf_counter() - t0)
