"""What every study run shares: the progress line of a long run, the Ctrl-C rule (finish the chunk in
flight), and the rules for reusing a results directory (resume, restart, a foreign directory refused)."""

from __future__ import annotations

import math
import signal
import sys
import time
from pathlib import Path

from herringbone.errors import InputError
from herringbone.results.store import LOCK_NAME, ResultsDir

# The files a run writes at the top of its results directory before its first manifest.
RUN_FILES = frozenset({"study.yaml", "study.source.yaml", "variants.parquet", "manifest.json", "chunks", LOCK_NAME})


def refuse_foreign_dir(out_dir: Path, own_files, source) -> None:
    """Refuse an existing ``out_dir`` that holds no manifest but files no run of this kind writes;
    checked before the lock file is made, so a foreign directory is left untouched. A directory holding
    only a run's own files without a manifest is a start that died before its first manifest: it is safe
    to begin again there."""
    if out_dir.exists() and not (out_dir / "manifest.json").exists() and any(
            p.name not in own_files and not p.name.startswith(".") for p in out_dir.iterdir()):
        raise InputError(f"{out_dir} exists and is not a herringbone results directory; choose another --out",
                         source=source)


def reuse_results_dir(store: ResultsDir, study, out_dir: Path, *, resume: bool, restart: bool) -> dict | None:
    """The manifest of the run to resume in ``store``, or None to start afresh (``restart`` clears it).

    Refused in one line: results of another study (or of this one before it changed), a complete run
    without ``--resume``, an unfinished one without ``--resume`` or ``--restart``."""
    if not store.exists():
        return None
    manifest = store.read_manifest()
    if restart:
        store.clear()
        return None
    if manifest.get("fingerprint") != study.fingerprint():
        raise InputError(f"{out_dir} holds results of a different study (or of this study before it "
                         f"changed); use --restart to start over there, or choose another --out",
                         source=study.path)
    if not resume:
        if manifest.get("complete"):
            raise InputError(f"{out_dir} already holds the complete results of this study; use --resume "
                             f"(nothing to do) or --restart", source=study.path)
        raise InputError(f"{out_dir} holds an unfinished run of this study; use --resume to continue it, "
                         f"or --restart to start over", source=study.path)
    return manifest


class Progress:
    """Variants done, rate and ETA: a bar on a terminal, plain log lines otherwise."""

    def __init__(self, total: int, done: int, stream=None, label: str = ""):
        self.total = total
        self.start_done = done
        self.done = done
        self.t0 = time.monotonic()
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.label = label

    def _eta(self) -> tuple[float, str]:
        dt = max(time.monotonic() - self.t0, 1e-9)
        rate = (self.done - self.start_done) / dt
        left = self.total - self.done
        eta = left / rate if rate > 0 else float("inf")
        eta_s = "?" if not math.isfinite(eta) else time.strftime("%H:%M:%S", time.gmtime(eta))
        return rate, eta_s

    def update(self, n_new: int, note: str = "") -> None:
        self.done += n_new
        rate, eta = self._eta()
        if self.tty:
            width = 30
            filled = int(width * self.done / max(self.total, 1))
            bar = "#" * filled + "." * (width - filled)
            self.stream.write(f"\r{self.label}[{bar}] {self.done}/{self.total} variants  {rate:,.0f}/s  ETA {eta} ")
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            self.stream.write(f"{self.label}{self.done}/{self.total} variants done, {rate:,.1f} variants/s, "
                              f"ETA {eta}{(' ' + note) if note else ''}\n")
        self.stream.flush()

    def message(self, text: str) -> None:
        if self.tty:
            self.stream.write("\n")
        self.stream.write(text + "\n")
        self.stream.flush()


class StopFlag:
    """First Ctrl-C: finish the chunk in flight, write it, stop. Second Ctrl-C: stop at once."""

    def __init__(self):
        self.requested = False
        self._old = None

    def __enter__(self):
        def handler(signum, frame):
            if self.requested:
                raise KeyboardInterrupt
            self.requested = True
            sys.stderr.write("\ninterrupt: stopping after the chunk in flight (Ctrl-C again to abort)\n")
            sys.stderr.flush()

        try:
            self._old = signal.signal(signal.SIGINT, handler)
        except ValueError:          # not the main thread
            self._old = None
        return self

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False
