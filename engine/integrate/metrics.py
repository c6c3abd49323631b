"""Reductions over the record window and their result columns (docs/model.md sections 5 and 7).

The definitions here are the contract that every integrator (the numpy reference, the Taichi kernels)
implements: samples at the start of each of the P*S fixed steps of the record window, means by the
rectangle rule (exact trapezoid for a periodic window), contact-regime fractions time-weighted with the
crossing times located by linear interpolation of delta within each step, Kv extremes that also take
the cubic Hermite interpolant of delta between the samples at its force's stationary points (5.22),
harmonic amplitudes a = 2 |c| of the single-sided DFT of delta at l f_m / q.
"""

from __future__ import annotations

import numpy as np

from herringbone.model.mesh_force import mesh_force

PER_MESH_METRICS = ("kv_max", "kv_min", "kv_mean", "kv_rms", "kv_back_max", "dpp_um", "sep_frac", "back_frac")
PER_KIND_METRICS = ("kv_max", "kv_peak_mean", "kv_mean", "kv_rms", "kv_min", "kv_back_max", "dpp_um",
                    "sep_frac", "back_frac")
REGIMES = ("no_impact", "single_sided", "double_sided")


def interval_fractions(d0: np.ndarray, d1: np.ndarray, b: float) -> tuple[np.ndarray, np.ndarray]:
    """Shares of a step with |delta| <= b and with delta < -b, for delta linear between d0 and d1."""
    d0 = np.asarray(d0, dtype=float)
    d1 = np.asarray(d1, dtype=float)
    dd = d1 - d0
    flat = dd == 0.0
    safe = np.where(flat, 1.0, dd)
    # share below a level c: increasing -> theta < (c - d0)/dd ; decreasing -> theta > (c - d0)/dd
    def below(c: float) -> np.ndarray:
        th = np.clip((c - d0) / safe, 0.0, 1.0)
        share = np.where(dd > 0.0, th, 1.0 - th)
        return np.where(flat, (d0 < c).astype(float), share)

    back = below(-b)
    under_b = below(b)
    sep = under_b - back
    return np.maximum(sep, 0.0), back



def interpolated_force_points(d0, r0, d1, r1, k0, k1, h, b, c, damping_always: bool):
    """The mesh force at the points of one step, docs/model.md (5.22), where the force of the cubic Hermite
    interpolant of delta (values d0, d1 and rates r0, r1 at the step's ends) is stationary, in contact
    (two) and in the gap (the damper's, at the inflection), and where the interpolant crosses +b and -b
    (the contact side's force there, with the deflection returned as +-b itself; without a crossing the
    step's start): five (F, D) pairs, each a force and its deflection, broadcast over the inputs.

    The stiffness within the step is linear between k0 and k1; ``h`` is the step in the units the rates
    are per (any consistent set of units gives the same forces). The points are clamped to the step, so
    each is a point of the interpolant (or the contact side's limit at a crossing): a Kv extreme that
    takes them moves towards the interpolant's extreme, never beyond it. The kernels do the same
    operations."""
    d0, r0, d1, r1 = (np.asarray(a, dtype=float) for a in (d0, r0, d1, r1))
    k0, k1 = np.asarray(k0, dtype=float), np.asarray(k1, dtype=float)
    a1 = h * r0
    a2 = 3.0 * (d1 - d0) - h * (2.0 * r0 + r1)
    a3 = 2.0 * (d0 - d1) + h * (r0 + r1)
    km = 0.5 * (k0 + k1)
    ch = c / h
    A = 3.0 * km * a3
    B = 2.0 * km * a2 + 6.0 * ch * a3
    C = km * a1 + 2.0 * ch * a2
    disc = np.maximum(B * B - 4.0 * A * C, 0.0)
    qq = -0.5 * (B + np.where(B >= 0.0, 1.0, -1.0) * np.sqrt(disc))
    th1 = np.where(A != 0.0, qq / np.where(A != 0.0, A, 1.0), 0.0)
    th2 = np.where(qq != 0.0, C / np.where(qq != 0.0, qq, 1.0), 0.0)
    th3 = np.where(a3 != 0.0, -a2 / np.where(a3 != 0.0, 3.0 * a3, 1.0), 0.0)
    out = []
    for th in (th1, th2, th3):
        th = np.minimum(np.maximum(th, 0.0), 1.0)
        D = d0 + th * (a1 + th * (a2 + th * a3))
        Dt = (a1 + th * (2.0 * a2 + 3.0 * th * a3)) / h
        out.append((mesh_force(D, Dt, k0 + (k1 - k0) * th, b, c, damping_always), D))
    f_start = mesh_force(d0, r0, k0, b, c, damping_always)
    dd = d1 - d0
    for level in (b, -b):
        # where delta crosses +-b: the contact side's force c D_theta / h (the spring's is zero there)
        cross = (d0 - level) * (d1 - level) < 0.0
        th = np.where(cross, (level - d0) / np.where(dd != 0.0, dd, 1.0), 0.0)
        g = d0 + th * (a1 + th * (a2 + th * a3)) - level
        gs = a1 + th * (2.0 * a2 + 3.0 * th * a3)
        th = np.where(cross & (gs != 0.0), th - g / np.where(gs != 0.0, gs, 1.0), th)     # one Newton step
        th = np.minimum(np.maximum(th, 0.0), 1.0)
        Dt = (a1 + th * (2.0 * a2 + 3.0 * th * a3)) / h
        out.append((np.where(cross, c * Dt, f_start), np.where(cross, level, d0)))
    return tuple(out)


def two_flank_interval_fractions(d0: np.ndarray, d1: np.ndarray, c0: np.ndarray, c1: np.ndarray,
                                 b: float) -> tuple[np.ndarray, np.ndarray]:
    """The shares of :func:`interval_fractions` for the translational model's two flanks (docs/model.md
    (8.10)): back-side contact where the coast deflection (c0 -> c1) is below -b, separation where the
    drive deflection (d0 -> d1) is at most b and the coast flank is not in contact. With equal
    deflections on both flanks this is :func:`interval_fractions` up to round-off."""
    sep_d, back_d = interval_fractions(d0, d1, b)
    _, back_c = interval_fractions(c0, c1, b)
    return np.maximum(sep_d + back_d - back_c, 0.0), back_c

def detect_period(defl: np.ndarray, rate: np.ndarray, tol: float, q_max: int,
                  omega_m: float | None = None) -> int:
    """Smallest q <= q_max with |P_{n-m} - P_{n-m-q}| <= tol max|P_n| for m = 0..3, else 0 (docs/model.md (5.10)).

    ``defl`` (um) and ``rate`` (mm/s) are the Poincare points (points, meshes): the section state in
    mesh coordinates, equivalent to the reduced state (y, y'). With ``omega_m`` (rad/s) the rates are
    brought to lengths (rate / omega_m, um) and one scale, the largest entry of the whole state P_n,
    serves both, as docs/model.md (5.10) writes it; a state settled at rest then counts as period 1.
    Without it, deflections and rates are compared each against its own scale.
    """
    n = defl.shape[0]
    if omega_m is not None:
        rate = rate * 1e3 / omega_m
        blocks = [np.concatenate([defl, rate], axis=1)]
    else:
        blocks = [defl, rate]
    for q in range(1, q_max + 1):
        if n < q + 4:
            break
        ok = True
        for block in blocks:
            scale = np.abs(block[-1]).max()
            scale = scale if scale > 0.0 else 1.0
            for m in range(4):
                if np.abs(block[n - 1 - m] - block[n - 1 - m - q]).max() > tol * scale:
                    ok = False
                    break
            if not ok:
                break
        if ok:
            return q
    return 0


def detect_periods(defl: np.ndarray, rate: np.ndarray, tol: np.ndarray, q_max: np.ndarray,
                   omega_m: np.ndarray) -> np.ndarray:
    """:func:`detect_period` with ``omega_m`` of many variants at once: ``defl``, ``rate`` (variants,
    points, meshes), ``tol``, ``q_max``, ``omega_m`` per variant. The same elementwise operations and
    maxima (exact in any order), so each entry is the variant's own detect_period."""
    V, n, _ = defl.shape
    out = np.zeros(V, dtype=np.int64)
    if not V:
        return out
    block = np.concatenate([defl, rate * 1e3 / omega_m[:, None, None]], axis=2)
    scale = np.abs(block[:, -1]).max(axis=1)
    scale = np.where(scale > 0.0, scale, 1.0)
    lim = tol * scale
    undecided = np.ones(V, dtype=bool)
    for q in range(1, int(q_max.max()) + 1):
        if n < q + 4:
            break
        ok = undecided & (q <= q_max)
        for m in range(4):
            # a NaN maximum compares False, as in detect_period
            ok &= ~(np.abs(block[:, n - 1 - m] - block[:, n - 1 - m - q]).max(axis=1) > lim)
        out[ok] = q
        undecided &= ~ok
    return out


def kind_columns(per_mesh: dict[str, np.ndarray], kind_index: np.ndarray, kinds: tuple[str, ...]) -> dict:
    """Per-kind columns from per-mesh metrics of shape (variants, meshes)."""
    out = {}
    for k, kind in enumerate(kinds):
        sel = kind_index == k
        suffix = f"_{kind}" if kind else ""
        mx = per_mesh["kv_max"][:, sel]
        out[f"kv_max{suffix}"] = mx.max(axis=1)
        out[f"kv_peak_mean{suffix}"] = mx.mean(axis=1)
        out[f"kv_mean{suffix}"] = per_mesh["kv_mean"][:, sel].mean(axis=1)
        out[f"kv_rms{suffix}"] = np.sqrt((per_mesh["kv_rms"][:, sel] ** 2).mean(axis=1))
        out[f"kv_min{suffix}"] = per_mesh["kv_min"][:, sel].min(axis=1)
        out[f"kv_back_max{suffix}"] = per_mesh["kv_back_max"][:, sel].max(axis=1)
        out[f"dpp_um{suffix}"] = per_mesh["dpp_um"][:, sel].max(axis=1)
        out[f"sep_frac{suffix}"] = per_mesh["sep_frac"][:, sel].mean(axis=1)
        out[f"back_frac{suffix}"] = per_mesh["back_frac"][:, sel].mean(axis=1)
    return out


def regime_of(sep: np.ndarray, back: np.ndarray) -> np.ndarray:
    """Worst contact regime over the meshes of each variant (rows of (variants, meshes) arrays)."""
    has_back = (back > 0.0).any(axis=1)
    has_sep = (sep > 0.0).any(axis=1)
    return np.where(has_back, "double_sided", np.where(has_sep, "single_sided", "no_impact"))


def mesh_columns(per_mesh: dict[str, np.ndarray], names: tuple[str, ...]) -> dict:
    out = {}
    for metric in PER_MESH_METRICS:
        for j, nm in enumerate(names):
            out[f"{metric}_{nm}"] = per_mesh[metric][:, j]
    return out
