"""Sobol sensitivity indices from a Saltelli design (herringbone.study.designs samples it).

The outputs of a ``sensitivity`` design come in design order: A (n runs), B (n), AB_1 (n), ..., AB_d (n);
first-order indices by Saltelli (2010), total indices by Jansen, 95 % intervals by bootstrap over the n
sample rows.
"""

from __future__ import annotations

import numpy as np


def sobol_indices(y: np.ndarray, n: int, d: int, bootstrap: int, seed: int) -> dict[str, np.ndarray]:
    """First-order (Saltelli 2010) and total (Jansen) indices with bootstrap 95 % intervals.

    ``y`` is the output in design order: A (n), B (n), AB_1 (n), ..., AB_d (n).
    """
    y = np.asarray(y, dtype=float)
    fA, fB = y[:n], y[n:2 * n]
    fAB = y[2 * n:].reshape(d, n)

    def estimate(idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a, b, ab = fA[idx], fB[idx], fAB[:, idx]
        var = np.var(np.concatenate([a, b]))
        if not var > 0:
            return np.full(d, np.nan), np.full(d, np.nan)
        s1 = np.mean(b * (ab - a), axis=1) / var
        st = 0.5 * np.mean((a - ab) ** 2, axis=1) / var
        return s1, st

    ok = np.isfinite(fA) & np.isfinite(fB) & np.all(np.isfinite(fAB), axis=0)
    base = np.flatnonzero(ok)
    s1, st = estimate(base)
    rng = np.random.default_rng(seed)
    boots1 = np.empty((bootstrap, d))
    bootst = np.empty((bootstrap, d))
    for k in range(bootstrap):
        idx = rng.choice(base, size=base.size, replace=True)
        boots1[k], bootst[k] = estimate(idx)
    return {"S1": s1, "ST": st,
            "S1_lo": np.nanpercentile(boots1, 2.5, axis=0), "S1_hi": np.nanpercentile(boots1, 97.5, axis=0),
            "ST_lo": np.nanpercentile(bootst, 2.5, axis=0), "ST_hi": np.nanpercentile(bootst, 97.5, axis=0),
            "n_used": np.array([base.size])}
