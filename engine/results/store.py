"""The results directory: written chunk by chunk with atomic renames, so a run killed at any moment
(even by SIGKILL) resumes without loss or duplication.

    DIR/study.yaml              the study as resolved, every default filled in
    DIR/manifest.json           versions, fingerprint, seed, chunk and status counts, timings
    DIR/variants.parquet        the variant table (factor values), written before the first chunk
    DIR/chunks/NNNNNN.npz       per-chunk arrays; written first
    DIR/chunks/NNNNNN.parquet   per-chunk summary rows; its presence marks the chunk as done
    DIR/summary.parquet         one row per variant (written when every chunk is done)
    DIR/arrays.npz              variant-aligned arrays, numpy's npz (see docs/results.md)
    DIR/time_series.npz         decimated time series of the chosen variants

npz is chosen because numpy alone reads it (no HDF5 or Zarr library), each file is written whole and
renamed into place (the atomic unit a resume needs), and arrays keep their dtype bit for bit.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

MANIFEST_VERSION = 1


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
    import pyarrow as pa
    import pyarrow.parquet as pq

    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    table = pa.Table.from_pandas(frame, preserve_index=False)
    pq.write_table(table, tmp)
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def package_versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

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
    def write_chunk(self, index: int, frame, arrays: dict[str, np.ndarray]) -> None:
        self.chunks.mkdir(parents=True, exist_ok=True)
        npz, pq = self.chunk_paths(index)
        write_npz(npz, arrays)
        write_parquet(pq, frame)        # last: its presence marks the chunk done

    def read_chunk_arrays(self, index: int) -> dict[str, np.ndarray]:
        npz, _ = self.chunk_paths(index)
        with np.load(npz, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}

    def read_chunk_frame(self, index: int):
        import pandas as pd

        _, pq = self.chunk_paths(index)
        return pd.read_parquet(pq)

    def clear(self) -> None:
        """Remove an old run's files (``--restart``); keeps unrelated files in the directory."""
        import shutil

        for name in ("manifest.json", "study.yaml", "study.source.yaml", "variants.parquet", "summary.parquet",
                     "arrays.npz", "branches.parquet", "special_points.parquet",
                     "time_series.npz", "recording.rrd"):
            p = self.path / name
            if p.exists():
                p.unlink()
        if self.chunks.exists():
            shutil.rmtree(self.chunks)
        rep = self.path / "report"
        if rep.exists():
            shutil.rmtree(rep)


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
