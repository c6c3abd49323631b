"""Throughput of batched shooting against brute-force integration to the same accuracy.

    /work/venv/bin/python bench/shooting.py [--variants 32] [--threads 2]

Case: the paper's set at 400 N m (studies/hysteresis_sweep.yaml), two speed bands of stable period-1
orbits: 6 000-10 400 r/min (lower branch, teeth in contact: the period map is affine there) and
11 500-12 500 r/min (upper branch, with tooth separation: a genuinely nonlinear map). Steps per period
as the ensemble resolves them; the same steps in both methods.

Accuracy target: peak Kv of every mesh within 1e-6 of the converged orbit. Shooting: Newton from the
static state after ``--warmup`` periods, to the residual 1e-10 (each Newton iteration integrates one
period with 2(n-1) = 16 tangent vectors). Brute force: :func:`herringbone.integrate.ensemble.run_batch` from the static
state with transients 25, 50, 100, ... periods until every variant's peak Kv is within 1e-6 of the
shooting value; its time is that of the first transient that reaches it (record window 12 periods,
the shortest the ensemble allows with Q = 4), and the table also shows the default transient
(docs/model.md (5.2): the longer of 200 periods and 20 / min(zeta omega)). Both warm (kernels compiled).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from herringbone.integrate.ensemble import ensure_taichi, run_batch
from herringbone.orbits.shooting import ShootingBatch, shoot
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings

TARGET = 1e-6
REPEATS = 3            # wall times are the best of REPEATS (the machine is shared)


def timed(fn):
    best, out = float("inf"), None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def band(gs, lo, hi, n):
    return [gs.replace(speed_rpm=float(s)) for s in np.linspace(lo, hi, n)]


def measure(gss, warmup: int, label: str) -> list[dict]:
    batch = ShootingBatch(gss)
    shoot(batch, 1, warmup_periods=warmup)                      # compile / warm caches
    res, t_shoot = timed(lambda: shoot(batch, 1, warmup_periods=warmup))
    assert res.converged.all(), res.status_detail
    m = res.kv_max.shape[1]
    steps = [int(s) for s in batch.S]

    def each(st):          # the shooting batch's steps per period, variant by variant
        return [dataclasses.replace(st, steps_per_period=s) for s in steps]

    rows = [{"case": label, "method": "shooting",
             "periods": f"{warmup} + {res.iterations.max() + 1} x (1 + 16 tangents)",
             "wall_s": t_shoot, "max_dkv": 0.0}]
    run_batch(gss[:2], each(RunSettings(transient_periods=10, record_periods=12))[:2])
    found = None
    for T in (25, 50, 100, 200, 400, 800, 1600, 3200):
        br, dt = timed(lambda T=T: run_batch(gss, each(RunSettings(transient_periods=T, record_periods=12))))
        err = float(np.nanmax(np.abs(br.per_mesh["kv_max"][:, :m] - res.kv_max)))
        if err <= TARGET:
            found = {"case": label, "method": "brute force", "periods": f"{T} + 12", "wall_s": dt, "max_dkv": err}
            break
    if found is None:
        found = {"case": label, "method": "brute force", "periods": f">{T}", "wall_s": float("nan"), "max_dkv": err}
    rows.append(found)
    st = RunSettings(record_periods=12)
    br, dt = timed(lambda: run_batch(gss, each(st)))
    err = float(np.nanmax(np.abs(br.per_mesh["kv_max"][:, :m] - res.kv_max)))
    rows.append({"case": label, "method": "brute force (default transient)",
                 "periods": f"{br.runs[0].transient_periods}-{max(r.transient_periods for r in br.runs)} + 12",
                 "wall_s": dt, "max_dkv": err})
    for r in rows:
        r["ms_per_variant"] = 1e3 * r["wall_s"] / len(gss)
        r["ratio"] = r["wall_s"] / t_shoot
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=32)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--warmup", type=int, default=20)
    a = ap.parse_args()
    ensure_taichi(a.threads)
    gs = load_gearset("paper2016").replace(torque_nm=400.0)
    rows = measure(band(gs, 6000.0, 10400.0, a.variants), a.warmup, "lower branch, contact")
    rows += measure(band(gs, 11500.0, 12500.0, a.variants), a.warmup, "upper branch, separation")
    print(f"{a.variants} variants per case, peak Kv target {TARGET:g}; ratio = wall time / shooting's")
    print(f"{'case':26s} {'method':32s} {'periods':28s} {'wall s':>8s} {'ms/var':>8s} {'max dKv':>9s} {'ratio':>6s}")
    for r in rows:
        print(f"{r['case']:26s} {r['method']:32s} {r['periods']:28s} {r['wall_s']:8.3f} {r['ms_per_variant']:8.2f} "
              f"{r['max_dkv']:9.1e} {r['ratio']:6.2f}")


if __name__ == "__main__":
    main()
