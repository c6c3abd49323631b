"""Study chunks solved for periodic orbits: ``solver.method`` shooting or continuation (docs/model.md section 5).

The adapter between a study's variants (resolved by :mod:`herringbone.study.execute`) and the orbit
algorithms of :mod:`herringbone.orbits.shooting` and :mod:`herringbone.orbits.continuation`: it groups the
variants into batches of one topology shape (shooting) or into branches over the swept speed
(continuation), and turns the orbits into the summary rows and arrays of a chunk.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from herringbone.integrate.ensemble import resolve_for
from herringbone.model.assembly import assemble
from herringbone.model.derived import summary_columns
from herringbone.orbits.continuation import ContinuationOptions, SubBatch, continue_branches
from herringbone.orbits.shooting import (
    DEFAULT_WARMUP_PERIODS,
    ShootingBatch,
    floquet,
    newton,
    orbit_columns,
    shape_key,
    shoot,
)


@dataclass
class OrbitChunk:
    frame: object                  # pandas DataFrame, one row per variant of the chunk
    arrays: dict                   # name -> ndarray, first axis the chunk's variants
    tables: dict = field(default_factory=dict)   # continuation: branches, special_points


def run_orbit_chunk(study, indices: list[int], gearsets: list, cols: list[dict], settings: list,
                    initial_states: list | None = None) -> OrbitChunk:
    """One chunk of a study with ``solver.method`` shooting or continuation, its variants ``indices``
    already resolved to (``gearsets``, factor ``cols``, run ``settings``) by herringbone.study.execute.

    shooting: a periodic orbit of period ``solver.period_q`` per variant (Newton after a warm-up of
    ``transient_periods`` (default 100) mesh periods from the static state or, in a sweep, from the
    neighbour's orbit); rows carry orbit_converged, floquet_max_abs, floquet_max_arg_deg, stable,
    n_unstable, bifurcation (none), orbit_amplitude_um and the peak Kv per kind; translational variants
    also the columns of docs/model.md (8.14), (8.19)-(8.22) over the orbit (k_gamma_dyn_*,
    bearing_force_max_n_*, ...).

    continuation: the chunk holds whole branches (the runner plans it so): per branch (one combination of
    the other factors) pseudo-arclength continuation over the swept speed range, starting at the first
    level in the sweep direction; each variant's row is the branch's first pass through its speed
    (Newton at the exact speed from the nearest point), ``n_orbits`` the number of passes (3 between a
    fold pair), ``bifurcation`` the special point within half a level spacing, if any. The branch
    tables and special points are returned in ``tables`` (branches, special_points).
    """
    sv = study.solver
    q = int(getattr(sv, "period_q", 1) or 1)
    warm = sv.transient_periods if sv.transient_periods is not None else DEFAULT_WARMUP_PERIODS
    records = [None] * len(indices)
    nr_max = 0
    states = [None] * len(indices)
    mults = [None] * len(indices)
    tables: dict = {}
    models = [assemble(g) for g in gearsets]
    groups: dict = {}
    for k, m in enumerate(models):
        groups.setdefault(shape_key(m), []).append(k)

    def base_record(k, row):
        rec = {"variant": int(indices[k])}
        rec.update(cols[k])
        rec.update(summary_columns(models[k]))
        rec.update(row)
        return rec

    if sv.method == "shooting":
        for members in groups.values():
            batch = ShootingBatch([models[k] for k in members], [settings[k] for k in members])
            init = None
            if initial_states is not None:
                init = [initial_states[k] for k in members]
            res = shoot(batch, q, initial_states=init, warmup_periods=warm, tol=sv.orbit_tol)
            rows = res.rows()
            for c, k in enumerate(members):
                ok = bool(res.converged[c])
                row = dict(rows[c])
                row.update({"bifurcation": "none", "period": q if ok else 0,
                            "status": "ok" if ok else "failed", "status_detail": res.status_detail[c],
                            "steps_per_period": int(batch.S[c]), "method": "shooting"})
                if initial_states is not None and initial_states[k] is not None:
                    row["initial_state"] = "previous"
                records[k] = base_record(k, row)
                states[k] = res.physical_state(c) if ok else None
                mults[k] = res.floquet.multipliers[c] if ok else None
                nr_max = max(nr_max, batch.nr)
    else:
        fac = study.sweep.factor if study.sweep else "speed_rpm"
        if fac != "speed_rpm":
            raise ValueError("continuation runs along speed_rpm")
        branches: dict = {}
        for k, c in enumerate(cols):
            key = tuple((n, str(v)) for n, v in c.items() if n != fac)
            branches.setdefault(key, []).append(k)
        blist = list(branches.items())
        # one lock-step batch per shape: the start of each branch
        starts, dirs, lo_hi = [], [], []
        for key, members in blist:
            sp = [float(cols[k][fac]) for k in members]
            direction = dict(key).get("sweep_direction", "up")
            k0 = members[int(np.argmin(sp))] if direction != "down" else members[int(np.argmax(sp))]
            starts.append(k0)
            dirs.append(1 if direction != "down" else -1)
            lo_hi.append((min(sp), max(sp), np.diff(sorted(sp)).min() if len(sp) > 1 else sv_step(sv)))
        by_shape: dict = {}
        for bi, k0 in enumerate(starts):
            by_shape.setdefault((shape_key(models[k0]), dirs[bi]), []).append(bi)
        branch_rows, special_rows = [], []
        for (_, direction), bis in by_shape.items():
            ks = [starts[bi] for bi in bis]
            lo = min(lo_hi[bi][0] for bi in bis)
            hi = max(lo_hi[bi][1] for bi in bis)
            spacing = min(lo_hi[bi][2] for bi in bis)
            # steps per period: the largest of the range (resolved at the lowest speed), fixed on a branch
            fixed = []
            for k in ks:
                st = settings[k]
                if st.steps_per_period is None:
                    m_lo = assemble(models[k].gearset.replace(speed_rpm=lo))
                    st = replace(st, steps_per_period=resolve_for(m_lo, st).steps_per_period)
                fixed.append(st)
            batch = ShootingBatch([models[k] for k in ks], fixed)
            opts = ContinuationOptions(period=q, step_rpm=float(sv_step(sv)), direction=direction, tol=sv.orbit_tol,
                                       speed_min_rpm=lo - 1e-6, speed_max_rpm=hi + 1e-6,
                                       max_points=max(200, int(40 * (hi - lo) / max(sv_step(sv), 1.0))),
                                       max_step_rpm=max(2.0 * sv_step(sv), 50.0), warmup_periods=warm)
            res = continue_branches(batch, opts, branch_ids=list(range(len(ks))))
            tb = res.table()
            spts = res.special_points()
            for c, bi in enumerate(bis):
                key, members = blist[bi]
                kcols = {n: cols[ks[c]][n] for n in cols[ks[c]] if n != fac}
                sub = tb[tb["branch"] == c]
                for r in sub.to_dict(orient="records"):
                    branch_rows.append({"branch": bi, **kcols, **{k: v for k, v in r.items() if k != "branch"}})
                if len(spts):
                    for r in spts[spts["branch"] == c].to_dict(orient="records"):
                        special_rows.append({"branch": bi, **kcols, **{k: v for k, v in r.items() if k != "branch"}})
                pts = res.branch(c)
                sp_pts = [p for p in res.specials if p.branch == c]
                for k in members:
                    s = float(cols[k][fac])
                    rec, st, mu = _row_at_speed(batch, c, pts, sp_pts, s, spacing, q)
                    rec.update({"method": "continuation", "steps_per_period": int(batch.S[c]),
                                "branch": bi, "branch_end": res.ended.get(c, "")})
                    records[k] = base_record(k, rec)
                    states[k], mults[k] = st, mu
                    nr_max = max(nr_max, batch.nr)
        tables["branches"] = pd.DataFrame(branch_rows)
        tables["special_points"] = pd.DataFrame(special_rows)
    frame = pd.DataFrame.from_records(records)
    n_max = max(m.n_coords for m in models)
    fq = np.full((len(indices), n_max), np.nan)
    fqd = np.full((len(indices), n_max), np.nan)
    mre = np.full((len(indices), nr_max), np.nan)
    mim = np.full((len(indices), nr_max), np.nan)
    for k in range(len(indices)):
        if states[k] is not None:
            n = models[k].n_coords
            fq[k, :n], fqd[k, :n] = states[k]
        if mults[k] is not None:
            mre[k, :mults[k].size] = mults[k].real
            mim[k, :mults[k].size] = mults[k].imag
    arrays = {"variant": np.asarray(indices, dtype=np.int64), "final_q_m": fq, "final_qd_m_s": fqd,
              "floquet_re": mre, "floquet_im": mim}
    return OrbitChunk(frame=frame, arrays=arrays, tables=tables)


def sv_step(sv) -> float:
    return float(getattr(sv, "continuation_step_rpm", 100.0) or 100.0)


def _row_at_speed(batch, member, pts, specials, s, spacing, q):
    """The branch's first pass through speed s, refined by Newton at s; (row, state, multipliers)."""
    sp = np.array([p.speed_rpm for p in pts])
    passes = int(np.sum(np.diff(np.sign(sp - s)) != 0)) if sp.size > 1 else 0
    passes += int(np.any(sp == s)) if passes == 0 else 0
    near = [p for p in specials if abs(p.speed_rpm - s) <= 0.5 * spacing]
    bif = near[0].bifurcation if near else "none"
    if sp.size == 0:
        return ({"orbit_converged": False, "status": "failed", "status_detail": "no orbit", "bifurcation": "none",
                 "n_orbits": 0, "period": 0}, None, None)
    cross = np.flatnonzero(np.diff(np.sign(sp - s)) != 0)
    j = int(cross[0]) if cross.size else int(np.argmin(np.abs(sp - s)))
    u_start = pts[j].u
    if cross.size and sp[j + 1] != sp[j]:
        a = (s - sp[j]) / (sp[j + 1] - sp[j])
        u_start = (1 - a) * pts[j].u + a * pts[j + 1].u
    model = assemble(batch.models[member].gearset.replace(speed_rpm=s))
    _, pr = batch.repack([s], [member])
    sub = SubBatch(batch, member, pr)
    u, conv, it, res, mono, stats, detail = newton(sub, u_start[None], q)
    fl = floquet(np.where(np.isfinite(mono), mono, 0.0))
    ok = bool(conv[0])
    row = orbit_columns(model, stats[0], q * int(batch.S[member])) if ok else {}
    row.update({"orbit_converged": ok, "floquet_max_abs": float(fl.max_abs[0]) if ok else math.nan,
                "floquet_max_arg_deg": float(fl.max_arg_deg[0]) if ok else math.nan,
                "stable": bool(fl.stable[0]) if ok else False, "n_unstable": int(fl.n_unstable[0]) if ok else -1,
                "bifurcation": bif, "n_orbits": max(passes, 1), "period": q if ok else 0,
                "status": "ok" if ok else "failed", "status_detail": detail[0]})
    state = batch.physical_from_u(u[0], member) if ok else None
    return row, state, (fl.multipliers[0] if ok else None)
