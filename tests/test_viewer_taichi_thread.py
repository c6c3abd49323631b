"""Every Taichi call of a process runs on its one Taichi thread (herringbone.integrate.taichi_thread): the
Dask worker's chunks go through it. The viewer calls no Taichi itself: its on-demand integrations queue
in its one integration process (viewer/worker.py), which calls Taichi from one thread.

Taichi cannot be entered from two threads at once: a kernel traced on one thread while another thread
calls it fails ("nested kernels"). The viewer starts a thread per request, so requests that overlap
(rows typed in quick succession, several browser tabs) overlapped inside Taichi before they were queued.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import threading

import pytest

from herringbone.integrate.taichi_thread import THREAD_NAME_PREFIX, on_taichi_thread, submit_on_taichi_thread


def test_calls_from_many_threads_all_run_on_one_taichi_thread():
    """Six caller threads at once: one thread ran every call, none of the callers, named as the guard's."""
    ran_on, callers = [], []
    barrier = threading.Barrier(6)

    def caller():
        callers.append(threading.get_ident())
        barrier.wait()
        ran_on.append(on_taichi_thread(lambda: (threading.get_ident(), threading.current_thread().name)))

    threads = [threading.Thread(target=caller) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(ran_on) == 6
    assert len({ident for ident, _ in ran_on}) == 1
    assert not {ident for ident, _ in ran_on} & set(callers)
    assert ran_on[0][1].startswith(THREAD_NAME_PREFIX)


def test_a_call_from_the_taichi_thread_itself_runs_at_once():
    """The guard does not wait on its own queue (a nested call would otherwise never return)."""
    outer = submit_on_taichi_thread(lambda: on_taichi_thread(threading.get_ident) == threading.get_ident())
    assert outer.result(timeout=60) is True


def test_the_dask_worker_uses_the_same_guard():
    pytest.importorskip("distributed")
    from herringbone.study import distributed

    assert distributed._on_taichi_thread is on_taichi_thread


# A fresh process, so that the requests overlap with the first trace of the kernel in that process.
_OVERLAPPING_REQUESTS = textwrap.dedent("""
    import hashlib, json, os, threading, time
    import numpy as np
    from herringbone.integrate.ensemble import run_batch
    from herringbone.integrate.taichi_thread import on_taichi_thread
    from herringbone.viewer.app import ViewerApp, source_from_gearset
    from herringbone.viewer.cli import free_port

    source = source_from_gearset("paper2016")
    app = ViewerApp(source, port=free_port("127.0.0.1", 8611), start_loop=False)
    datas = [app.data]                    # the opening request, integrating now
    barrier = threading.Barrier(3)

    def request():
        barrier.wait()
        datas.append(app.select(0))

    threads = [threading.Thread(target=request) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    deadline = time.monotonic() + 600
    while any(d.series is None and not d.status.startswith("integration failed") for d in datas):
        assert time.monotonic() < deadline, [d.status for d in datas]
        time.sleep(0.05)
    gs, settings = source.gearset(0)
    direct = on_taichi_thread(lambda: run_batch([gs], settings, time_series_rows=[0], decimate=source.decimate))
    digest = lambda a: hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()
    print("RESULT " + json.dumps({
        "app_pid": os.getpid(),
        "status": [d.status for d in datas],
        "thread": [d.integrated_on for d in datas],
        "delta": [digest(d.series["delta_um"]) if d.series is not None else None for d in datas],
        "kv": [digest(d.series["kv"]) if d.series is not None else None for d in datas],
        "finite": [bool(np.all(np.isfinite(d.series["delta_um"]))) if d.series is not None else False
                   for d in datas],
        "direct_delta": digest(direct.series[0]["delta_um"]),
        "direct_kv": digest(direct.series[0]["kv"]),
    }))
    app.stop()
""")


@pytest.mark.slow
def test_overlapping_on_demand_requests_queue_in_the_integration_process_and_agree():
    """Four on-demand integrations of one variant requested at once (the opening one and three from
    threads released together): all succeed, all ran in the one integration process (not the viewer's),
    and their series are bit for bit the engine's run_batch of that variant at the viewer's settings."""
    pytest.importorskip("viser")
    proc = subprocess.run([sys.executable, "-c", _OVERLAPPING_REQUESTS], capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(next(ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT "))[7:])
    assert all(s.startswith("integrated on demand") for s in out["status"]), out["status"]
    assert len(set(out["thread"])) == 1 and out["thread"][0].startswith("pid "), out["thread"]
    assert out["thread"][0] != f"pid {out['app_pid']}"
    assert all(out["finite"])
    assert out["delta"] == [out["direct_delta"]] * 4
    assert out["kv"] == [out["direct_kv"]] * 4
