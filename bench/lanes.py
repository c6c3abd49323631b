"""Lane packing: the ensemble on a grid design against a space-filling one (issue 3).

The kernel integrates four variants per thread in SIMD lanes; a pack's lanes share one time loop.
On a grid over speed, variants of one speed share their steps per period and transient and fill
packs with one clock; with speeds drawn at random (a Latin-hypercube or Sobol study) every variant has
its own steps per period (they follow the mesh frequency, MODEL.md 5) and the lanes of a pack keep
their own clocks. Both runs go through herringbone.integrate.ensemble.run_batch with the resolved default steps.

Usage: python bench/lanes.py [--variants 1024] [--transient 20] [--record 12]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np



def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=1024)
    ap.add_argument("--transient", type=int, default=20)
    ap.add_argument("--record", type=int, default=12)
    args = ap.parse_args(argv)

    from herringbone.integrate.ensemble import ensure_taichi, run_batch
    from herringbone.parameters.gearset import load_gearset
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
