"""The one thread of a process that calls Taichi.

Taichi's runtime is not safe to enter from several threads at once: a kernel traced and compiled on
one thread while another thread launches or traces one fails (Taichi reports a "nested kernel"), and
its LLVM context belongs to the thread that called ``ti.init``. A process whose callers are threads
(a Dask worker's event loop and executor, the viewer's per-request threads) therefore sends every
Taichi call here: one worker thread, created on first use, runs them one after the other.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future, ThreadPoolExecutor

THREAD_NAME_PREFIX = "herringbone-taichi"

_EXECUTOR: ThreadPoolExecutor | None = None
_THREAD_IDENT: int | None = None
_LOCK = threading.Lock()


def _mark_thread() -> None:
    global _THREAD_IDENT
    _THREAD_IDENT = threading.get_ident()


def submit_on_taichi_thread(fn, *args, **kwargs) -> Future:
    """Queue ``fn(*args, **kwargs)`` on the Taichi thread; the future holds its result or exception."""
    global _EXECUTOR
    with _LOCK:
        if _EXECUTOR is None:
            _EXECUTOR = ThreadPoolExecutor(max_workers=1, thread_name_prefix=THREAD_NAME_PREFIX,
                                           initializer=_mark_thread)
    return _EXECUTOR.submit(fn, *args, **kwargs)


def on_taichi_thread(fn, *args, **kwargs):
    """Run ``fn(*args, **kwargs)`` on the Taichi thread and return its result (raise its exception).

    Called from the Taichi thread itself, ``fn`` runs at once (waiting for a queue it is draining would
    never return)."""
    if _THREAD_IDENT is not None and threading.get_ident() == _THREAD_IDENT:
        return fn(*args, **kwargs)
    return submit_on_taichi_thread(fn, *args, **kwargs).result()


__all__ = ["THREAD_NAME_PREFIX", "on_taichi_thread", "submit_on_taichi_thread"]
