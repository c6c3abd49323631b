"""Recording commands: ``herringbone record DIR`` and ``herringbone open DIR``."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from herringbone.errors import InputError
from herringbone.results.reader import is_results_dir
from herringbone.sinks.common import parse_rerun_mode

EXIT_NO_VIEWER = 2


def _results_dir(arg: str) -> Path:
    p = Path(arg)
    if not p.exists():
        raise InputError("no such results directory", source=arg)
    if not is_results_dir(p):
        raise InputError("not a herringbone results directory (no manifest.json and study.yaml)", source=arg)
    return p


def cmd_record(args) -> int:
    from herringbone.sinks.rerun_sink import record_results

    d = _results_dir(args.dir)
    try:
        mode = parse_rerun_mode(args.mode, allow_off=False)
    except InputError as exc:
        raise exc.located(source="--mode") from None
    mesh = args.mesh
    if mesh is not None and mesh.isdigit():
        mesh = int(mesh)
    variants = None
    if args.variants is not None:
        try:
            variants = [int(x) for x in args.variants.split(",") if x.strip()]
        except ValueError:
            raise InputError(f"expected comma-separated variant numbers, got {args.variants!r}",
                             source="--variants") from None
    try:
        path = record_results(d, mode=mode, out=args.out, mesh=0 if mesh is None else mesh, variants=variants)
    except ValueError as exc:
        raise InputError(str(exc), source="--variants" if "time series" in str(exc) else "--mesh") from None
    print(path)
    return 0


def viewer_binary() -> str | None:
    """The native viewer shipped by the rerun-sdk wheel (the rerun_cli package), or None."""
    env = os.environ.get("RERUN_CLI_PATH")
    if env:
        return env if os.path.exists(env) else None
    try:
        import rerun_cli
    except ImportError:
        return None
    exe = Path(rerun_cli.__file__).with_name("rerun")
    return str(exe) if exe.exists() else None


def cmd_open(args) -> int:
    from herringbone.sinks.rerun_sink import DEFAULT_FILE, has_display, record_results

    p = Path(args.dir)
    if p.suffix == ".rrd" and p.is_file():
        rrd = p
    else:
        d = _results_dir(args.dir)
        rrd = d / DEFAULT_FILE
        if not rrd.exists():
            rrd = Path(record_results(d, mode="save"))
            print(f"recording: {rrd}", file=sys.stderr)
    exe = viewer_binary()
    if exe is None:
        print(f"herringbone: no rerun viewer installed; the recording is {rrd}", file=sys.stderr)
        return EXIT_NO_VIEWER
    if not has_display():
        print(f"herringbone: no display (DISPLAY/WAYLAND_DISPLAY unset) to open the rerun viewer; the recording "
              f"is {rrd} (try `rerun --serve-web --bind 127.0.0.1 {rrd}`)", file=sys.stderr)
        return EXIT_NO_VIEWER
    child = subprocess.Popen([exe, str(rrd)])     # the native viewer itself, not the wrapper script
    try:
        return child.wait()
    except KeyboardInterrupt:
        os.kill(child.pid, signal.SIGTERM)
        try:
            child.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.kill(child.pid, signal.SIGKILL)
            child.wait()
        return 130


def add_commands(sub) -> None:
    sp = sub.add_parser("record", help="(re)build the rerun recording of a results directory, no re-run")
    sp.add_argument("dir", metavar="DIR")
    sp.add_argument("--out", metavar="FILE", help="the .rrd to write (default DIR/recording.rrd)")
    sp.add_argument("--mode", default="save", metavar="save|spawn|connect=ADDR",
                    help="save the file only (default), or also show it in a spawned or running viewer")
    sp.add_argument("--mesh", default=None, metavar="NAME|INDEX",
                    help="half-mesh of the Poincare sections, phase portraits and bifurcation diagram "
                         "(default the first, e.g. sp1L)")
    sp.add_argument("--variants", default=None, metavar="V,V,...",
                    help="record the time series of these variants only (default all that have one; "
                         "--variants '' records the study summaries alone)")
    sp.set_defaults(func=cmd_record)

    sp = sub.add_parser("open", help="open the recording of a results directory in the rerun viewer")
    sp.add_argument("dir", metavar="DIR|FILE.rrd")
    sp.set_defaults(func=cmd_open)
