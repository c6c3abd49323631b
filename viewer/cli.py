"""``herringbone view DIR`` (a results directory) or ``herringbone view GEARSET`` (a preset or YAML file)."""

from __future__ import annotations

import argparse
import socket
import sys
import time
from pathlib import Path

from herringbone.errors import InputError
from herringbone.parameters.loading import parse_override
from herringbone.viewer.app import ViewerApp, source_from_dir, source_from_gearset


def _port_free(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def free_port(host: str, port: int, tries: int = 100) -> int:
    for p in range(port, port + tries):
        if _port_free(host, p):
            return p
    raise InputError(f"no free port in {port}..{port + tries - 1}", source="--port")


def open_source(target: str, overrides: dict | None = None):
    """A results directory if TARGET is a directory (or looks like a path), else a gear set."""
    p = Path(target)
    if p.is_dir():
        return source_from_dir(p)
    if not p.exists() and ("/" in target or target.startswith(".")) and not target.endswith((".yaml", ".yml")):
        raise InputError("no such results directory", source=target)
    return source_from_gearset(target, overrides)


def cmd_view(args) -> int:
    overrides = dict(parse_override(s) for s in (args.set or []))
    source = open_source(args.target, overrides)
    port = free_port(args.host, args.port)
    if port != args.port:
        print(f"port {args.port} is in use; using {port}", flush=True)
    app = ViewerApp(source, host=args.host, port=port)
    print(f"herringbone viewer: {source.title}", flush=True)
    print(f"open {app.url}  (Ctrl+C to stop)", flush=True)
    if args.exit_after is not None:
        time.sleep(args.exit_after)
        app.stop()
        return 0
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        app.stop()
        print("viewer stopped", file=sys.stderr)
    return 0


def add_commands(sub) -> None:
    sp = sub.add_parser("view", help="browser viewer: the animated gear set coloured by mesh force")
    sp.add_argument("target", metavar="DIR|GEARSET",
                    help="a results directory (herringbone run --out DIR) or a gear set (preset or YAML)")
    sp.add_argument("--host", default="127.0.0.1", help="interface to listen on (default 127.0.0.1)")
    sp.add_argument("--port", type=int, default=8080, help="port (default 8080; the next free one if taken)")
    sp.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a gear-set parameter")
    sp.add_argument("--exit-after", type=float, default=None, help=argparse_suppress())
    sp.set_defaults(func=cmd_view)


def argparse_suppress():
    return argparse.SUPPRESS
