"""Study commands: ``herringbone run`` and ``herringbone report``."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from herringbone.errors import InputError
from herringbone.sinks.common import parse_rerun_mode
from herringbone.sinks.report import write_report
from herringbone.study.runner import run_study
from herringbone.study.schema import load_study


def cmd_run(args) -> int:
    study = load_study(args.study)
    if args.workers is not None and args.workers < 1:
        raise InputError("must be >= 1", source="--workers")
    out = Path(args.out) if args.out else Path("results") / study.name
    text = Path(args.study).read_text(encoding="utf-8")
    if args.rerun:
        if study.optimize is not None:
            raise InputError("an optimize study writes no rerun recording", source="--rerun")
        study = _with_record(study, args.rerun)
    code = run_study(study, out, resume=args.resume, restart=args.restart, workers=args.workers,
                     scheduler=args.scheduler, study_text=text)
    if code == 0:
        _after_run(study, out, args)
    return code


def _with_record(study, mode):
    try:
        parsed = parse_rerun_mode(mode)
    except InputError as exc:
        raise exc.located(source="--rerun") from None
    return dataclasses.replace(study, record={**study.record, "rerun": "off" if parsed.kind == "off" else mode})


def _after_run(study, out: Path, args) -> None:
    if not args.no_report:
        page = write_report(out)
        print(f"report: {page}", file=sys.stderr)
    mode = study.record.get("rerun", "off")
    if mode != "off":
        try:
            from herringbone.sinks.rerun_sink import record_results  # rerun-sdk: optional, heavy
        except ImportError:
            return
        path = record_results(out, mode=mode)
        if path:
            print(f"recording: {path}", file=sys.stderr)


def cmd_report(args) -> int:
    page = write_report(Path(args.dir))
    print(page)
    return 0


def add_commands(sub) -> None:
    sp = sub.add_parser("run", help="run a YAML design-of-experiments study")
    sp.add_argument("study", metavar="STUDY.yaml")
    sp.add_argument("--out", help="results directory (default results/<study name>)")
    sp.add_argument("--resume", action="store_true", help="continue an unfinished run in --out")
    sp.add_argument("--restart", action="store_true", help="discard old results in --out and start over")
    g = sp.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, help="run chunks on N local Dask worker processes")
    g.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="run chunks on a Dask scheduler")
    sp.add_argument("--rerun", metavar="save|spawn|connect=ADDR|off", help="rerun recording (overrides record:)")
    sp.add_argument("--no-report", action="store_true", help="do not write the HTML report")
    sp.set_defaults(func=cmd_run)

    sp = sub.add_parser("report", help="PNG figures and an HTML page from a results directory")
    sp.add_argument("dir", metavar="DIR")
    sp.set_defaults(func=cmd_report)
