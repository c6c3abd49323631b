"""What the report, the rerun recording and the viewer share: factor names of a results directory,
value formatting in labels, and the one parser of the rerun mode (``save | spawn | connect[=ADDR] | off``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from herringbone.errors import InputError

DEFAULT_VIEWER_URL = "rerun+http://127.0.0.1:9876/proxy"
RERUN_MODES = ("save", "spawn", "connect=ADDR", "off")


def factor_names(res) -> list[str]:
    """The study's factors, in the order the study file gives them (from the resolved study.yaml)."""
    return list((res.study.get("factors") or {}).keys())


def fmt_value(v, spec: str = "g") -> str:
    """A factor level in a label: floats by ``spec`` (numpy floats alike), everything else as str."""
    if isinstance(v, (float, np.floating)):
        return format(float(v), spec)
    return str(v)


@dataclass(frozen=True)
class RerunMode:
    kind: str                       # save | spawn | connect | off
    url: str | None = None          # connect: the viewer's address (rerun+http://HOST:PORT/proxy)

    def __str__(self) -> str:
        return f"connect={self.url}" if self.kind == "connect" else self.kind


def parse_rerun_mode(value, *, allow_off: bool = True) -> RerunMode:
    """``save``, ``spawn``, ``connect`` / ``connect=HOST:PORT`` / ``connect=URL`` or (where allowed) ``off``
    (false and null mean off); InputError with the problem otherwise (the caller names the source)."""
    if allow_off and (value is False or value is None):
        value = "off"
    allowed = [m for m in RERUN_MODES if allow_off or m != "off"]
    if isinstance(value, str):
        if value in ("save", "spawn") or (allow_off and value == "off"):
            return RerunMode(value)
        if value == "connect" or value.startswith("connect="):
            addr = value.partition("=")[2].strip()
            if addr and "://" not in addr:
                addr = f"rerun+http://{addr}/proxy"
            return RerunMode("connect", addr or DEFAULT_VIEWER_URL)
    raise InputError(f"must be {', '.join(allowed[:-1])} or {allowed[-1]}, got {value!r}")
