"""Lane packing: the ensemble on a grid design against a space-filling one (issue 3).

The kernel integrates four variants per thread in SIMD lanes; a pack's lanes share one time loop.
On a grid over speed, variants of one speed share their steps per period and transient and fill
packs with one clock; with speeds drawn at random (a Latin-hypercube or Sobol study) every variant has
its own steps per period (they follow the mesh frequency, docs/model.md (5.1)) and the lanes of a pack keep
their own clocks. Both runs go through herringbone.integrate.ensemble.run_batch with the resolved default steps.

Lane count (``--widths 1 2 4 8``): the same batch in a fresh process per f64 lane count
(HERRINGBONE_LANES), kernel seconds (best of three) and a digest of every result array: the lanes never
mix, so the digests must all agree.

Usage: python bench/lanes.py [--variants 1024] [--transient 20] [--record 12] [--widths 1 2 4 8]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

WIDTH_PROBE = r"""
import hashlib, sys, time
import numpy as np
from herringbone.integrate.ensemble import ensure_taichi, run_batch
from herringbone.integrate.kernels.rk4 import LANES
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings
V, T, P = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
ensure_taichi()
base = load_gearset("paper2016")
rng = np.random.default_rng(0)
sets = [base.replace(speed_rpm=float(s), backlash_um=float(b))
        for s, b in zip(np.repeat(np.linspace(4000.0, 12000.0, max(V // 64, 1)), 64)[:V], rng.uniform(0, 20, V))]
st = RunSettings(transient_periods=T, record_periods=P)
t0 = time.perf_counter()
run_batch(sets[:LANES], st)
first = time.perf_counter() - t0
best = None
for _ in range(3):
    res = run_batch(sets, st)
    best = res.timings["kernel"] if best is None else min(best, res.timings["kernel"])
steps = sum((r.transient_periods + r.record_periods) * r.steps_per_period for r in res.runs)
h = hashlib.sha256()
for a in (res.harmonics_um, res.poincare_defl_um, res.poincare_rate_mm_s, res.final_q_m, res.final_qd_m_s,
          *res.per_mesh.values()):
    h.update(np.ascontiguousarray(a).tobytes())
print(LANES, first, best, steps, h.hexdigest()[:16])
"""


def widths(V: int, T: int, P: int, lanes) -> None:
    """One fresh process per lane count: first call (compile or cache load), kernel s, digest."""
    import os
    import subprocess

    print("| f64 lanes | first call s (compile) | kernel s | variant-steps/s | digest of all results |")
    print("|---:|---:|---:|---:|---|")
    digests = set()
    for W in lanes:
        env = dict(os.environ, HERRINGBONE_LANES=str(W))
        out = subprocess.run([sys.executable, "-c", WIDTH_PROBE, str(V), str(T), str(P)], env=env,
                             capture_output=True, text=True, check=True).stdout.split()[-5:]
        w, first, best, steps, digest = int(out[0]), float(out[1]), float(out[2]), int(out[3]), out[4]
        digests.add(digest)
        print(f"| {w} | {first:.1f} | {best:.3f} | {steps / best:.3g} | {digest} |", flush=True)
    print(f"\nresults identical across lane counts: {len(digests) == 1}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=1024)
    ap.add_argument("--transient", type=int, default=20)
    ap.add_argument("--record", type=int, default=12)
    ap.add_argument("--widths", type=int, nargs="*", default=None,
                    help="f64 lane counts to compare (1 2 4 8), each in a fresh process")
    args = ap.parse_args(argv)
    if args.widths:
        widths(args.variants, args.transient, args.record, args.widths)
        return

    from herringbone.integrate.ensemble import ensure_taichi, run_batch
    from herringbone.parameters.loading import load_gearset
    from herringbone.parameters.run_settings import RunSettings

    ensure_taichi()
    V = args.variants
    base = load_gearset("paper2016")
    st = RunSettings(transient_periods=args.transient, record_periods=args.record)
    rng = np.random.default_rng(0)
    backlash = rng.uniform(0.0, 20.0, V)
    n_speeds = max(V // 64, 1)
    designs = {"grid (64 backlash values per speed)": np.repeat(np.linspace(4000.0, 12000.0, n_speeds), V // n_speeds),
               "random speeds (every variant its own S)": rng.uniform(4000.0, 12000.0, V)}
    run_batch([base], st)                                            # compile / load the kernel
    print("| design | variants | distinct steps per period | kernel s | variant-steps/s |")
    print("|---|---:|---:|---:|---:|")
    rates = {}
    for name, speeds in designs.items():
        sets = [base.replace(speed_rpm=float(s), backlash_um=float(b)) for s, b in zip(speeds, backlash[:len(speeds)])]
        best = None
        for _ in range(2):
            res = run_batch(sets, st)
            if best is None or res.timings["kernel"] < best.timings["kernel"]:
                best = res
        steps = sum((r.transient_periods + r.record_periods) * r.steps_per_period for r in best.runs)
        n_s = len({r.steps_per_period for r in best.runs})
        rates[name] = steps / best.timings["kernel"]
        print(f"| {name} | {len(sets)} | {n_s} | {best.timings['kernel']:.3f} | {rates[name]:.3g} |")
    a, b = rates.values()
    print(f"\nrandom / grid = {b / a:.2f}")


if __name__ == "__main__":
    main()
