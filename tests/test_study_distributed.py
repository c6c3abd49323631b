"""Distributed execution on Dask: a real scheduler and two real worker processes on 127.0.0.1, and a
LocalCluster (``--workers 2``), each giving the same bits as a local run."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from study_helpers import assert_results_identical, cli, one_line, run_inprocess, study_dict, write_study

pytestmark = [pytest.mark.slow, pytest.mark.dask]

pytest.importorskip("distributed")

DASK = Path(sys.executable).with_name("dask")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    """SIGTERM to the process group we started (a nanny and its worker), then SIGKILL if it lingers."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=10)


@contextlib.contextmanager
def _cluster(root, n_workers: int, env: dict | None = None):
    """``dask scheduler`` and ``n_workers`` ``dask worker`` processes (one thread each) on 127.0.0.1."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs: list[subprocess.Popen] = []
    logs = []

    def start(args, name, extra=None):
        log = open(root / f"{name}.log", "w")
        logs.append(log)
        p = subprocess.Popen([str(DASK), *args], stdout=log, stderr=subprocess.STDOUT, cwd=root,
                             start_new_session=True, env={**os.environ, **(extra or {})})
        procs.append(p)
        return p

    try:
        start(["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"], "scheduler")
        for k in range(n_workers):
            start(["worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                   "--host", "127.0.0.1", "--local-directory", str(root / f"w{k}"), "--name", f"w{k}"],
                  f"worker{k}", env)
        from distributed import Client

        deadline = time.monotonic() + 90
        client = None
        while client is None:
            try:
                client = Client(address, timeout="5s")
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        try:
            client.wait_for_workers(n_workers, timeout=90)
            assert len(client.scheduler_info()["workers"]) == n_workers
        finally:
            client.close()
        yield address
    finally:
        for p in reversed(procs):
            _stop(p)
        for log in logs:
            log.close()
    for p in procs:
        assert p.poll() is not None


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes (one thread each); torn down afterwards."""
    if not DASK.exists():
        pytest.skip("the dask command is not installed")
    root = tmp_path_factory.mktemp("dask")
    with _cluster(root, 2) as address:
        yield address, root


def plain_study() -> dict:
    return study_dict("dist", {"speed_rpm": [6000, 8000, 10000, 12000], "backlash_um": [0, 10]},
                      solver={"chunk_variants": 2}, outputs={"time_series": {"rows": [1, 6], "decimate": 4}})


def sweep_study() -> dict:
    return study_dict("dist-sweep", {"speed_rpm": [9000, 10000, 11000, 12000], "backlash_um": [0, 10]},
                      set={"torque_nm": 600}, sweep={"factor": "speed_rpm", "direction": "both"},
                      solver={"chunk_variants": 2})


def mixed_study() -> dict:
    """Both models side by side, one variant per chunk: the translational chunks on the workers too."""
    return study_dict("dist-mixed", {"model": ["rotational", "translational"], "speed_rpm": [8000, 11000]},
                      solver={"chunk_variants": 1}, outputs={"time_series": {"rows": [0, 3], "decimate": 4}})


@pytest.fixture(scope="module")
def local_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("local")
    out = {}
    for name, data in (("plain", plain_study()), ("sweep", sweep_study()), ("mixed", mixed_study())):
        p = write_study(root / f"{name}.yaml", data)
        assert run_inprocess(p, root / name) == 0
        out[name] = (p, root / name)
    return out


@pytest.mark.parametrize("which", ["plain", "sweep", "mixed"])
def test_scheduler_and_two_workers_give_the_local_bits(dask_cluster, local_runs, tmp_path, which):
    address, root = dask_cluster
    p, local = local_runs[which]
    out = tmp_path / "dask"
    proc = cli("run", p, "--out", out, "--scheduler", address, "--no-report", timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert_results_identical(local, out)
    # the chunks ran on the workers (each keeps the design table of the studies it ran); the four
    # independent chunks of the plain study are spread over both
    from distributed import Client

    fp = __import__("herringbone.study.schema", fromlist=["load_study"]).load_study(p).fingerprint()
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])     # the workers cannot import this file
    try:
        with Client(address, timeout="10s") as c:
            ran = c.run(_ran_study, fp)
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert len(ran) == 2
    assert any(ran.values())
    if which == "plain":
        assert all(ran.values()), ran


def _ran_study(fingerprint: str) -> bool:
    from herringbone.study import execute

    return fingerprint in execute._TABLES


def test_local_cluster_workers_2_gives_the_local_bits(local_runs, tmp_path):
    p, local = local_runs["plain"]
    out = tmp_path / "lc"
    proc = cli("run", p, "--out", out, "--workers", "2", "--no-report", timeout=900)
    assert proc.returncode == 0, proc.stderr
    assert_results_identical(local, out)


def test_unreachable_scheduler_is_one_line_exit_2(local_runs, tmp_path):
    p, _ = local_runs["plain"]
    port = _free_port()              # nothing listens there
    proc = cli("run", p, "--out", tmp_path / "x", "--scheduler", f"tcp://127.0.0.1:{port}", "--no-report",
               timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "cannot reach the Dask scheduler" in one_line(proc.stderr)
    assert not (tmp_path / "x").exists()             # checked before anything is written
    bad = cli("run", p, "--out", tmp_path / "y", "--scheduler", "127.0.0.1", "--no-report", timeout=120)
    assert bad.returncode == 2 and "tcp://HOST:PORT" in one_line(bad.stderr)


def test_a_chunk_failing_on_a_worker_is_one_line_exit_1(local_runs, tmp_path):
    """A worker that cannot run a chunk (here its HERRINGBONE_THREADS is not a number, so the chunk
    raises there): the run stops with one line naming the chunk and the error, exit status 1, no
    traceback, and the results directory with its manifest stays for --resume."""
    if not DASK.exists():
        pytest.skip("the dask command is not installed")
    p, _ = local_runs["plain"]
    out = tmp_path / "broken"
    (tmp_path / "cluster").mkdir()
    with _cluster(tmp_path / "cluster", 1, env={"HERRINGBONE_THREADS": "two"}) as address:
        proc = cli("run", p, "--out", out, "--scheduler", address, "--no-report", timeout=600)
    assert proc.returncode == 1, proc.stderr
    line = one_line(proc.stderr)
    assert "failed on a Dask worker" in line and "ValueError" in line and "--resume" in line
    assert (out / "manifest.json").exists()


def test_workers_must_be_positive(local_runs, tmp_path):
    p, _ = local_runs["plain"]
    proc = cli("run", p, "--out", tmp_path / "x", "--workers", "0", timeout=60)
    assert proc.returncode == 2
    assert "--workers" in one_line(proc.stderr)
    assert not (tmp_path / "x").exists()
