"""Helpers shared by the study tests: writing study files, running the console script, and comparing
two results directories bit for bit."""

from __future__ import annotations

import io
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from conftest import herringbone_exe

SOLVER_FAST = {"steps_per_period": 64, "transient_periods": 40, "record_periods": 12}


def study_dict(name: str, factors: dict, **extra) -> dict:
    d = {"schema": 1, "name": name, "gearset": "paper2016", "factors": factors,
         "solver": dict(SOLVER_FAST)}
    for k, v in extra.items():
        if k == "solver":
            d["solver"].update(v)
        else:
            d[k] = v
    return d


def write_study(path: Path, data: dict) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def run_inprocess(study_path: Path, out: Path, **kw) -> int:
    from herringbone.study.runner import run_study
    from herringbone.study.schema import load_study

    study = load_study(study_path)
    return run_study(study, out, stream=io.StringIO(), study_text=study_path.read_text(), **kw)


def cli(*args, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([herringbone_exe(), *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          **kw)


def popen(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen([herringbone_exe(), *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


def wait_for(path: Path, proc: subprocess.Popen | None = None, timeout: float = 900.0) -> None:
    t0 = time.monotonic()
    while not path.exists():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"process ended ({proc.returncode}) before {path} appeared: "
                                 f"{proc.stderr.read() if proc.stderr else ''}")
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"{path} did not appear within {timeout} s")
        time.sleep(0.02)


def one_line(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if not ln.startswith("[Taichi]")]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


# ---------------------------------------------------------------------------------------- comparisons
def assert_frames_identical(a: pd.DataFrame, b: pd.DataFrame, ignore: tuple[str, ...] = ()) -> None:
    a = a.drop(columns=[c for c in ignore if c in a])
    b = b.drop(columns=[c for c in ignore if c in b])
    assert list(a.columns) == list(b.columns)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    for c in a.columns:
        x, y = a[c].to_numpy(), b[c].to_numpy()
        if x.dtype.kind in "fiub":
            assert x.dtype == y.dtype, c
            assert x.tobytes() == y.tobytes(), f"column {c} differs in its bits"
        else:
            assert [None if (isinstance(v, float) and np.isnan(v)) else v for v in x] == \
                   [None if (isinstance(v, float) and np.isnan(v)) else v for v in y], c


def assert_arrays_identical(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert x.dtype == y.dtype and x.shape == y.shape, k
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), k
        assert x.tobytes() == y.tobytes(), f"array {k} differs in its bits"


def load_npz(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def assert_results_identical(dir_a: Path, dir_b: Path) -> None:
    """summary.parquet, arrays.npz and time_series.npz of two results directories, bit for bit."""
    sa, sb = pd.read_parquet(dir_a / "summary.parquet"), pd.read_parquet(dir_b / "summary.parquet")
    assert_frames_identical(sa, sb)
    assert_arrays_identical(load_npz(dir_a / "arrays.npz"), load_npz(dir_b / "arrays.npz"))
    ta, tb = dir_a / "time_series.npz", dir_b / "time_series.npz"
    assert ta.exists() == tb.exists()
    if ta.exists():
        assert_arrays_identical(load_npz(ta), load_npz(tb))

