"""What recording a 4096-variant study to rerun adds to its run time, and the .rrd size per recorded variant.

    /work/venv/bin/python bench/recording_overhead.py [--speeds 128 --backlash 32 --transient 20 --repeat 1]

Writes a backlash x speed study like studies/backlash_speed_map.yaml (32 x 128 = 4096 variants; a
shorter transient so the bench takes minutes, not an hour) into a temporary directory, and runs it
through the real command line:

1. ``herringbone run S --no-report`` (no recording), wall time;
2. ``herringbone run S --no-report --rerun save`` (the recording written after the run), wall time;
3. ``record_results(DIR)`` in this process on the finished results (the recording alone), wall time;

then prints a table and the ratios. The run-to-run difference (2 - 1) is noisy on a shared machine; the
recording alone (3) over the run (1) is the overhead proper. The size per recorded variant is the file
with every time series minus the file with none, over the number of recorded variants.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STUDY = """\
schema: 1
name: bench-recording-overhead
gearset: paper2016
set: {{torque_nm: 600}}
factors:
  backlash_um: {{linspace: [0, 60, {backlash}]}}
  speed_rpm: {{linspace: [2000, 16000, {speeds}]}}
design: full_factorial
solver: {{transient_periods: {transient}, record_periods: {record}, steps_per_period: {steps}}}
outputs: {{poincare_points: {record}, harmonics: 4, subharmonics: 2,
          time_series: {{rows: {rows}, decimate: 2}}}}
"""


def herringbone() -> str:
    exe = Path(sys.executable).with_name("herringbone")
    return str(exe) if exe.exists() else "herringbone"


def timed_run(args: list[str]) -> float:
    t0 = time.perf_counter()
    p = subprocess.run([herringbone(), *args], capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        sys.exit(f"herringbone {' '.join(args)} failed:\n{p.stderr}")
    return dt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", type=int, default=128)
    ap.add_argument("--backlash", type=int, default=32)
    ap.add_argument("--transient", type=int, default=20, help="transient mesh periods (the map uses 300)")
    ap.add_argument("--record", type=int, default=8, help="record mesh periods (the map uses 24)")
    ap.add_argument("--steps", type=int, default=64, help="RK4 steps per mesh period")
    ap.add_argument("--series", type=int, default=8, help="variants with time series (recorded in full)")
    ap.add_argument("--repeat", type=int, default=3, help="repetitions of each run (the minimum is kept)")
    ap.add_argument("--keep", metavar="DIR", help="work in DIR instead of a temporary directory")
    a = ap.parse_args(argv)

    from herringbone.sinks.rerun_sink import record_results

    n = a.speeds * a.backlash
    step = max(1, n // a.series)
    rows = sorted({min(n - 1, k * step) for k in range(a.series)})
    with tempfile.TemporaryDirectory(prefix="hb-rec-bench-") as tmp:
        work = Path(a.keep) if a.keep else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        study = work / "study.yaml"
        study.write_text(STUDY.format(backlash=a.backlash, speeds=a.speeds, transient=a.transient,
                                      record=a.record, steps=a.steps, rows=rows))
        print(f"{n} variants ({a.backlash} backlash x {a.speeds} speeds), transient {a.transient}, "
              f"record {a.record} mesh periods, {a.steps} steps/period, {len(rows)} with time series",
              flush=True)
        timed_run(["run", str(study), "--out", str(work / "warm"), "--no-report", "--restart"])  # compile cache
        plain, recorded = [], []
        for _ in range(a.repeat):
            plain.append(timed_run(["run", str(study), "--out", str(work / "plain"), "--no-report", "--restart"]))
            recorded.append(timed_run(["run", str(study), "--out", str(work / "rec"), "--no-report", "--restart",
                                       "--rerun", "save"]))
        alone = []
        for _ in range(max(1, a.repeat)):
            t0 = time.perf_counter()
            path = Path(record_results(work / "plain", out=work / "alone.rrd"))
            alone.append(time.perf_counter() - t0)
        full = path.stat().st_size
        bare = Path(record_results(work / "plain", out=work / "bare.rrd", variants=[])).stat().st_size
        rrd = work / "rec" / "recording.rrd"
        t_plain, t_rec, t_alone = min(plain), min(recorded), min(alone)

        import herringbone.results

        res = herringbone.results.open(work / "plain")
        samples = res.time_series(rows[0])["t_s"].size
        meshes = len(res.mesh_names())
        per_variant = (full - bare) / len(rows)
        table = [
            ("run, no recording (s)", f"{t_plain:.2f}"),
            ("run --rerun save (s)", f"{t_rec:.2f}"),
            ("difference (s)", f"{t_rec - t_plain:+.2f}"),
            ("record_results alone (s)", f"{t_alone:.2f}"),
            ("overhead: difference / run", f"{(t_rec - t_plain) / t_plain * 100:+.1f} %"),
            ("overhead: recording alone / run", f"{t_alone / t_plain * 100:.1f} %"),
            (".rrd written by the run (bytes)", f"{rrd.stat().st_size}"),
            (".rrd without time series (bytes)", f"{bare}"),
            ("size per recorded variant (bytes)", f"{per_variant:.0f}"),
            ("  samples x meshes per variant", f"{samples} x {meshes}"),
            ("  bytes per sample and mesh", f"{per_variant / (samples * meshes):.1f}"),
        ]
        w = max(len(k) for k, _ in table)
        print()
        for k, v in table:
            print(f"{k:<{w}}  {v:>12}")
        ok = t_alone / t_plain < 0.10
        print(f"\nrecording adds {'under' if ok else 'OVER'} 10 % to the run time "
              f"(ratio {t_alone / t_plain:.3f}; end-to-end {t_rec / t_plain:.3f})")
        return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
