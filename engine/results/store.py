"""The results directory: its one writer and its one chunk merge.

Written chunk by chunk with atomic renames, so a run killed at any moment (even by SIGKILL) resumes
without loss or duplication; one run at a time holds the directory's lock (DIR/.lock, with its pid).

    DIR/study.yaml              the study as resolved, every default filled in
    DIR/manifest.json           versions, fingerprint, seed, chunk and status counts, timings
    DIR/variants.parquet        the variant table (factor values), written before the first chunk
    DIR/chunks/NAME_NNNNNN.parquet  per-chunk tables of orbit studies (branches, special_points); first
    DIR/chunks/NNNNNN.npz       per-chunk arrays; written next
    DIR/chunks/NNNNNN.parquet   per-chunk summary rows; its presence marks the chunk as done
    DIR/summary.parquet         one row per variant (written when every chunk is done)
    DIR/arrays.npz              variant-aligned arrays, numpy's npz (see docs/results.md)
    DIR/time_series.npz         decimated time series of the chosen variants
    DIR/trials.parquet          optimisation studies: one row per trial (chunks/trials_NNNNNN.parquet per round)
    DIR/optuna.db               optimisation studies: the optimiser's own storage (SQLite), committed per round

npz is chosen because numpy alone reads it (no HDF5 or Zarr library), each file is written whole and
renamed into place (the atomic unit a resume needs), and arrays keep their dtype bit for bit.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import platform
import re
import shutil
import subprocess
import time
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from herringbone.errors import InputError

MANIFEST_VERSION = 1
CHUNK_SUMMARY = re.compile(r"^(\d{6})\.parquet$")     # NNNNNN.parquet only, never NAME_NNNNNN.parquet
ORBIT_TABLES = ("branches", "special_points")     # per-chunk tables of continuation studies
CHUNK_TABLES = (*ORBIT_TABLES, "trials")          # and the trial table of an optimisation round
LOCK_NAME = ".lock"
# The result columns of model: translational rows (docs/model.md (8.14), (8.19)-(8.22)); the support,
# bearing and axial names follow the supports each variant has, so they are known by their prefixes.
TRANSLATIONAL_COLUMNS = ("k_gamma_sp", "k_gamma_rp", "k_gamma_dyn_sp", "k_gamma_dyn_rp", "sun_orbit_um")
TRANSLATIONAL_PREFIXES = ("support_force_max_n_", "bearing_force_max_n_", "axial_pp_um_")


def translational_columns(columns) -> list[str]:
    """The translational result columns among ``columns``, in their order."""
    return [c for c in columns if c in TRANSLATIONAL_COLUMNS or c.startswith(TRANSLATIONAL_PREFIXES)]


def atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def write_parquet(path: Path, frame) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    table = pa.Table.from_pandas(frame, preserve_index=False)
    pq.write_table(table, tmp)
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def package_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("herringbone", "taichi", "numpy", "scipy", "pyarrow", "pandas", "rerun-sdk", "viser", "dask",
                "distributed"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            pass
    return out


def git_revision() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5)
        if rev.returncode == 0:
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                                   capture_output=True, text=True, timeout=5).stdout.strip()
            return rev.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return None


class ResultsDir:
    """Reading and writing one results directory."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.chunks = self.path / "chunks"

    # ------------------------------------------------------------------ layout
    def manifest_path(self) -> Path:
        return self.path / "manifest.json"

    def chunk_paths(self, index: int) -> tuple[Path, Path]:
        stem = f"{index:06d}"
        return self.chunks / f"{stem}.npz", self.chunks / f"{stem}.parquet"

    def exists(self) -> bool:
        return self.manifest_path().exists()

    def read_manifest(self) -> dict:
        return json.loads(self.manifest_path().read_text())

    def write_manifest(self, manifest: dict) -> None:
        atomic_write_text(self.manifest_path(), json.dumps(manifest, indent=2, default=_json_default) + "\n")

    def chunk_done(self, index: int) -> bool:
        npz, pq = self.chunk_paths(index)
        return npz.exists() and pq.exists()

    # ------------------------------------------------------------------ chunks
    def write_chunk(self, index: int, frame, arrays: dict[str, np.ndarray], tables: dict | None = None) -> None:
        self.chunks.mkdir(parents=True, exist_ok=True)
        for name, table in (tables or {}).items():
            if name not in CHUNK_TABLES:
                raise ValueError(f"unknown chunk table {name!r}")
            write_parquet(self.chunks / f"{name}_{index:06d}.parquet", table)
        npz, summary = self.chunk_paths(index)
        write_npz(npz, arrays)
        write_parquet(summary, frame)   # last: its presence marks the chunk done

    def done_chunk_indices(self) -> list[int]:
        """Indices of the chunks whose summary (written last) is present, in order."""
        if not self.chunks.exists():
            return []
        out = []
        for p in self.chunks.iterdir():
            m = CHUNK_SUMMARY.match(p.name)
            if m and (self.chunks / f"{m.group(1)}.npz").exists():
                out.append(int(m.group(1)))
        return sorted(out)

    def read_chunk_arrays(self, index: int) -> dict[str, np.ndarray]:
        npz, _ = self.chunk_paths(index)
        with np.load(npz, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}

    def read_chunk_frame(self, index: int):
        _, summary = self.chunk_paths(index)
        return pd.read_parquet(summary)

    def merge_chunks(self, indices: list[int] | None = None) -> Merged:
        """The one merge of chunks into variant order: summary rows, arrays (padded with NaN where chunks
        differ in width, e.g. mixed topologies) and time series. Default: every done chunk."""
        indices = self.done_chunk_indices() if indices is None else list(indices)
        frames = [self.read_chunk_frame(i) for i in indices]
        summary = (pd.concat(frames, ignore_index=True).sort_values("variant", kind="stable").reset_index(drop=True)
                   if frames else pd.DataFrame())
        parts: dict[str, list] = {}
        series: dict[str, np.ndarray] = {}
        for i in indices:
            for k, v in self.read_chunk_arrays(i).items():
                if k.startswith("ts"):
                    series[k] = v
                else:
                    parts.setdefault(k, []).append(v)
        arrays: dict[str, np.ndarray] = {}
        if parts:
            order = np.argsort(np.concatenate(parts["variant"]), kind="stable")
            for k, v in parts.items():
                if v[0].ndim > 1:
                    # meshes sit on axis 1 (harmonics) or 2 (Poincare points): pad every axis to the widest
                    shape = [max(a.shape[d] for a in v) for d in range(1, v[0].ndim)]
                    v = [a if list(a.shape[1:]) == shape else
                         np.pad(a.astype(float), [(0, 0)] + [(0, w - a.shape[d + 1]) for d, w in enumerate(shape)],
                                constant_values=np.nan) for a in v]
                arrays[k] = np.concatenate(v)[order]
        return Merged(summary=summary, arrays=arrays, series=series)

    def merge_table(self, name: str, indices: list[int] | None = None):
        """A per-chunk table (branches, special_points) of the given (default: done) chunks, concatenated."""
        indices = self.done_chunk_indices() if indices is None else list(indices)
        parts = [pd.read_parquet(p) for i in indices if (p := self.chunks / f"{name}_{i:06d}.parquet").exists()]
        parts = [p for p in parts if len(p)]
        return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()

    def write_final(self, merged: Merged, tables: dict | None = None) -> None:
        """The merged files of a finished run (summary.parquet last: the complete flag is the manifest's)."""
        write_npz(self.path / "arrays.npz", merged.arrays)
        if merged.series:
            write_npz(self.path / "time_series.npz", merged.series)
        for name, table in (tables or {}).items():
            write_parquet(self.path / f"{name}.parquet", table)
        write_parquet(self.path / "summary.parquet", merged.summary)

    def write_text(self, name: str, text: str) -> None:
        atomic_write_text(self.path / name, text)

    def write_table(self, name: str, frame) -> None:
        write_parquet(self.path / name, frame)

    # ------------------------------------------------------------------ lock
    def lock(self) -> RunLock:
        """Take the directory's exclusive lock (see :class:`RunLock`); InputError if a live run holds it."""
        self.path.mkdir(parents=True, exist_ok=True)
        return RunLock(self.path / LOCK_NAME).acquire()

    def clear(self) -> None:
        """Remove an old run's files (``--restart``); keeps unrelated files in the directory."""
        for name in ("manifest.json", "study.yaml", "study.source.yaml", "variants.parquet", "summary.parquet",
                     "arrays.npz", "branches.parquet", "special_points.parquet",
                     "time_series.npz", "recording.rrd", "trials.parquet", "optuna.db", "optuna.db-journal"):
            p = self.path / name
            if p.exists():
                p.unlink()
        if self.chunks.exists():
            shutil.rmtree(self.chunks)
        rep = self.path / "report"
        if rep.exists():
            shutil.rmtree(rep)


@dataclass
class Merged:
    summary: Any                          # pandas DataFrame, one row per variant, in variant order
    arrays: dict                          # name -> ndarray, first axis the variants in that order
    series: dict                          # tsNNNNNNN_name -> ndarray


class RunLock:
    """An exclusive ``flock`` on DIR/.lock, which holds the pid of the run that has it.

    The kernel releases a flock when its process dies (even by SIGKILL), so a lock file left by a dead
    run is simply taken over; a live holder makes a second run (or a ``--resume`` while it runs) stop
    with one line naming its pid, before anything is written.
    """

    def __init__(self, path: Path):
        self.path = path
        self.fd: int | None = None

    def acquire(self) -> RunLock:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                os.close(fd)
                raise
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise InputError(f"another herringbone run (pid {holder}) is writing to this results directory; "
                             f"wait for it to finish or stop it", source=str(self.path.parent)) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is not None:
            os.ftruncate(self.fd, 0)
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None

    def __enter__(self) -> RunLock:
        return self

    def __exit__(self, *exc) -> bool:
        self.release()
        return False


def new_manifest(study, n_variants: int, n_chunks: int) -> dict:
    return {
        "manifest_version": MANIFEST_VERSION,
        "schema": 1,
        "study": study.name,
        "fingerprint": study.fingerprint(),
        "seed": study.design.seed,
        "design": study.design.kind,
        "n_variants": n_variants,
        "n_chunks": n_chunks,
        "chunks_done": 0,
        "complete": False,
        "counts": {"ok": 0, "diverged": 0, "failed": 0},
        "versions": package_versions(),
        "git_revision": git_revision(),
        "host": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "timings": {"compute_s": 0.0, "wall_s": 0.0},
        "notes": [],
    }


def _json_default(o: Any):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
