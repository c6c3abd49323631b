"""The chunk plan of a study, and the two steps around a chunk every executor shares: its initial states
(the predecessors' end states in a sweep) and its recording into the results directory.

Chunks are planned from the study alone (never from the number of workers), so a resumed or
distributed run cuts the work exactly as an uninterrupted local one and gives the same bits. A sweep
continues each branch (one combination of the other factors) along the swept factor: chunk (level k,
branch group g) starts from the end states of chunk (k - 1, g).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from herringbone.model.assembly import assemble
from herringbone.parameters.loading import gearset_from_mapping
from herringbone.results.store import ResultsDir
from herringbone.study.designs import count_variants, design_table
from herringbone.study.execute import ChunkOutput
from herringbone.study.schema import Study

DEFAULT_CHUNK = 1024


@dataclass(frozen=True)
class ChunkPlan:
    index: int
    variants: tuple[int, ...]
    predecessors: tuple[int, ...] | None = None      # per variant: the variant whose end state starts it
    depends: int | None = None                        # chunk holding those predecessors


def chunk_size(study: Study) -> int:
    if study.solver.chunk_variants:
        return study.solver.chunk_variants
    gs = gearset_from_mapping(study.base)
    m = len(assemble(gs).mesh_names)
    s = study.solver
    P = s.record_periods
    per_variant = 8 * (2 * P * m + m * s.harmonics * s.subharmonics + 12 * m + 4 * (2 * m + 8))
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


def initial_states(store: ResultsDir, plan: ChunkPlan, cache: dict, n_coords_of) -> list | None:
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


def record_chunk(store: ResultsDir, manifest: dict, plan: ChunkPlan, out: ChunkOutput, progress) -> None:
    """Write a finished chunk (its files, then the manifest) and advance the progress display."""
    store.write_chunk(plan.index, out.frame, out.arrays, tables=out.tables)
    manifest["chunks_done"] = manifest.get("chunks_done", 0) + 1
    manifest["timings"]["compute_s"] = manifest["timings"].get("compute_s", 0.0) + out.compute_s
    store.write_manifest(manifest)
    bad = int((out.frame["status"] != "ok").sum())
    progress.update(len(plan.variants), note=f"(chunk {plan.index + 1}, {bad} not ok)" if bad else "")
