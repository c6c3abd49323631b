"""Progress of a long run on the terminal, and the Ctrl-C rule of every study run (shared by the chunked
runner and the optimiser)."""

from __future__ import annotations

import math
import signal
import sys
import time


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
