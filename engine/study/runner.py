"""Running a study: local or Dask execution of its chunk plan (herringbone.study.plan), progress,
Ctrl-C, resume, finalisation."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from herringbone.errors import InputError
from herringbone.integrate.ensemble import convergence_check
from herringbone.model.assembly import assemble
from herringbone.results.store import ORBIT_TABLES, ResultsDir, new_manifest, translational_columns
from herringbone.study.designs import count_variants, design_table, pin_level_text
from herringbone.study.execute import run_chunk, run_settings_for, variant
from herringbone.study.optimize import run_optimize
from herringbone.study.plan import ChunkPlan, initial_states, plan_chunks, record_chunk
from herringbone.study.schema import Study
from herringbone.study.sensitivity import sobol_indices
from herringbone.study.session import RUN_FILES, Progress, StopFlag, refuse_foreign_dir, reuse_results_dir

EXIT_INTERRUPTED = 130


def check_variants(study: Study) -> None:
    """Resolve every variant (named helix angles, physics of the whole gear set); raise InputError,
    located at the factor's line, for the first one that is not a valid gear set."""
    for i in range(count_variants(study)):
        try:
            variant(study, i)
        except InputError as exc:
            raise exc.located(lines=study.lines) from None


def _cell(v, planet: int | None = None):
    """A design-table value as variants.parquet holds it: lists (a per-planet pin error) as text, a
    one-planet pin error as ``p1=25``, so that the file alone rebuilds the variant."""
    if planet is not None:
        return pin_level_text(planet, v)
    if isinstance(v, tuple):
        v = list(v)
    return str(v) if isinstance(v, (list, dict)) else v


def prepare(study: Study, out_dir: Path, *, resume: bool, restart: bool,
            study_text: str) -> tuple[ResultsDir, dict, list[ChunkPlan]]:
    store = ResultsDir(out_dir)
    plans = plan_chunks(study)
    n = count_variants(study)
    existed = store.exists()
    manifest = reuse_results_dir(store, study, out_dir, resume=resume, restart=restart)
    if manifest is not None:
        return store, manifest, plans
    if not existed:
        refuse_foreign_dir(out_dir, RUN_FILES, study.path)
    out_dir.mkdir(parents=True, exist_ok=True)
    resolved = study.resolved()
    store.write_text("study.yaml", "# resolved study: every default filled in\n"
                     + yaml.safe_dump(resolved, sort_keys=False))
    store.write_text("study.source.yaml", study_text)
    one_planet = {f.name: f.planet for f in study.factors if f.planet is not None}
    table = pd.DataFrame.from_records([{"variant": i, **{k: _cell(v, one_planet.get(k)) for k, v in r.items()}}
                                       for i, r in enumerate(design_table(study))])
    for c in table.columns:             # levels mixing numbers and names (helix_angle_deg: [16, beta0_sp])
        if table[c].dtype == object and table[c].map(type).nunique() > 1:
            table[c] = table[c].map(lambda v: v if v is None or isinstance(v, str) else str(v))
    store.write_table("variants.parquet", table)
    manifest = new_manifest(study, n, len(plans))
    store.write_manifest(manifest)
    return store, manifest, plans


def run_study(study: Study, out_dir: str | Path, *, resume: bool = False, restart: bool = False,
              workers: int | None = None, scheduler: str | None = None, stream=None,
              study_text: str = "") -> int:
    """Run (or resume) a study into ``out_dir``; returns the process exit status (0, or 130 if stopped).

    The run holds the directory's lock from before its first write to its end: a second run on the same
    directory (or a ``--resume`` while this one runs) is refused with an InputError naming this pid."""
    out_dir = Path(out_dir)
    if scheduler:
        from herringbone.study.distributed import check_scheduler  # imports dask: only when asked for

        check_scheduler(scheduler)
    if study.optimize is not None:
        return run_optimize(study, out_dir, resume=resume, restart=restart, stream=stream, study_text=study_text,
                            workers=workers, scheduler=scheduler)
    check_variants(study)               # every variant a valid gear set, before anything is written
    refuse_foreign_dir(out_dir, RUN_FILES, study.path)
    with ResultsDir(out_dir).lock():
        return _run_locked(study, out_dir, resume=resume, restart=restart, workers=workers,
                           scheduler=scheduler, stream=stream, study_text=study_text)


def _run_locked(study: Study, out_dir: Path, *, resume: bool, restart: bool, workers: int | None,
                scheduler: str | None, stream, study_text: str) -> int:
    store, manifest, plans = prepare(study, out_dir, resume=resume, restart=restart, study_text=study_text)
    n = manifest["n_variants"]
    done_chunks = {p.index for p in plans if store.chunk_done(p.index)}
    manifest["chunks_done"] = len(done_chunks)      # the files decide: a kill may land before the manifest
    done_variants = sum(len(p.variants) for p in plans if p.index in done_chunks)
    progress = Progress(n, done_variants, stream=stream)
    series_rows = tuple(study.outputs.time_series.rows)
    t_wall0 = time.monotonic()
    if resume and done_chunks:
        progress.message(f"resuming: {len(done_chunks)} of {len(plans)} chunks already done")
    todo = [p for p in plans if p.index not in done_chunks]

    def n_coords_of(v: int) -> int:
        gs, _ = variant(study, v)
        if gs.is_translational:
            # the supports decide which coordinates exist (docs/model.md section 8): the model counts them
            return assemble(gs).n_coords
        if gs.is_planetary:
            return gs.halves * (gs.n_planets + 1) + 1
        return 2 * gs.halves

    stopped = False
    with StopFlag() as stop:
        if scheduler or workers:
            from herringbone.study.distributed import run_distributed  # imports dask

            stopped = run_distributed(study, store, todo, done_chunks, progress, stop, series_rows,
                                      n_coords_of, workers=workers, scheduler=scheduler, manifest=manifest)
        else:
            cache: dict = {}
            for plan in todo:
                if stop.requested:
                    stopped = True
                    break
                init = initial_states(store, plan, cache, n_coords_of)
                out = run_chunk(study, list(plan.variants), init, series_rows)
                record_chunk(store, manifest, plan, out, progress)
    manifest["timings"]["wall_s"] = manifest["timings"].get("wall_s", 0.0) + (time.monotonic() - t_wall0)
    if stopped or not all(store.chunk_done(p.index) for p in plans):
        store.write_manifest(manifest)
        progress.message(f"stopped: {manifest['chunks_done']} of {len(plans)} chunks written to {out_dir}; "
                         f"continue with: herringbone run {study.path} --out {out_dir} --resume")
        return EXIT_INTERRUPTED
    finalize(study, store, manifest, plans)
    c = manifest["counts"]
    progress.message(f"done: {n} variants ({c['ok']} ok, {c['diverged']} diverged, {c['failed']} failed) "
                     f"in {manifest['timings']['wall_s']:.1f} s -> {out_dir}")
    return 0


def finalize(study: Study, store: ResultsDir, manifest: dict, plans: list[ChunkPlan]) -> None:
    """Merge chunks into summary.parquet, arrays.npz and time_series.npz, in variant order."""
    indices = [p.index for p in plans]
    merged = store.merge_chunks(indices)
    tables = ({name: store.merge_table(name, indices) for name in ORBIT_TABLES}
              if study.solver.method == "continuation" else {})
    store.write_final(merged, tables)
    summary = merged.summary
    counts = summary["status"].value_counts().to_dict()
    manifest["counts"] = {"ok": int(counts.get("ok", 0)), "diverged": int(counts.get("diverged", 0)),
                          "failed": int(counts.get("failed", 0))}
    manifest["complete"] = True
    manifest["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    tr_cols = translational_columns(summary.columns)
    if tr_cols or "model" in summary:
        # which rows are which model, and the columns only translational rows have (NaN elsewhere)
        kinds = summary["model"] if "model" in summary else pd.Series(["translational"] * len(summary))
        manifest["models"] = {str(k): int(v) for k, v in kinds.value_counts().sort_index().items()}
        manifest["translational_columns"] = tr_cols
    notes = sorted({d for d in summary.get("status_detail", pd.Series(dtype=str)).dropna() if d})
    manifest["notes"] = notes[:20]
    if study.design.kind == "sensitivity":
        manifest["sensitivity"] = sensitivity_report(study, summary)
    if study.solver.convergence_check:
        manifest["convergence"] = convergence_report(study, summary)
    store.write_manifest(manifest)


def sensitivity_report(study: Study, summary) -> dict:
    d = len(study.factors)
    out = {}
    for name in study.design.outputs:
        if name not in summary:
            continue
        y = summary[name].to_numpy(dtype=float)
        idx = sobol_indices(y, study.design.n, d, study.design.bootstrap, study.design.seed)
        out[name] = {f.name: {k: float(v[j]) for k, v in idx.items() if k != "n_used"}
                     for j, f in enumerate(study.factors)}
        out[name]["_n_used"] = int(idx["n_used"][0])
    return out


def convergence_report(study: Study, summary, n_probe: int = 8) -> dict:
    """Halve the step on a spread of variants and compare peak Kv (the study's convergence check): each
    probe from its own resolved steps per period (a study may vary steps_per_period)."""
    ok = summary.index[summary["status"] == "ok"].to_numpy()
    if ok.size == 0:
        return {"checked": 0}
    pick = ok[np.linspace(0, ok.size - 1, min(n_probe, ok.size)).round().astype(int)]
    gss, settings = [], []
    for i in pick:
        gs, cols = variant(study, int(summary.loc[i, "variant"]))
        gss.append(gs)
        settings.append(run_settings_for(study, cols))
    table = convergence_check(gss, settings)
    return {"checked": int(len(pick)), "variants": [int(summary.loc[i, "variant"]) for i in pick],
            "table": table.to_dict(orient="records"),
            "max_rel_change": float(np.nanmax(table["rel_change"].to_numpy(dtype=float)))
            if table["rel_change"].notna().any() else None}


