"""A Dask worker killed (SIGKILL) while it runs a chunk: the scheduler gives the chunk to another worker
and the study still completes, with summary.parquet and the arrays bit-identical to a local run."""

from __future__ import annotations

import os
import signal
import sys
import time

import pytest
from study_helpers import assert_results_identical, popen, run_inprocess, study_dict, write_study
from test_study_distributed import DASK, _cluster

pytestmark = [pytest.mark.slow, pytest.mark.dask]

pytest.importorskip("distributed")

WAIT_S = 300.0


def long_chunk_study() -> dict:
    """Four chunks of two variants, each long enough (a long transient) that a kill lands inside one."""
    return study_dict("worker-loss", {"speed_rpm": [6000, 8000, 10000, 12000], "backlash_um": [0, 10]},
                      solver={"chunk_variants": 2, "transient_periods": 12000},
                      outputs={"time_series": {"rows": [1, 6], "decimate": 4}})


def _executing(dask_worker) -> tuple[int, list[str]]:
    """The pid of the worker process (the nanny's child that runs tasks) and the keys of the tasks it
    is running now (not merely queued for it)."""
    return os.getpid(), [str(ts.key) for ts in dask_worker.state.executing]


def _times_sent_to_a_worker(key: str, dask_scheduler=None) -> int:
    """How often the scheduler's transition log has ``key`` entering the processing state."""
    return sum(1 for t in dask_scheduler.story(key) if t[0] == key and t[2] == "processing")


def _wait(what: str, cond, proc=None):
    """Poll ``cond`` until it returns something truthy; fail naming ``what`` never happened."""
    deadline = time.monotonic() + WAIT_S
    while True:
        got = cond()
        if got:
            return got
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the run ended ({proc.returncode}) before {what}: {proc.stderr.read()}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} did not happen within {WAIT_S:.0f} s")
        time.sleep(0.05)


def test_worker_killed_mid_chunk_still_gives_the_local_bits(tmp_path):
    if not DASK.exists():
        pytest.skip("the dask command is not installed")
    import cloudpickle
    from distributed import Client

    study = write_study(tmp_path / "study.yaml", long_chunk_study())
    local = tmp_path / "local"
    assert run_inprocess(study, local) == 0

    out = tmp_path / "dask"
    (tmp_path / "cluster").mkdir()
    cloudpickle.register_pickle_by_value(sys.modules[__name__])     # the workers cannot import this file
    try:
        with _cluster(tmp_path / "cluster", 2) as address, Client(address, timeout="10s") as watch:
            proc = popen("run", study, "--out", out, "--scheduler", address, "--no-report")
            try:
                def a_chunk_executing():
                    try:
                        running = watch.run(_executing)
                    except Exception:        # a worker mid-start or mid-restart does not answer yet
                        return None
                    for addr, (pid, keys) in running.items():
                        chunks = [k for k in keys if k.startswith("chunk-")]
                        if chunks:
                            return addr, pid, chunks[0]
                    return None

                addr, victim, key = _wait("a chunk running on a worker", a_chunk_executing, proc)
                assert victim != os.getpid()
                index = int(key.rsplit("-", 1)[1])
                os.kill(victim, signal.SIGKILL)
                # the scheduler saw the worker die (its nanny may start a new one under a new address)
                _wait(f"the killed worker {addr} leaving the scheduler",
                      lambda: addr not in watch.scheduler_info()["workers"])
                stdout, stderr = proc.communicate(timeout=WAIT_S)
                # the chunk the killed worker was running went to a worker again
                sent = watch.run_on_scheduler(_times_sent_to_a_worker, key)
            finally:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert proc.returncode == 0, stderr
    assert 0 <= index < 4
    assert sent >= 2, f"chunk {index} was sent to a worker {sent} time(s)"
    assert_results_identical(local, out)
