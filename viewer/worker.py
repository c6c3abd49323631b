"""The viewer's integration process: on-demand variants are integrated in a child process.

Compiling a Taichi kernel holds the Python interpreter of its process for the whole compile (tens of
seconds cold: the C++ compiler runs without releasing it, docs/viewer.md), and so does loading a cached
kernel, for seconds. In the viewer's own process that would stop every other thread for that long: the
viser server's event loop, the GUI callbacks, the animation; the page would not answer. So the viewer
never calls Taichi itself. One child process (started with ``spawn`` on the first request, a daemon,
so it ends with the viewer) runs the requests one after the other, and a reader thread in the viewer
hands each result to its :class:`~concurrent.futures.Future`. Requests that overlap (rows typed in
quick succession, several browser tabs) queue in the child, which calls Taichi from its one thread. If
the child dies, the requests it held fail with that reason and the next request starts a new child.

The child computes what the viewer's process would have (the same engine call on the same host), so
its series are bit for bit those of :func:`herringbone.integrate.ensemble.run_batch`
(``tests/test_viewer_worker.py``).
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import signal
import threading
import traceback
from concurrent.futures import Future
from dataclasses import dataclass

import numpy as np

from herringbone.integrate.ensemble import run_batch
from herringbone.parameters.gearset import GearSet
from herringbone.parameters.run_settings import RunSettings


@dataclass(frozen=True)
class OnDemand:
    """One variant integrated for the viewer: its record-window series, Poincare section and summary row,
    and where it ran (``pid N``: the integration process)."""

    series: dict
    poincare: tuple
    row: dict
    ran_in: str


def integrate_here(gs: GearSet, settings: RunSettings, decimate: int) -> OnDemand:
    """The engine's integration of one variant with its time series (runs in the integration process)."""
    res = run_batch([gs], settings, time_series_rows=[0], decimate=decimate)
    return OnDemand(series=res.series[0],
                    poincare=(np.asarray(res.poincare_defl_um[0]), np.asarray(res.poincare_rate_mm_s[0])),
                    row=res.rows()[0], ran_in=f"pid {os.getpid()}")


def _serve(conn) -> None:
    """The child's loop: (job, fn, args) in, (job, ok, result or error text) out, until the pipe closes.

    Ctrl+C at the terminal reaches the whole process group; the viewer handles it and ends this daemon
    process itself, so the child ignores it (no second traceback)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            job, fn, args = conn.recv()
        except (EOFError, OSError):
            return
        try:
            out = (job, True, fn(*args))
        except Exception as exc:  # noqa: BLE001 - the request's failure goes back to its caller
            out = (job, False, f"{type(exc).__name__}: {exc}")
        try:
            conn.send(out)
        except Exception as exc:  # noqa: BLE001 - an unpicklable result is the request's failure
            conn.send((job, False, f"{type(exc).__name__}: {exc} ({traceback.format_exc(limit=1).strip()})"))


class IntegrationProcess:
    """A child process that runs picklable module-level callables one after the other."""

    def __init__(self):
        self._lock = threading.Lock()
        self._ids = itertools.count()
        self._conn = None
        self._proc = None
        self._pending: dict[int, tuple[Future, object]] = {}     # job -> (future, the pipe it went down)

    def _start(self) -> None:
        ctx = multiprocessing.get_context("spawn")
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_serve, args=(child,), name="herringbone-viewer-integration", daemon=True)
        proc.start()
        child.close()
        self._conn, self._proc = parent, proc
        threading.Thread(target=self._read, args=(parent, proc), name="viewer-integration-results",
                         daemon=True).start()

    def _read(self, conn, proc) -> None:
        while True:
            try:
                job, ok, value = conn.recv()
            except (EOFError, OSError):
                break
            with self._lock:
                fut, _ = self._pending.pop(job, (None, None))
            if fut is not None:
                if ok:
                    fut.set_result(value)
                else:
                    fut.set_exception(RuntimeError(value))
        proc.join(timeout=5.0)
        with self._lock:
            if self._conn is conn:
                self._conn = self._proc = None
            lost = [j for j, (_, c) in self._pending.items() if c is conn]
            futs = [self._pending.pop(j)[0] for j in lost]
        for fut in futs:
            fut.set_exception(RuntimeError(f"the integration process ended (exit code {proc.exitcode})"))

    def submit(self, fn, *args) -> Future:
        """Queue ``fn(*args)`` in the child (started if there is none); the future holds its result, or a
        RuntimeError with the child's exception or the reason the child ended."""
        fut: Future = Future()
        with self._lock:
            if self._conn is None:
                self._start()
            job = next(self._ids)
            self._pending[job] = (fut, self._conn)
            try:
                self._conn.send((job, fn, args))
            except Exception:
                del self._pending[job]
                raise
        return fut

    @property
    def pid(self) -> int | None:
        """The child's process id (None before the first request or after it ended)."""
        proc = self._proc
        return proc.pid if proc is not None else None


_PROCESS = IntegrationProcess()


def submit_integration(gs: GearSet, settings: RunSettings, decimate: int) -> Future:
    """Integrate one variant in the viewer's integration process; a Future of its :class:`OnDemand`."""
    return _PROCESS.submit(integrate_here, gs, settings, decimate)


def integration_process() -> IntegrationProcess:
    """The viewer process's one integration process."""
    return _PROCESS


__all__ = ["IntegrationProcess", "OnDemand", "integrate_here", "integration_process", "submit_integration"]
