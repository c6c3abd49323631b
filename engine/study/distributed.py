"""Chunks as tasks on Dask distributed: a scheduler given by address, or a local cluster of N worker
processes on 127.0.0.1. Workers initialise Taichi once each; results come back to this process, which
alone writes the results directory, so a distributed run's files equal a local run's bit for bit.
"""

from __future__ import annotations

import contextlib
import os
import socket
from urllib.parse import urlsplit

from herringbone.errors import InputError, RunFailure
from herringbone.integrate.ensemble import ensure_taichi
from herringbone.integrate.taichi_thread import on_taichi_thread as _on_taichi_thread
from herringbone.study.execute import run_chunk
from herringbone.study.plan import initial_states, record_chunk

try:                                        # distributed refuses duck-typed plugins (TypeError)
    from distributed.diagnostics.plugin import WorkerPlugin as _WorkerPlugin
except ImportError:                         # no Dask: local runs never use this module's plugin
    _WorkerPlugin = object


class _TaichiSetup(_WorkerPlugin):
    """Worker plugin: one ``ti.init`` per worker process, with its share of the cores."""

    name = "herringbone-taichi"

    def __init__(self, threads: int):
        self.threads = threads

    def setup(self, worker=None):
        _on_taichi_thread(ensure_taichi, self.threads)


def _run_chunk_here(study, variants, init, series_rows):
    ensure_taichi(int(os.environ.get("HERRINGBONE_THREADS", "0")) or None)
    return run_chunk(study, list(variants), init, series_rows)


# Taichi's LLVM context belongs to the thread that called ``ti.init`` while a Dask worker runs plugins on its
# event loop and tasks on executor threads: every Taichi call goes through the process's one Taichi thread.
def _chunk_task(study, variants, init, series_rows):
    return _on_taichi_thread(_run_chunk_here, study, variants, init, series_rows)


def check_scheduler(address: str, timeout_s: float = 5.0) -> None:
    """A TCP connection to the scheduler's address, before anything is written: an unreachable or
    malformed ``--scheduler`` is one clear line (InputError), and no output directory is left behind."""
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if parts.scheme not in ("tcp", "tls") or not host or not port:
        raise InputError(f"expected tcp://HOST:PORT, got {address!r}", source="--scheduler")
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except OSError as exc:
        raise InputError(f"cannot reach the Dask scheduler at {address}: {exc}", source="--scheduler") from None


@contextlib.contextmanager
def dask_client(workers: int | None, scheduler: str | None):
    """(client, number of workers) of a scheduler given by address, or of a local cluster of ``workers``
    processes sharing this machine's cores; every worker initialises Taichi once. Closed on exit."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise InputError("distributed execution needs dask[distributed]: pip install 'herringbone[dask]'",
                         source="--workers/--scheduler") from None
    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise InputError(f"cannot reach the Dask scheduler at {scheduler}: {exc}", source="--scheduler") from None
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
    else:
        n_workers = int(workers)
        cores = os.cpu_count() or 1
        threads = max(1, cores // n_workers)
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, env={"HERRINGBONE_THREADS": str(threads)})
        client = Client(cluster)
    try:
        cores = os.cpu_count() or 1
        try:
            client.register_plugin(_TaichiSetup(max(1, cores // n_workers)))
        except AttributeError:
            client.register_worker_plugin(_TaichiSetup(max(1, cores // n_workers)))
        yield client, n_workers
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _batch_here(fn, args):
    ensure_taichi(int(os.environ.get("HERRINGBONE_THREADS", "0")) or None)
    return fn(*args)


def batch_task(fn, *args):
    """``fn(*args)`` on a worker's Taichi thread (an optimisation round's share of inner variants)."""
    return _on_taichi_thread(_batch_here, fn, args)


def run_distributed(study, store, todo, done_chunks, progress, stop, series_rows, n_coords_of, *,
                    workers: int | None, scheduler: str | None, manifest: dict) -> bool:
    """Run the remaining chunks on Dask; return True if stopped by Ctrl-C before the end."""
    from dask.distributed import as_completed

    stopped = False
    with dask_client(workers, scheduler) as (client, n_workers):
        pending = list(todo)
        finished = set(done_chunks)
        in_flight = {}
        cache: dict = {}
        ac = as_completed()
        max_in_flight = 2 * n_workers

        def submit_ready():
            for plan in list(pending):
                if len(in_flight) >= max_in_flight or stop.requested:
                    break
                if plan.depends is not None and plan.depends not in finished:
                    continue
                init = initial_states(store, plan, cache, n_coords_of)
                fut = client.submit(_chunk_task, study, plan.variants, init, series_rows, pure=False,
                                    key=f"chunk-{study.fingerprint()}-{plan.index}")
                in_flight[fut.key] = plan
                ac.add(fut)
                pending.remove(plan)

        submit_ready()
        while in_flight:
            fut = next(ac)
            plan = in_flight.pop(fut.key)
            try:
                out = fut.result()
            except Exception as exc:       # a worker lost or a chunk that raised there: not the input
                raise RunFailure(f"chunk {plan.index} failed on a Dask worker ({type(exc).__name__}: "
                                 f"{str(exc).splitlines()[0] if str(exc) else 'no message'}); the "
                                 f"{len(finished)} chunks finished are kept in {store.path}: run again "
                                 f"with --resume") from None
            record_chunk(store, manifest, plan, out, progress)
            finished.add(plan.index)
            if stop.requested:
                stopped = True
                continue
            submit_ready()
        if pending:
            stopped = True
    return stopped
