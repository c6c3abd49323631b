"""Running a study: chunk planning, local or Dask execution, progress, Ctrl-C, resume, finalisation.

Chunks are planned from the study alone (never from the number of workers), so a resumed or
distributed run cuts the work exactly as an uninterrupted local one and gives the same bits. A sweep
continues each branch (one combination of the other factors) along the swept factor: chunk (level k,
branch group g) starts from the end states of chunk (k - 1, g).
"""

from __future__ import annotations

import math
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from herringbone.errors import InputError
from herringbone.study.designs import count_variants, design_table
from herringbone.study.execute import ChunkOutput, run_chunk
from herringbone.study.schema import Study
from herringbone.results.store import ResultsDir, new_manifest, write_npz, write_parquet, atomic_write_text

DEFAULT_CHUNK = 1024
_OWN_FILES = {"study.yaml", "study.source.yaml", "variants.parquet", "manifest.json", "chunks"}
EXIT_INTERRUPTED = 130


@dataclass(frozen=True)
class ChunkPlan:
    index: int
    variants: tuple[int, ...]
    predecessors: tuple[int, ...] | None = None      # per variant: the variant whose end state starts it
    depends: int | None = None                        # chunk holding those predecessors


def chunk_size(study: Study) -> int:
    if study.solver.chunk_variants:
        return study.solver.chunk_variants
    from herringbone.model.assembly import assemble
    from herringbone.parameters.gearset import gearset_from_mapping

    gs = gearset_from_mapping(study.base)
    m = len(assemble(gs).mesh_names)
    o = study.outputs
    P = study.solver.record_periods
    per_variant = 8 * (2 * P * m + m * o.harmonics * o.subharmonics + 12 * m + 4 * (2 * m + 8))
    by_budget = int(study.solver.memory_budget_mb * 1e6 / max(per_variant, 1) / 4)
    return max(1, min(DEFAULT_CHUNK, by_budget))


def sweep_branches(study: Study, rows: list[dict]) -> dict[tuple, list[int]]:
    """Variants grouped by branch: one combination of every factor but the swept one (and direction)."""
    fac = study.sweep.factor
    branches: dict[tuple, list[int]] = {}
    for i, r in enumerate(rows):
        key = tuple((k, str(v)) for k, v in r.items() if k != fac)
        branches.setdefault(key, []).append(i)
    return branches


def plan_chunks(study: Study) -> list[ChunkPlan]:
    n = count_variants(study)
    size = chunk_size(study)
    if study.sweep is None:
        return [ChunkPlan(index=k, variants=tuple(range(s, min(s + size, n))))
                for k, s in enumerate(range(0, n, size))]
    if study.solver.method == "continuation":
        return _plan_branch_chunks(study, size)
    rows = design_table(study)
    fac = study.sweep.factor
    blist = []
    for key, members in sweep_branches(study, rows).items():
        direction = dict(key).get("sweep_direction", "up")
        members = sorted(members, key=lambda i: (float(rows[i][fac]), i), reverse=(direction == "down"))
        blist.append(members)
    n_levels = max(len(b) for b in blist)
    groups = [blist[g:g + size] for g in range(0, len(blist), size)]
    plans: list[ChunkPlan] = []
    prev_index: dict[int, int] = {}
    for level in range(n_levels):
        for g, group in enumerate(groups):
            members = [b for b in group if level < len(b)]
            if not members:
                continue
            variants = tuple(b[level] for b in members)
            preds = tuple(b[level - 1] for b in members) if level > 0 else None
            idx = len(plans)
            plans.append(ChunkPlan(index=idx, variants=variants, predecessors=preds,
                                   depends=prev_index.get(g) if level > 0 else None))
            prev_index[g] = idx
    return plans


def _plan_branch_chunks(study: Study, size: int) -> list[ChunkPlan]:
    """Continuation: each chunk holds whole branches (all speed levels of some combinations of the other
    factors), computed in one go; no chunk depends on another."""
    plans: list[ChunkPlan] = []
    cur: list[int] = []
    for members in sweep_branches(study, design_table(study)).values():
        if cur and len(cur) + len(members) > size:
            plans.append(ChunkPlan(index=len(plans), variants=tuple(cur)))
            cur = []
        cur.extend(members)
    if cur:
        plans.append(ChunkPlan(index=len(plans), variants=tuple(cur)))
    return plans


class Progress:
    """Variants done, rate and ETA: a bar on a terminal, plain log lines otherwise."""

    def __init__(self, total: int, done: int, stream=None, label: str = ""):
        self.total = total
        self.start_done = done
        self.done = done
        self.t0 = time.monotonic()
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.label = label

    def _eta(self) -> tuple[float, str]:
        dt = max(time.monotonic() - self.t0, 1e-9)
        rate = (self.done - self.start_done) / dt
        left = self.total - self.done
        eta = left / rate if rate > 0 else float("inf")
        eta_s = "?" if not math.isfinite(eta) else time.strftime("%H:%M:%S", time.gmtime(eta))
        return rate, eta_s

    def update(self, n_new: int, note: str = "") -> None:
        self.done += n_new
        rate, eta = self._eta()
        if self.tty:
            width = 30
            filled = int(width * self.done / max(self.total, 1))
            bar = "#" * filled + "." * (width - filled)
            self.stream.write(f"\r{self.label}[{bar}] {self.done}/{self.total} variants  {rate:,.0f}/s  ETA {eta} ")
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            self.stream.write(f"{self.label}{self.done}/{self.total} variants done, {rate:,.1f} variants/s, "
                              f"ETA {eta}{(' ' + note) if note else ''}\n")
        self.stream.flush()

    def message(self, text: str) -> None:
        if self.tty:
            self.stream.write("\n")
        self.stream.write(text + "\n")
        self.stream.flush()


class _StopFlag:
    """First Ctrl-C: finish the chunk in flight, write it, stop. Second Ctrl-C: stop at once."""

    def __init__(self):
        self.requested = False
        self._old = None

    def __enter__(self):
        def handler(signum, frame):
            if self.requested:
                raise KeyboardInterrupt
            self.requested = True
            sys.stderr.write("\ninterrupt: stopping after the chunk in flight (Ctrl-C again to abort)\n")
            sys.stderr.flush()

        try:
            self._old = signal.signal(signal.SIGINT, handler)
        except ValueError:          # not the main thread
            self._old = None
        return self

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


def _initial_states(store: ResultsDir, plan: ChunkPlan, cache: dict, n_coords_of) -> list | None:
    if plan.predecessors is None:
        return None
    if plan.depends not in cache:
        cache.clear()
        arrs = store.read_chunk_arrays(plan.depends)
        frame = store.read_chunk_frame(plan.depends)
        cache[plan.depends] = (arrs, dict(zip(frame["variant"], frame["status"])))
    arrs, status = cache[plan.depends]
    pos = {int(v): k for k, v in enumerate(arrs["variant"])}
    out = []
    for v, p in zip(plan.variants, plan.predecessors):
        k = pos[int(p)]
        n = n_coords_of(v)
        q, qd = arrs["final_q_m"][k, :n], arrs["final_qd_m_s"][k, :n]
        if status.get(p) != "ok" or not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            out.append(None)        # the neighbour failed: this point starts afresh (status_detail says so)
        else:
            out.append((q.copy(), qd.copy()))
    return out


def check_variants(study: Study) -> None:
    """Resolve every variant (named helix angles, physics of the whole gear set); raise InputError,
    located at the factor's line, for the first one that is not a valid gear set."""
    from herringbone.study.execute import variant

    for i in range(count_variants(study)):
        try:
            variant(study, i)
        except InputError as exc:
            raise exc.located(lines=study.lines) from None


def prepare(study: Study, out_dir: Path, *, resume: bool, restart: bool, study_text: str) -> tuple[ResultsDir, dict, list[ChunkPlan]]:
    store = ResultsDir(out_dir)
    check_variants(study)               # every variant a valid gear set, before anything is written
    plans = plan_chunks(study)
    n = count_variants(study)
    if store.exists():
        manifest = store.read_manifest()
        if restart:
            store.clear()
        elif manifest.get("fingerprint") != study.fingerprint():
            raise InputError(f"{out_dir} holds results of a different study (or of this study before it "
                             f"changed); use --restart to start over there, or choose another --out",
                             source=study.path)
        elif not resume:
            if manifest.get("complete"):
                raise InputError(f"{out_dir} already holds the complete results of this study; use --resume "
                                 f"(nothing to do) or --restart", source=study.path)
            raise InputError(f"{out_dir} holds an unfinished run of this study; use --resume to continue it, "
                             f"or --restart to start over", source=study.path)
        else:
            return store, manifest, plans
    elif out_dir.exists() and any(p.name not in _OWN_FILES and not p.name.startswith(".")
                                  for p in out_dir.iterdir()):
        # A directory holding only our own files without a manifest is a start that died before its
        # first write of the manifest: it is safe to begin again there.
        raise InputError(f"{out_dir} exists and is not a herringbone results directory; choose another --out",
                         source=study.path)
    out_dir.mkdir(parents=True, exist_ok=True)
    import yaml

    resolved = study.resolved()
    atomic_write_text(out_dir / "study.yaml", "# resolved study: every default filled in\n"
                      + yaml.safe_dump(resolved, sort_keys=False))
    atomic_write_text(out_dir / "study.source.yaml", study_text)
    import pandas as pd

    table = pd.DataFrame.from_records([{"variant": i, **{k: (v if not isinstance(v, (list, dict)) else str(v))
                                                          for k, v in r.items()}}
                                       for i, r in enumerate(design_table(study))])
    for c in table.columns:             # levels mixing numbers and names (helix_angle_deg: [16, beta0_sp])
        if table[c].dtype == object and table[c].map(type).nunique() > 1:
            table[c] = table[c].map(lambda v: v if v is None or isinstance(v, str) else str(v))
    write_parquet(out_dir / "variants.parquet", table)
    manifest = new_manifest(study, n, len(plans))
    store.write_manifest(manifest)
    return store, manifest, plans


def run_study(study: Study, out_dir: str | Path, *, resume: bool = False, restart: bool = False,
              workers: int | None = None, scheduler: str | None = None, stream=None,
              study_text: str = "") -> int:
    """Run (or resume) a study into ``out_dir``; returns the process exit status (0, or 130 if stopped)."""
    out_dir = Path(out_dir)
    if scheduler:
        from herringbone.study.distributed import check_scheduler

        check_scheduler(scheduler)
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
    from herringbone.study.execute import variant

    def n_coords_of(v: int) -> int:
        gs, _ = variant(study, v)
        if gs.is_planetary:
            return gs.halves * (gs.n_planets + 1) + 1
        return 2 * gs.halves

    stopped = False
    with _StopFlag() as stop:
        if scheduler or workers:
            from herringbone.study.distributed import run_distributed

            stopped = run_distributed(study, store, todo, done_chunks, progress, stop, series_rows,
                                      n_coords_of, workers=workers, scheduler=scheduler, manifest=manifest)
        else:
            cache: dict = {}
            for plan in todo:
                if stop.requested:
                    stopped = True
                    break
                init = _initial_states(store, plan, cache, n_coords_of)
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


def record_chunk(store: ResultsDir, manifest: dict, plan: ChunkPlan, out: ChunkOutput, progress: Progress) -> None:
    for name, table in getattr(out, "tables", {}).items():       # continuation: branch tables
        store.chunks.mkdir(parents=True, exist_ok=True)
        write_parquet(store.chunks / f"{name}_{plan.index:06d}.parquet", table)
    store.write_chunk(plan.index, out.frame, out.arrays)
    manifest["chunks_done"] = manifest.get("chunks_done", 0) + 1
    manifest["timings"]["compute_s"] = manifest["timings"].get("compute_s", 0.0) + out.compute_s
    store.write_manifest(manifest)
    bad = int((out.frame["status"] != "ok").sum())
    progress.update(len(plan.variants), note=f"(chunk {plan.index + 1}, {bad} not ok)" if bad else "")


def finalize(study: Study, store: ResultsDir, manifest: dict, plans: list[ChunkPlan]) -> None:
    """Merge chunks into summary.parquet, arrays.npz and time_series.npz, in variant order."""
    import pandas as pd

    frames = [store.read_chunk_frame(p.index) for p in plans]
    summary = pd.concat(frames, ignore_index=True).sort_values("variant", kind="stable").reset_index(drop=True)
    merged: dict[str, list] = {}
    series: dict[str, np.ndarray] = {}
    for p in plans:
        arrs = store.read_chunk_arrays(p.index)
        for k, v in arrs.items():
            if k.startswith("ts"):
                series[k] = v
            else:
                merged.setdefault(k, []).append(v)
    order = np.argsort(np.concatenate(merged["variant"]), kind="stable")
    arrays = {}
    for k, parts in merged.items():
        width = max(a.shape[1] for a in parts) if parts[0].ndim > 1 else None
        if width is not None and any(a.shape[1] != width for a in parts):
            parts = [np.pad(a.astype(float), [(0, 0), (0, width - a.shape[1])] + [(0, 0)] * (a.ndim - 2),
                            constant_values=np.nan) for a in parts]
        arrays[k] = np.concatenate(parts)[order]
    write_npz(store.path / "arrays.npz", arrays)
    if series:
        write_npz(store.path / "time_series.npz", series)
    write_parquet(store.path / "summary.parquet", summary)
    if study.solver.method == "continuation":
        for name in ("branches", "special_points"):
            parts = [pd.read_parquet(p) for p in sorted(store.chunks.glob(f"{name}_*.parquet"))]
            parts = [p for p in parts if len(p)]
            table = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
            write_parquet(store.path / f"{name}.parquet", table)
    counts = summary["status"].value_counts().to_dict()
    manifest["counts"] = {"ok": int(counts.get("ok", 0)), "diverged": int(counts.get("diverged", 0)),
                          "failed": int(counts.get("failed", 0))}
    manifest["complete"] = True
    manifest["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    notes = sorted({d for d in summary.get("status_detail", pd.Series(dtype=str)).dropna() if d})
    manifest["notes"] = notes[:20]
    if study.design.kind == "sensitivity":
        manifest["sensitivity"] = sensitivity_report(study, summary)
    if study.solver.convergence_check:
        manifest["convergence"] = convergence_report(study, summary)
    store.write_manifest(manifest)


def sensitivity_report(study: Study, summary) -> dict:
    from herringbone.study.designs import sobol_indices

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
    """Halve the step on a spread of variants and compare peak Kv (the study's convergence check)."""
    from herringbone.integrate.ensemble import convergence_check
    from herringbone.study.execute import run_settings_for, variant

    ok = summary.index[summary["status"] == "ok"].to_numpy()
    if ok.size == 0:
        return {"checked": 0}
    pick = ok[np.linspace(0, ok.size - 1, min(n_probe, ok.size)).round().astype(int)]
    gss, settings = [], []
    for i in pick:
        gs, cols = variant(study, int(summary.loc[i, "variant"]))
        gss.append(gs)
        settings.append(run_settings_for(study, cols))
    table = convergence_check(gss, settings[0])
    return {"checked": int(len(pick)), "variants": [int(summary.loc[i, "variant"]) for i in pick],
            "table": table.to_dict(orient="records"),
            "max_rel_change": float(np.nanmax(table["rel_change"].to_numpy(dtype=float)))
            if table["rel_change"].notna().any() else None}


