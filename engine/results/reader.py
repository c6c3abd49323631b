"""Reading a results directory: ``herringbone.results.open(DIR)``.

Returns the summary table (pandas), the variant-aligned arrays and the time series as numpy arrays,
the manifest and the resolved study. An unfinished run is readable too: its done chunks are merged.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from herringbone.errors import InputError
from herringbone.results.store import ResultsDir, translational_columns


@dataclass
class Results:
    path: Path
    manifest: dict
    study: dict
    summary: object                      # pandas DataFrame, one row per variant, sorted by variant
    # arrays: poincare_defl_um (V, P, m), poincare_rate_mm_s, harmonics_um (V, m, L, Q), ...
    arrays: dict
    _series: dict = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return bool(self.manifest.get("complete"))

    def time_series_variants(self) -> list[int]:
        return sorted({int(k[2:9]) for k in self._series})

    def time_series(self, variant: int) -> dict[str, np.ndarray]:
        """Decimated series of one recorded variant: t_s (samples,), delta_um, kv, force_n (samples, meshes);
        a translational variant also its bodies' series, (samples,) each (docs/results.md)."""
        prefix = f"ts{variant:07d}_"
        out = {k[len(prefix):]: v for k, v in self._series.items() if k.startswith(prefix)}
        if not out:
            raise KeyError(f"variant {variant} has no stored time series")
        return out

    def mesh_names(self) -> list[str]:
        cols = [c for c in self.summary.columns if c.startswith("kv_max_") and c[7:] not in ("sp", "rp")]
        return [c[7:] for c in cols]

    def translational_columns(self) -> list[str]:
        """The columns of model: translational rows (docs/results.md): load sharing, bearing forces, sun
        orbit, axial motion; NaN in the rows of rotational variants."""
        return self.manifest.get("translational_columns") or translational_columns(self.summary.columns)

    def translational_rows(self):
        """The summary rows of model: translational variants (every row of a translational study)."""
        s = self.summary
        if "model" in s:
            return s[s["model"] == "translational"]
        base = (self.study.get("base_parameters") or {}).get("model", "rotational")
        return s if base == "translational" else s.iloc[0:0]

    def row(self, variant: int) -> dict:
        s = self.summary
        return s[s["variant"] == variant].iloc[0].to_dict()


def is_results_dir(path: Path) -> bool:
    return (path / "manifest.json").exists() and (path / "study.yaml").exists()


def open(path: str | Path) -> Results:  # noqa: A001 - the documented name
    p = Path(path)
    if not p.exists():
        raise InputError("no such results directory", source=str(p))
    if not is_results_dir(p):
        raise InputError("not a herringbone results directory (no manifest.json and study.yaml)", source=str(p))
    manifest = json.loads((p / "manifest.json").read_text())
    study = yaml.safe_load((p / "study.yaml").read_text())
    series: dict = {}
    if (p / "summary.parquet").exists() and manifest.get("complete"):
        summary = pd.read_parquet(p / "summary.parquet")
        with np.load(p / "arrays.npz", allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        if (p / "time_series.npz").exists():
            with np.load(p / "time_series.npz", allow_pickle=False) as z:
                series = {k: z[k] for k in z.files}
    else:
        merged = ResultsDir(p).merge_chunks()          # the done chunks, merged as a finished run merges them
        summary, arrays, series = merged.summary, merged.arrays, merged.series
    return Results(path=p, manifest=manifest, study=study, summary=summary, arrays=arrays, _series=series)
