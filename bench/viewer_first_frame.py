"""Time to the first moving variant of ``herringbone view``, and of an on-demand integration.

Three numbers, each in a fresh process so the cold one is cold (the Taichi offline cache is whatever
it is on this host; run once beforehand to have it warm):

* ``view GEARSET`` (cold process): from the start of the process to the first variant's series (the
  on-demand integration of the one gear set; the rigid motion plays before);
* in the same, now warm, process: one more on-demand integration (the same gear set at another
  speed), from the request to its series;
* ``view DIR`` (with ``--dir``): the stored opening variant is shown at once; the background warm-up
  of its kernel ends after W s; then an on-demand variant (the first row without a stored series)
  takes R s from the request to its series.

    python bench/viewer_first_frame.py [--gearset paper2016] [--dir RESULTS_DIR] [--repeat 2]

The integrations run in the viewer's integration process (viewer/worker.py), so the cold numbers
include starting it (spawn, imports) as well as Taichi's first kernel call there.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

_CHILD = r"""
import json, sys, time
t_start = float(sys.argv[1])
target, directory = sys.argv[2], sys.argv[3]
import dataclasses
from herringbone.viewer.app import ViewerApp, integrate_variant, source_from_dir, source_from_gearset
from herringbone.viewer.cli import free_port

def wait(cond, limit=900):
    t0 = time.time()
    while not cond():
        if time.time() - t0 > limit:
            raise SystemExit("gave up waiting")
        time.sleep(0.01)

out = {}
if directory:
    src = source_from_dir(directory)
    app = ViewerApp(src, port=free_port("127.0.0.1", 8720), start_loop=False)
    out["first_frame_s"] = time.time() - t_start
    out["opened_on"] = app.selected
    if app.warm_up is not None:
        app.warm_up.result()
        out["warm_up_done_s"] = time.time() - t_start
    stored = set(src.results.time_series_variants())
    todo = [i for i in range(src.n_variants) if i not in stored]
    if todo:
        t0 = time.time()
        d = app.select(todo[0])
        wait(lambda: d.series is not None)
        out["on_demand_s"] = time.time() - t0
        out["on_demand_status"] = d.status
else:
    app = ViewerApp(source_from_gearset(target), port=free_port("127.0.0.1", 8720), start_loop=False)
    d = app.data
    wait(lambda: d.series is not None or d.status.startswith("integration failed"))
    out["first_series_s"] = time.time() - t_start
    out["status"] = d.status
    gs, settings = app.source.gearset(0)
    gs2 = dataclasses.replace(gs, speed_rpm=gs.speed_rpm * 1.1)
    t0 = time.time()
    integrate_variant(gs2, settings, app.source.decimate)
    out["warm_on_demand_s"] = time.time() - t0
app.stop()
print("RESULT " + json.dumps(out), flush=True)
"""


def run_once(gearset: str, directory: str) -> dict:
    t_start = time.time()
    proc = subprocess.run([sys.executable, "-c", _CHILD, repr(t_start), gearset, directory or ""],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(proc.stderr[-2000:])
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT "))
    return json.loads(line[7:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gearset", default="paper2016")
    ap.add_argument("--dir", default=None, help="also measure `view DIR` on this results directory")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    for _ in range(args.repeat):
        r = run_once(args.gearset, None)
        print(f"view {args.gearset}: first series {r['first_series_s']:.2f} s after process start (cold process); "
              f"then on demand {r['warm_on_demand_s']:.3f} s (warm process)  [{r['status']}]", flush=True)
        if args.dir:
            r = run_once(args.gearset, args.dir)
            print(f"view {args.dir}: first frame {r['first_frame_s']:.2f} s (stored variant {r['opened_on']}), "
                  f"kernel warm-up done {r.get('warm_up_done_s', float('nan')):.2f} s, then on demand "
                  f"{r.get('on_demand_s', float('nan')):.3f} s  [{r.get('on_demand_status', '-')}]", flush=True)


if __name__ == "__main__":
    main()
