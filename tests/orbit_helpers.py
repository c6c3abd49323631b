"""What the periodic-orbit tests share: the monodromy of a shooting batch against central differences of
its discrete period map."""

from __future__ import annotations

import numpy as np


def monodromy_and_differences(batch, u: np.ndarray, periods: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(the monodromy the kernel's tangents give at the reduced state u, the central differences of the
    period map at u with a step of 1e-6 of u's largest entry) for the one variant of ``batch``."""
    _, mono, _, _ = batch.integrate(u[None, :], periods, tangents=True)
    eps = 1e-6 * max(np.abs(u).max(), 1.0)
    fd = np.empty_like(mono[0])
    for j in range(u.size):
        du = np.zeros_like(u)
        du[j] = eps
        up, _, _, _ = batch.integrate((u + du)[None, :], periods, tangents=False)
        um, _, _, _ = batch.integrate((u - du)[None, :], periods, tangents=False)
        fd[:, j] = (up[0] - um[0]) / (2 * eps)
    return mono[0], fd
