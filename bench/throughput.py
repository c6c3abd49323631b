"""Throughput of the Taichi ensemble against the peers a user would otherwise write (issue 3).

Every implementation integrates the same variants of the paper's set (speed and backlash varied) with
the same fixed RK4 steps (S per mesh period, T transient + P record periods) and the same on-the-fly
reductions (per-mesh Kv max/min/sum/sum of squares, deflection max/min, contact fractions, harmonic
sums at l f_m / q, Poincare points); scipy samples the same instants through its dense output.

Peers:
  numba-dense   @njit(parallel=True), prange over variants, the dense reduced-basis equations
                q = Phi y (what one writes from the paper), inline='always' helpers, k(t) once per
                distinct stage time.
  numba-sparse  the same, on the engine's own formulation: physical coordinates, diagonal M, sparse G.
  numpy         vectorised across variants, sparse formulation.
  scipy         solve_ivp (DOP853, rtol 1e-8) in a loop, the reference right-hand side.
  numba-translational  the translational model (docs/model.md section 8) in the engine's formulation
                (physical coordinates, sparse K_t / C_t entries, drive and coast rows, the two-flank law,
                the load-sharing, support, bearing, orbit and axial reductions): bench/translational_peer.py,
                beside the engine's translational kernel on the same variants (taichi-translational).
  jax           the sparse formulation in JAX (float64, vmap over variants, lax.fori_loop over steps,
                jit); skipped with a note when jax is not installed (pip install 'herringbone[bench]').

End to end: ``herringbone.simulate`` on a table of 1024 variants (S = 128, T = 50, P = 16 -> 24), a
grid (one structure) and a design where every variant has its own inertias and helix angle, beside
the engine's kernel time inside the same call and numba-sparse's kernel alone on the same variants.

Usage: python bench/throughput.py [--quick] [--variants 256 1024 ...] [--e2e-variants 1024]
The last line is: taichi_vs_numba=R taichi_vs_numpy=R taichi_vs_scipy=R fma_fraction=F e2e_vs_numba=R
taichi_vs_jax=R translational_vs_numba=R fma_fraction_translational=F (taichi_vs_numba against
numba-dense, e2e_vs_numba against numba-sparse, the faster numba peer; the translational pair at the
first variant count, its fraction at the last).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

L_HARM, Q_SUB = 8, 4


# ------------------------------------------------------------------------------------------ variants
def make_variants(V: int, S: int, T: int, P: int):
    from herringbone.integrate.ensemble import kernel_shape_of, pack_variant, resolve_for
    from herringbone.model.assembly import assemble
    from herringbone.parameters.loading import load_gearset
    from herringbone.parameters.run_settings import RunSettings

    base = load_gearset("paper2016")
    st = RunSettings(transient_periods=T, record_periods=P, steps_per_period=S)
    rng = np.random.default_rng(1)
    speeds = np.linspace(4000.0, 12000.0, V)
    backl = rng.uniform(0.0, 20.0, V)
    models = [assemble(base.replace(speed_rpm=float(s), backlash_um=float(b))) for s, b in zip(speeds, backl)]
    shape = kernel_shape_of(models[0], n_terms=4, harmonics=L_HARM, subharmonics=Q_SUB, precision="f64",
                            lyapunov=False)
    run = resolve_for(models[0], st)
    rows = [pack_variant(m, run, shape) for m in models]
    pr = np.ascontiguousarray(np.array([r[0] for r in rows]))
    z0 = np.ascontiguousarray(np.array([r[1] for r in rows]))
    return models, st, shape, pr, z0


def dense_blocks(models, shape, pr, z0):
    """Reduced basis in the scaled variables: x = Phi y, Phi^T M Phi = I (docs/model.md (3.14))."""
    from herringbone.integrate.kernels.rk4 import param_layout

    lay = param_layout(shape)
    V, n, m = len(models), shape.n, shape.m
    r = n - 1
    GP = np.empty((V, m, r))
    KR = np.empty((V, r, r))
    CR = np.empty((V, r, r))
    FR = np.empty((V, r))
    Y0 = np.empty((V, 2 * r))
    for v, mdl in enumerate(models):
        w = mdl.omega_ref
        Phi = mdl.basis
        GP[v] = mdl.G @ Phi
        KR[v] = Phi.T @ (mdl.K_t / w ** 2) @ Phi
        CR[v] = Phi.T @ (mdl.C_t / w) @ Phi
        o, ln = lay["fext"]
        FR[v] = Phi.T @ pr[v, o:o + ln]
        Y0[v, :r] = Phi.T @ (mdl.mass * z0[v, :n])
        Y0[v, r:] = Phi.T @ (mdl.mass * z0[v, n:])
    return GP, KR, CR, FR, Y0


# ------------------------------------------------------------------------------------------ numba peers
def build_numba(shape):
    import numba as nb
    from step_points import build_step_extremes

    from herringbone.integrate.kernels.rk4 import param_layout

    lay = param_layout(shape)
    n, m = shape.n, shape.m
    cols = np.zeros((m, 3), dtype=np.int64)
    nnz = np.zeros(m, dtype=np.int64)
    goff = np.array(shape.g_offsets, dtype=np.int64)
    for i, c in enumerate(shape.g_cols):
        cols[i, :len(c)] = c
        nnz[i] = len(c)
    pairs = np.array(shape.pairs, dtype=np.int64).reshape(-1, 2)
    kind = np.array(shape.kind_of, dtype=np.int64)
    O = {k: v[0] for k, v in lay.items()}
    NT = shape.n_terms
    o_minv, o_fext, o_gval, o_kt, o_ct = O["minv"], O["fext"], O["gval"], O["kt"], O["ct"]
    o_km, o_cm, o_delay, o_ea, o_eb = O["km"], O["cm"], O["delay"], O["wave_ea"], O["wave_eb"]
    o_b, o_h, o_f0, o_dstat = O["b"], O["h"], O["f0"], O["dstat"]
    npairs = pairs.shape[0]
    TWO_PI = 2.0 * math.pi

    @nb.njit(inline="always", fastmath=True)
    def stiff(p, base, kout):
        # TW only (the benchmark's variants): sum of the tooth-pair trapezoids (M1, P15)
        for mi in range(m):
            k = kind[mi]
            ea, eb = p[o_ea + k], p[o_eb + k]
            u = base - p[o_delay + mi]
            w = u - np.floor(u)
            s = 0.0
            for j in range(NT):
                wn = w + j
                s += max(0.0, min(min(wn, eb), min(ea, ea + eb - wn)))
            kout[mi] = p[o_km + mi] * s / (ea * eb)

    @nb.njit(inline="always", fastmath=True)
    def forces_sparse(p, x, xd, kv, b, d, r, F):
        for mi in range(m):
            dd = 0.0
            rr = 0.0
            o = goff[mi]
            for j in range(nnz[mi]):
                g = p[o_gval + o + j]
                dd += g * x[cols[mi, j]]
                rr += g * xd[cols[mi, j]]
            hv = dd - min(max(dd, -b), b)
            d[mi] = dd
            r[mi] = rr
            F[mi] = p[o_cm + mi] * rr + kv[mi] * hv

    @nb.njit(inline="always", fastmath=True)
    def accel_sparse(p, x, xd, F, acc):
        for i in range(n):
            acc[i] = p[o_fext + i]
        for q in range(npairs):
            i, j = pairs[q, 0], pairs[q, 1]
            f = p[o_kt + q] * (x[i] - x[j]) + p[o_ct + q] * (xd[i] - xd[j])
            acc[i] -= f
            acc[j] += f
        for mi in range(m):
            o = goff[mi]
            for j in range(nnz[mi]):
                acc[cols[mi, j]] -= p[o_gval + o + j] * F[mi]
        for i in range(n):
            acc[i] *= p[o_minv + i]

    @nb.njit(inline="always", fastmath=True)
    def fold_dft(v, S, fold, harm):
        for qi in range(Q_SUB):
            qS = (qi + 1) * S
            r0 = S * (qi * (qi + 1) // 2)
            for rr in range(qS):
                ang = -TWO_PI * rr / qS
                zr, zi = math.cos(ang), math.sin(ang)
                pr_, pi_ = zr, zi
                for li in range(L_HARM):
                    for mi in range(m):
                        dev = fold[v, r0 + rr, mi]
                        harm[v, mi, li, qi, 0] += dev * pr_
                        harm[v, mi, li, qi, 1] += dev * pi_
                    pr_, pi_ = pr_ * zr - pi_ * zi, pr_ * zi + pi_ * zr

    step_extremes = build_step_extremes()

    @nb.njit(inline="always", fastmath=True)
    def interior(v, p, d, r, kv, h, b, f0, dprev, rprev, kprev, stats):
        for mi in range(m):
            hi, lo = step_extremes(dprev[mi], rprev[mi], kprev[mi], d[mi], r[mi], kv[mi], h, b, p[o_cm + mi], True,
                                   False)
            stats[v, mi, 0] = max(stats[v, mi, 0], hi / f0)
            stats[v, mi, 1] = min(stats[v, mi, 1], lo / f0)

    @nb.njit(inline="always", fastmath=True)
    def reduce(v, rk, S, d, F, f0, b, dstat, dprev, stats, fold, poinc, r, p, ks, h, rprev, kprev):
        if rk > 0:
            interior(v, p, d, r, ks, h, b, f0, dprev, rprev, kprev, stats)
        for mi in range(m):
            rprev[mi] = r[mi]
            kprev[mi] = ks[mi]
        for mi in range(m):
            kv = F[mi] / f0
            stats[v, mi, 0] = max(stats[v, mi, 0], kv)
            stats[v, mi, 1] = min(stats[v, mi, 1], kv)
            stats[v, mi, 2] += kv
            stats[v, mi, 3] += kv * kv
            stats[v, mi, 5] = max(stats[v, mi, 5], d[mi])
            stats[v, mi, 6] = min(stats[v, mi, 6], d[mi])
            if rk > 0:
                d0, d1 = dprev[mi], d[mi]
                dd = d1 - d0
                if dd == 0.0:
                    bk = 1.0 if d0 < -b else 0.0
                    un = 1.0 if d0 < b else 0.0
                else:
                    tb = min(max((-b - d0) / dd, 0.0), 1.0)
                    tu = min(max((b - d0) / dd, 0.0), 1.0)
                    bk = tb if dd > 0.0 else 1.0 - tb
                    un = tu if dd > 0.0 else 1.0 - tu
                stats[v, mi, 7] += max(un - bk, 0.0)
                stats[v, mi, 8] += bk
            dprev[mi] = d[mi]
        # Folded DFT, as the engine: per q the sums of delta - static per residue of rk mod q S.
        for qi in range(Q_SUB):
            row = S * (qi * (qi + 1) // 2) + rk % ((qi + 1) * S)
            for mi in range(m):
                fold[v, row, mi] += d[mi] - dstat[mi]
        if rk > 0 and rk % S == 0:
            for mi in range(m):
                poinc[v, rk // S - 1, mi, 0] = d[mi]
                poinc[v, rk // S - 1, mi, 1] = r[mi]

    @nb.njit(parallel=True, fastmath=True)
    def run_sparse(pr, z0, S, T, P, stats, harm, poinc, fold):
        V = pr.shape[0]
        for v in nb.prange(V):
            p = pr[v]
            b, h, f0 = p[o_b], p[o_h], p[o_f0]
            dstat = p[o_dstat:o_dstat + m]
            x = z0[v, :n].copy()
            xd = z0[v, n:].copy()
            xs = np.empty(n); xds = np.empty(n); acc = np.empty(n); sx = np.empty(n); sv = np.empty(n)
            k0 = np.empty(m); kh = np.empty(m); k1 = np.empty(m)
            d = np.empty(m); r = np.empty(m); F = np.empty(m); dprev = np.zeros(m)
            rprev = np.zeros(m); kprev = np.zeros(m)
            for mi in range(m):
                stats[v, mi, 0] = -1e300; stats[v, mi, 1] = 1e300; stats[v, mi, 5] = -1e300; stats[v, mi, 6] = 1e300
            for j in range(fold.shape[1]):
                for mi in range(m):
                    fold[v, j, mi] = 0.0
            # As the engine: k at the 2 S + 1 stage times of one mesh period, tabulated once.
            ktab = np.empty((2 * S + 1, m))
            for t in range(2 * S + 1):
                stiff(p, t * 0.5 / S, ktab[t])
            for mi in range(m):
                k0[mi] = ktab[0, mi]
            TS = T * S
            for kk in range(TS + P * S):
                rr_ = kk % S
                for mi in range(m):
                    kh[mi] = ktab[2 * rr_ + 1, mi]
                    k1[mi] = ktab[2 * rr_ + 2, mi]
                for i in range(n):
                    xs[i] = x[i]; xds[i] = xd[i]; sx[i] = 0.0; sv[i] = 0.0
                for stage in range(4):
                    kv = k0 if stage == 0 else (k1 if stage == 3 else kh)
                    forces_sparse(p, xs, xds, kv, b, d, r, F)
                    if stage == 0 and kk >= TS:
                        reduce(v, kk - TS, S, d, F, f0, b, dstat, dprev, stats, fold, poinc, r, p, kv, h, rprev,
                               kprev)
                    accel_sparse(p, xs, xds, F, acc)
                    wgt = 1.0 if (stage == 0 or stage == 3) else 2.0
                    c = h if stage == 2 else 0.5 * h
                    for i in range(n):
                        sx[i] += wgt * xds[i]
                        sv[i] += wgt * acc[i]
                        xs[i] = x[i] + c * xds[i]
                        xds[i] = xd[i] + c * acc[i]
                for i in range(n):
                    x[i] += h / 6.0 * sx[i]
                    xd[i] += h / 6.0 * sv[i]
                for mi in range(m):
                    k0[mi] = k1[mi]
            forces_sparse(p, x, xd, k0, b, d, r, F)
            interior(v, p, d, r, k0, h, b, f0, dprev, rprev, kprev, stats)
            for mi in range(m):
                poinc[v, P - 1, mi, 0] = d[mi]
                poinc[v, P - 1, mi, 1] = r[mi]
            fold_dft(v, S, fold, harm)

    r_dim = n - 1

    @nb.njit(inline="always", fastmath=True)
    def dense_rhs(GP, KR, CR, FR, p, y, yd, kv, b, d, r, F, acc):
        for mi in range(m):
            dd = 0.0
            rr = 0.0
            for j in range(r_dim):
                dd += GP[mi, j] * y[j]
                rr += GP[mi, j] * yd[j]
            hv = dd - min(max(dd, -b), b)
            d[mi] = dd
            r[mi] = rr
            F[mi] = p[o_cm + mi] * rr + kv[mi] * hv
        for i in range(r_dim):
            a = FR[i]
            for j in range(r_dim):
                a -= KR[i, j] * y[j] + CR[i, j] * yd[j]
            for mi in range(m):
                a -= GP[mi, i] * F[mi]
            acc[i] = a

    @nb.njit(parallel=True, fastmath=True)
    def run_dense(pr, GPa, KRa, CRa, FRa, y0, S, T, P, stats, harm, poinc, fold):
        V = pr.shape[0]
        for v in nb.prange(V):
            p = pr[v]
            GP, KR, CR, FR = GPa[v], KRa[v], CRa[v], FRa[v]
            b, h, f0 = p[o_b], p[o_h], p[o_f0]
            dstat = p[o_dstat:o_dstat + m]
            y = y0[v, :r_dim].copy()
            yd = y0[v, r_dim:].copy()
            ys = np.empty(r_dim); yds = np.empty(r_dim); acc = np.empty(r_dim)
            sx = np.empty(r_dim); sv = np.empty(r_dim)
            k0 = np.empty(m); kh = np.empty(m); k1 = np.empty(m)
            d = np.empty(m); r = np.empty(m); F = np.empty(m); dprev = np.zeros(m)
            rprev = np.zeros(m); kprev = np.zeros(m)
            for mi in range(m):
                stats[v, mi, 0] = -1e300; stats[v, mi, 1] = 1e300; stats[v, mi, 5] = -1e300; stats[v, mi, 6] = 1e300
            for j in range(fold.shape[1]):
                for mi in range(m):
                    fold[v, j, mi] = 0.0
            # As the engine: k at the 2 S + 1 stage times of one mesh period, tabulated once.
            ktab = np.empty((2 * S + 1, m))
            for t in range(2 * S + 1):
                stiff(p, t * 0.5 / S, ktab[t])
            for mi in range(m):
                k0[mi] = ktab[0, mi]
            TS = T * S
            for kk in range(TS + P * S):
                rr_ = kk % S
                for mi in range(m):
                    kh[mi] = ktab[2 * rr_ + 1, mi]
                    k1[mi] = ktab[2 * rr_ + 2, mi]
                for i in range(r_dim):
                    ys[i] = y[i]; yds[i] = yd[i]; sx[i] = 0.0; sv[i] = 0.0
                for stage in range(4):
                    kv = k0 if stage == 0 else (k1 if stage == 3 else kh)
                    dense_rhs(GP, KR, CR, FR, p, ys, yds, kv, b, d, r, F, acc)
                    if stage == 0 and kk >= TS:
                        reduce(v, kk - TS, S, d, F, f0, b, dstat, dprev, stats, fold, poinc, r, p, kv, h, rprev,
                               kprev)
                    wgt = 1.0 if (stage == 0 or stage == 3) else 2.0
                    c = h if stage == 2 else 0.5 * h
                    for i in range(r_dim):
                        sx[i] += wgt * yds[i]
                        sv[i] += wgt * acc[i]
                        ys[i] = y[i] + c * yds[i]
                        yds[i] = yd[i] + c * acc[i]
                for i in range(r_dim):
                    y[i] += h / 6.0 * sx[i]
                    yd[i] += h / 6.0 * sv[i]
                for mi in range(m):
                    k0[mi] = k1[mi]
            dense_rhs(GP, KR, CR, FR, p, y, yd, k0, b, d, r, F, acc)
            interior(v, p, d, r, k0, h, b, f0, dprev, rprev, kprev, stats)
            for mi in range(m):
                poinc[v, P - 1, mi, 0] = d[mi]
                poinc[v, P - 1, mi, 1] = r[mi]
            fold_dft(v, S, fold, harm)

    return run_sparse, run_dense


def out_arrays(V, m, P, S):
    """Outputs (fresh) and the folded-sum work array (reused between calls, as the engine's driver
    does with its own: zeroed per variant inside the kernels)."""
    from herringbone.integrate.ensemble import scratch

    return (np.zeros((V, m, 9)), np.zeros((V, m, L_HARM, Q_SUB, 2)), np.zeros((V, P, m, 2)),
            scratch("numba_fold", (V, S * Q_SUB * (Q_SUB + 1) // 2, m)))


# ------------------------------------------------------------------------------------------ numpy peer
def run_numpy(shape, pr, z0, S, T, P):
    from herringbone.integrate.kernels.rk4 import param_layout

    lay = param_layout(shape)
    g = lambda k: pr[:, lay[k][0]:lay[k][0] + lay[k][1]]   # noqa: E731
    n, m = shape.n, shape.m
    V = pr.shape[0]
    cols = np.zeros((m, 3), dtype=np.int64)
    gv = np.zeros((V, m, 3))
    for i, c in enumerate(shape.g_cols):
        cols[i, :len(c)] = c
        gv[:, i, :len(c)] = g("gval")[:, shape.g_offsets[i]:shape.g_offsets[i] + len(c)]
    pairs = np.array(shape.pairs)
    minv, fext, kt, ct, km, cm, delay = g("minv"), g("fext"), g("kt"), g("ct"), g("km"), g("cm"), g("delay")
    kind = np.array(shape.kind_of)
    ea, eb = g("wave_ea")[:, kind], g("wave_eb")[:, kind]
    b, h, f0, dstat = g("b"), g("h")[:, 0:1], g("f0"), g("dstat")
    x, xd = z0[:, :n].copy(), z0[:, n:].copy()
    scat = np.zeros((m * 3, n))
    for i in range(m):
        for j in range(3):
            scat[i * 3 + j, cols[i, j]] = 1.0

    def stiff(base):
        u = base - delay
        w = u - np.floor(u)
        s = np.zeros_like(w)
        for j in range(shape.n_terms):
            wn = w + j
            s += np.maximum(0.0, np.minimum(np.minimum(wn, eb), np.minimum(ea, ea + eb - wn)))
        return km * s / (ea * eb)

    def rhs(x, xd, kv):
        d = np.einsum("vmj,vmj->vm", gv, x[:, cols])
        r = np.einsum("vmj,vmj->vm", gv, xd[:, cols])
        F = cm * r + kv * (d - np.clip(d, -b, b))
        acc = fext.copy()
        f = kt * (x[:, pairs[:, 0]] - x[:, pairs[:, 1]]) + ct * (xd[:, pairs[:, 0]] - xd[:, pairs[:, 1]])
        acc[:, pairs[:, 0]] -= f
        acc[:, pairs[:, 1]] += f
        acc -= (gv * F[:, :, None]).reshape(V, -1) @ scat
        return d, r, F, acc * minv

    def interior(d0, r0, k0_, d1, r1, k1_):
        # The engine's interpolated points of the step (docs/model.md (5.22)), damper everywhere.
        from herringbone.integrate.metrics import interpolated_force_points
        for F_, _D in interpolated_force_points(d0, r0, d1, r1, k0_, k1_, h, b, cm, True):
            stats[:, :, 0] = np.maximum(stats[:, :, 0], F_ / f0)
            stats[:, :, 1] = np.minimum(stats[:, :, 1], F_ / f0)

    stats = np.zeros((V, m, 9))
    stats[:, :, 0] = stats[:, :, 5] = -1e300
    stats[:, :, 1] = stats[:, :, 6] = 1e300
    harm = np.zeros((V, m, L_HARM, Q_SUB), dtype=complex)
    poinc = np.zeros((V, P, m, 2))
    dprev = rprev = kprev = None
    k0 = stiff(0.0)
    TS = T * S
    fold = [np.zeros((V, m, (qi + 1) * S)) for qi in range(Q_SUB)]
    for kk in range(TS + P * S):
        rr_ = kk % S
        kh, k1 = stiff((rr_ + 0.5) / S), stiff((rr_ + 1.0) / S)
        d, r, F, a1 = rhs(x, xd, k0)
        if kk >= TS:
            rk = kk - TS
            kv = F / f0
            stats[:, :, 0] = np.maximum(stats[:, :, 0], kv)
            stats[:, :, 1] = np.minimum(stats[:, :, 1], kv)
            stats[:, :, 2] += kv
            stats[:, :, 3] += kv * kv
            stats[:, :, 5] = np.maximum(stats[:, :, 5], d)
            stats[:, :, 6] = np.minimum(stats[:, :, 6], d)
            if dprev is not None:
                from herringbone.integrate.metrics import interval_fractions
                sp, bk = interval_fractions(dprev, d, b)   # b per variant broadcasts as (V, 1)
                stats[:, :, 7] += sp
                stats[:, :, 8] += bk
                interior(dprev, rprev, kprev, d, r, k0)
            dprev, rprev, kprev = d, r, k0
            dev = d - dstat       # folded DFT, as the engine: sums per residue of rk mod q S
            for qi in range(Q_SUB):
                fold[qi][:, :, rk % ((qi + 1) * S)] += dev
            if rk > 0 and rk % S == 0:
                poinc[:, rk // S - 1, :, 0], poinc[:, rk // S - 1, :, 1] = d, r
        x2, xd2 = x + 0.5 * h * xd, xd + 0.5 * h * a1
        _, _, _, a2 = rhs(x2, xd2, kh)
        x3, xd3 = x + 0.5 * h * xd2, xd + 0.5 * h * a2
        _, _, _, a3 = rhs(x3, xd3, kh)
        x4, xd4 = x + h * xd3, xd + h * a3
        _, _, _, a4 = rhs(x4, xd4, k1)
        x = x + h / 6.0 * (xd + 2 * xd2 + 2 * xd3 + xd4)
        xd = xd + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        k0 = k1
    d, r, _F, _a = rhs(x, xd, k0)
    interior(dprev, rprev, kprev, d, r, k0)
    for qi in range(Q_SUB):
        rr = np.arange((qi + 1) * S)
        ph = np.exp(-2j * np.pi * np.outer(np.arange(1, L_HARM + 1), rr) / ((qi + 1) * S))   # (L, q S)
        harm[:, :, :, qi] = fold[qi] @ ph.T
    return stats


# ------------------------------------------------------------------------------------------ JAX peer
def build_jax(shape, S: int, T: int, P: int):
    """The sparse formulation as a JAX user writes it: float64 (jax_enable_x64), one variant's
    integration written for a single variant, ``vmap`` over the variants, ``lax.fori_loop`` over the
    steps (the transient without reductions, the record window with them), ``jit`` around it all. The
    same stiffness table of one mesh period, the same reductions (Kv and deflection statistics, contact
    fractions, folded Fourier sums with their DFT after the loop, Poincare points). Returns the jitted
    function (pr, z0) -> (stats, harm, poinc), or None when jax is not installed."""
    try:
        import jax
    except ImportError:
        return None
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    from jax import lax

    from herringbone.integrate.kernels.rk4 import param_layout

    lay = param_layout(shape)
    n, m = shape.n, shape.m
    O = {k: v[0] for k, v in lay.items()}
    cols = np.zeros((m, 3), dtype=np.int64)
    gidx = np.zeros((m, 3), dtype=np.int64)
    mask = np.zeros((m, 3))
    for i, c in enumerate(shape.g_cols):
        cols[i, :len(c)] = c
        gidx[i, :len(c)] = O["gval"] + shape.g_offsets[i] + np.arange(len(c))
        mask[i, :len(c)] = 1.0
    pairs = np.array(shape.pairs, dtype=np.int64).reshape(-1, 2)
    kind = np.array(shape.kind_of, dtype=np.int64)
    NT = shape.n_terms
    rows_q = [S * (qi * (qi + 1) // 2) for qi in range(Q_SUB)]
    n_fold = S * Q_SUB * (Q_SUB + 1) // 2
    # The DFT of the folded sums: phasor matrices of each q (L x q S), as the numpy peer.
    phasors = [np.exp(-2j * np.pi * np.outer(np.arange(1, L_HARM + 1), np.arange((qi + 1) * S)) / ((qi + 1) * S))
               for qi in range(Q_SUB)]

    def seg(p, name):
        o, ln = lay[name]
        return p[o:o + ln]

    def one(p, z0):
        gv = p[gidx] * mask
        minv, fext, km, cm, delay = seg(p, "minv"), seg(p, "fext"), seg(p, "km"), seg(p, "cm"), seg(p, "delay")
        kt, ct = seg(p, "kt"), seg(p, "ct")
        ea, eb = seg(p, "wave_ea")[kind], seg(p, "wave_eb")[kind]
        b, h, f0 = p[O["b"]], p[O["h"]], p[O["f0"]]
        dstat = seg(p, "dstat")

        def stiff(base):
            u = base - delay
            w = u - jnp.floor(u)
            s = jnp.zeros(m)
            for j in range(NT):
                wn = w + j
                s = s + jnp.maximum(0.0, jnp.minimum(jnp.minimum(wn, eb), jnp.minimum(ea, ea + eb - wn)))
            return km * s / (ea * eb)

        ktab = jax.vmap(stiff)(jnp.arange(2 * S + 1) * (0.5 / S))

        def forces(x, xd, kv):
            d = jnp.sum(gv * x[cols], axis=1)
            r = jnp.sum(gv * xd[cols], axis=1)
            return d, r, cm * r + kv * (d - jnp.clip(d, -b, b))

        def accel(x, xd, F):
            acc = fext
            if len(pairs):
                f = kt * (x[pairs[:, 0]] - x[pairs[:, 1]]) + ct * (xd[pairs[:, 0]] - xd[pairs[:, 1]])
                acc = acc.at[pairs[:, 0]].add(-f).at[pairs[:, 1]].add(f)
            acc = acc.at[cols.ravel()].add(-(gv * F[:, None]).ravel())
            return acc * minv

        def step(kk, x, xd, k0):
            r_ = kk % S
            kh, k1 = ktab[2 * r_ + 1], ktab[2 * r_ + 2]
            d, r, F = forces(x, xd, k0)
            a1 = accel(x, xd, F)
            x2, xd2 = x + 0.5 * h * xd, xd + 0.5 * h * a1
            a2 = accel(x2, xd2, forces(x2, xd2, kh)[2])
            x3, xd3 = x + 0.5 * h * xd2, xd + 0.5 * h * a2
            a3 = accel(x3, xd3, forces(x3, xd3, kh)[2])
            x4, xd4 = x + h * xd3, xd + h * a3
            a4 = accel(x4, xd4, forces(x4, xd4, k1)[2])
            x = x + h / 6.0 * (xd + 2.0 * xd2 + 2.0 * xd3 + xd4)
            xd = xd + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            return x, xd, k1, d, r, F

        def transient(kk, c):
            x, xd, k0 = c
            return step(kk, x, xd, k0)[:3]

        x, xd, k0 = lax.fori_loop(0, T * S, transient, (z0[:n], z0[n:], ktab[0]))

        def points(d0, r0, q0, d1, r1, q1):
            # The engine's interpolated points of the step (docs/model.md (5.22)), the same operations.
            a1 = h * r0
            a2 = 3.0 * (d1 - d0) - h * (2.0 * r0 + r1)
            a3 = 2.0 * (d0 - d1) + h * (r0 + r1)
            kmean = 0.5 * (q0 + q1)
            ch = cm / h
            A = 3.0 * kmean * a3
            B = 2.0 * kmean * a2 + 6.0 * ch * a3
            C = kmean * a1 + 2.0 * ch * a2
            qq = -0.5 * (B + jnp.where(B >= 0.0, 1.0, -1.0) * jnp.sqrt(jnp.maximum(B * B - 4.0 * A * C, 0.0)))
            out = []
            for th in (jnp.where(A != 0.0, qq / jnp.where(A != 0.0, A, 1.0), 0.0),
                       jnp.where(qq != 0.0, C / jnp.where(qq != 0.0, qq, 1.0), 0.0),
                       jnp.where(a3 != 0.0, -a2 / jnp.where(a3 != 0.0, 3.0 * a3, 1.0), 0.0)):
                th = jnp.clip(th, 0.0, 1.0)
                D = d0 + th * (a1 + th * (a2 + th * a3))
                Dt = (a1 + th * (2.0 * a2 + 3.0 * th * a3)) / h
                out.append((cm * Dt + (q0 + (q1 - q0) * th) * (D - jnp.clip(D, -b, b))) / f0)
            f_start = (cm * r0 + q0 * (d0 - jnp.clip(d0, -b, b))) / f0
            for level in (b, -b):            # the contact side's force where delta crosses +-b
                cross = (d0 - level) * (d1 - level) < 0.0
                th = jnp.where(cross, (level - d0) / jnp.where(d1 != d0, d1 - d0, 1.0), 0.0)
                gs = a1 + th * (2.0 * a2 + 3.0 * th * a3)
                g = d0 + th * (a1 + th * (a2 + th * a3)) - level
                th = jnp.clip(jnp.where(cross & (gs != 0.0), th - g / jnp.where(gs != 0.0, gs, 1.0), th), 0.0, 1.0)
                out.append(jnp.where(cross, cm * (a1 + th * (2.0 * a2 + 3.0 * th * a3)) / h / f0, f_start))
            hi, lo = out[0], out[0]
            for o in out[1:]:
                hi, lo = jnp.maximum(hi, o), jnp.minimum(lo, o)
            return hi, lo

        def record(rk, c):
            x, xd, k0, stats, fold, poinc, dprev, rprev, kprev = c
            x1, xd1, k1, d, r, F = step(T * S + rk, x, xd, k0)
            pmax, pmin = points(dprev, rprev, kprev, d, r, k0)
            kv = F / f0
            dd = d - dprev
            flat = dd == 0.0
            safe = jnp.where(flat, 1.0, dd)
            tb = jnp.clip((-b - dprev) / safe, 0.0, 1.0)
            tu = jnp.clip((b - dprev) / safe, 0.0, 1.0)
            bk = jnp.where(flat, (dprev < -b) * 1.0, jnp.where(dd > 0.0, tb, 1.0 - tb))
            un = jnp.where(flat, (dprev < b) * 1.0, jnp.where(dd > 0.0, tu, 1.0 - tu))
            first = rk == 0
            kv_hi = jnp.where(first, kv, jnp.maximum(kv, pmax))
            kv_lo = jnp.where(first, kv, jnp.minimum(kv, pmin))
            stats = jnp.stack([jnp.maximum(stats[:, 0], kv_hi), jnp.minimum(stats[:, 1], kv_lo), stats[:, 2] + kv,
                               stats[:, 3] + kv * kv, stats[:, 4], jnp.maximum(stats[:, 5], d),
                               jnp.minimum(stats[:, 6], d),
                               stats[:, 7] + jnp.where(first, 0.0, jnp.maximum(un - bk, 0.0)),
                               stats[:, 8] + jnp.where(first, 0.0, bk)], axis=1)
            dev = d - dstat
            for qi in range(Q_SUB):
                fold = fold.at[rows_q[qi] + rk % ((qi + 1) * S)].add(dev)
            at = jnp.maximum(rk // S - 1, 0)
            put = (rk > 0) & (rk % S == 0)
            poinc = poinc.at[at].set(jnp.where(put, jnp.stack([d, r], axis=1), poinc[at]))
            return x1, xd1, k1, stats, fold, poinc, d, r, k0

        big = 1e300
        stats0 = jnp.zeros((m, 9)).at[:, 0].set(-big).at[:, 1].set(big).at[:, 5].set(-big).at[:, 6].set(big)
        carry = (x, xd, k0, stats0, jnp.zeros((n_fold, m)), jnp.zeros((P, m, 2)), jnp.zeros(m), jnp.zeros(m),
                 jnp.zeros(m))
        x, xd, k0, stats, fold, poinc, dprev, rprev, kprev = lax.fori_loop(0, P * S, record, carry)
        d, r, _ = forces(x, xd, k0)
        pmax, pmin = points(dprev, rprev, kprev, d, r, k0)
        stats = stats.at[:, 0].max(pmax).at[:, 1].min(pmin)
        poinc = poinc.at[P - 1].set(jnp.stack([d, r], axis=1))
        harm = jnp.stack([jnp.asarray(phasors[qi]) @ fold[rows_q[qi]:rows_q[qi] + (qi + 1) * S]
                          for qi in range(Q_SUB)], axis=-1)          # (L, m, Q)
        return stats, harm, poinc

    run = jax.jit(jax.vmap(one))

    def call(pr, z0):
        out = run(jnp.asarray(pr), jnp.asarray(z0))
        jax.block_until_ready(out)
        return [np.asarray(a) for a in out]

    return call


def jax_version() -> str | None:
    try:
        import jax
    except ImportError:
        return None
    return jax.__version__


# ------------------------------------------------------------------------------------------ FMA peak
FMA_PROBE = r"""
import re, time, numpy as np, numba as nb
# fastmath={'contract'} only: with fastmath=True (reassociation allowed) LLVM folds two iterations of
# a = a m + c into one FMA, a = a m^2 + c (1 + m), so each FMA issued was counted as two and the
# "peak" came out twice the machine's (52 instead of ~27 GFLOP/s on these 2 cores).
@nb.njit(parallel=True, fastmath={"contract"})
def chains(n_iter, out):
    for t in nb.prange(out.shape[0]):
        a0 = 1.0 + t * 1e-9; a1 = a0 + 1e-9; a2 = a0 + 2e-9; a3 = a0 + 3e-9; a4 = a0 + 4e-9
        a5 = a0 + 5e-9; a6 = a0 + 6e-9; a7 = a0 + 7e-9; a8 = a0 + 8e-9; a9 = a0 + 9e-9
        m = 0.9999999; c = 1e-7
        for i in range(n_iter):
            a0 = a0 * m + c; a1 = a1 * m + c; a2 = a2 * m + c; a3 = a3 * m + c; a4 = a4 * m + c
            a5 = a5 * m + c; a6 = a6 * m + c; a7 = a7 * m + c; a8 = a8 * m + c; a9 = a9 * m + c
        out[t] = a0 + a1 + a2 + a3 + a4 + a5 + a6 + a7 + a8 + a9
out = np.zeros(64)
chains(10, out)
n_iter = 2_000_000
best = 1e9
import os
for _ in range(10):
    t = time.perf_counter(); chains(n_iter, out); best = min(best, time.perf_counter() - t)
asm = "\n".join(chains.inspect_asm().values())
n_sd, n_pd = len(re.findall(r"vfmadd\w*sd", asm)), len(re.findall(r"vfmadd\w*pd", asm))
assert n_sd >= 10 and n_pd == 0, (n_sd, n_pd)     # scalar FMAs, none packed
print(2.0 * 10 * n_iter * out.shape[0] / best)
"""


def fma_peak_flops() -> float:
    """Scalar f64 FMA rate of this machine on all cores: 10 independent FMA chains per thread (enough
    to cover the FMA latency on two ports), vectorisers off so the chains stay scalar, FMA contraction
    without reassociation so every counted FMA is one instruction. Cross-checked with a C program
    (gcc -O2 -mfma -fno-tree-vectorize, 10 chains, vfmadd132sd in the loop): 13.5 GFLOP/s per core."""
    env = dict(os.environ, NUMBA_SLP_VECTORIZE="0", NUMBA_LOOP_VECTORIZE="0")
    out = subprocess.run([sys.executable, "-c", FMA_PROBE], capture_output=True, text=True, env=env, check=True)
    return float(out.stdout.strip().splitlines()[-1])


PACKED_FMA_C = r"""
#include <immintrin.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#ifndef WIDE
#define WIDE 0
#endif
#if WIDE
typedef __m512d vec;
#define SET1 _mm512_set1_pd
#define FMA _mm512_fmadd_pd
#define LANES 8
#else
typedef __m256d vec;
#define SET1 _mm256_set1_pd
#define FMA _mm256_fmadd_pd
#define LANES 4
#endif
static long N_ITER = 20000000;
volatile double sink[64];   /* read by nothing, but volatile: the chains are not dead code */
static void *work(void *arg) {
    long t = (long)arg;
    vec m = SET1(0.9999999), c = SET1(1e-7);
    vec a0 = SET1(1.0 + t), a1 = SET1(1.1), a2 = SET1(1.2), a3 = SET1(1.3), a4 = SET1(1.4),
        a5 = SET1(1.5), a6 = SET1(1.6), a7 = SET1(1.7), a8 = SET1(1.8), a9 = SET1(1.9);
    for (long i = 0; i < N_ITER; i++) {
        a0 = FMA(a0, m, c); a1 = FMA(a1, m, c); a2 = FMA(a2, m, c); a3 = FMA(a3, m, c); a4 = FMA(a4, m, c);
        a5 = FMA(a5, m, c); a6 = FMA(a6, m, c); a7 = FMA(a7, m, c); a8 = FMA(a8, m, c); a9 = FMA(a9, m, c);
    }
    double out[LANES];
    vec s = a0 + a1 + a2 + a3 + a4 + a5 + a6 + a7 + a8 + a9;
    memcpy(out, &s, sizeof(out));
    sink[t] = out[0];
    return 0;
}
int main(int argc, char **argv) {
    int nt = atoi(argv[1]);
    pthread_t th[64];
    double best = 1e99;
    for (int r = 0; r < 5; r++) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (long t = 0; t < nt; t++) pthread_create(&th[t], 0, work, (void *)t);
        for (int t = 0; t < nt; t++) pthread_join(th[t], 0);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double dt = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
        if (dt < best) best = dt;
    }
    printf("%.6e\n", 2.0 * 10 * LANES * (double)N_ITER * nt / best);
    return 0;
}
"""


def cpu_flags() -> set[str]:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def packed_fma_peak_flops() -> tuple[float, int] | None:
    """Packed f64 FMA rate on all cores: the same 10 independent chains per thread as the scalar probe,
    each a full vector register (AVX-512: 8 lanes; else AVX2: 4 lanes), written with intrinsics and
    compiled with the system C compiler. (rate, lanes), or None without a compiler or FMA."""
    import shutil

    cc = shutil.which("cc") or shutil.which("gcc")
    flags = cpu_flags()
    if not cc or "fma" not in flags:
        return None
    wide = "avx512f" in flags
    with tempfile.TemporaryDirectory() as tmp:
        src, exe = Path(tmp) / "fma.c", Path(tmp) / "fma"
        src.write_text("#include <string.h>\n" + PACKED_FMA_C)
        arch = ["-mavx512f", "-DWIDE=1"] if wide else ["-mavx2"]
        build = subprocess.run([cc, "-O2", "-mfma", *arch, "-pthread", str(src), "-o", str(exe)],
                               capture_output=True, text=True)
        if build.returncode != 0:
            return None
        out = subprocess.run([str(exe), str(os.cpu_count() or 1)], capture_output=True, text=True, check=True)
    return float(out.stdout.strip()), (8 if wide else 4)


# ------------------------------------------------------------------------------------------ FLOP counts
def stiff_flops(shape, S, T, P) -> float:
    """The stiffness table: 2 S + 1 evaluations per variant (one mesh period), amortised per step."""
    return (2 * S + 1) / ((T + P) * S) * shape.m * (4 * shape.n_terms + 5)


def flops_sparse(shape, S, T, P) -> float:
    """Arithmetic FLOPs (add, sub, mul; FMA = 2) of one RK4 step of the sparse physical formulation."""
    nnz = sum(len(c) for c in shape.g_cols)
    n, m = shape.n, shape.m
    rhs = 6 * nnz + 4 * m + 7 * len(shape.pairs) + n          # delta, rate, G^T F; h, F; twist; M^-1
    stages = 4 * rhs + 4 * 8 * n + 4 * n                       # + stage states and weighted sums, update
    return stages + stiff_flops(shape, S, T, P) + reduction_flops(m, S, T, P)


def flops_translational(shape, S, T, P) -> float:
    """Arithmetic FLOPs of one RK4 step of the translational kernel (docs/model.md section 8), counted
    as :func:`flops_sparse`: per nonzero of G and G_coast 6 (deflection, rate, force back), per half-mesh
    10 (offset, both flanks' law, their sum), per K_t/C_t entry 4 on the diagonal and 8 off it, M^-1;
    per record sample besides the rotational reductions the second flank's contact shares, the planet
    sums, every support's force and the bearing resultants, the sun orbit and the axial extremes."""
    nnz = sum(len(c) for c in shape.g_cols) + sum(len(c) for c in shape.gc_cols)
    n, m = shape.n, shape.m
    diag = sum(1 for i, j in shape.k_entries if i == j)
    off = len(shape.k_entries) - diag
    rhs = 6 * nnz + 10 * m + 4 * diag + 8 * off + n
    stages = 4 * rhs + 4 * 8 * n + 4 * n
    sup_nnz = sum(len(c) for c in shape.sup_cols)
    extra = (m * 14 + sum(len(g) for g in shape.groups) + len(shape.groups) + 4 * sup_nnz + 3 * len(shape.sup_cols)
             + 3 * len(shape.bearing_pairs) + (3 if shape.orbit else 0))
    return stages + stiff_flops(shape, S, T, P) + reduction_flops(m, S, T, P) + P / (T + P) * extra

def flops_dense(shape, S, T, P) -> float:
    r, m = shape.n - 1, shape.m
    rhs = 4 * m * r + 4 * m + 4 * r * r + 2 * m * r + r        # G Phi y, y'; F; K, C; (G Phi)^T F
    stages = 4 * rhs + 4 * 8 * r + 4 * r
    return stages + stiff_flops(shape, S, T, P) + reduction_flops(m, S, T, P)


# The interpolated points of one step and mesh (docs/model.md (5.22)): the cubic's and the quadratic's
# coefficients 23, the three stationary points 10 (a square root and three divisions counted one each),
# per point the clamp, the cubic, its slope, the stiffness and the force 21, per crossing of +-b the
# chord, one Newton step and the slope 22, and the ten extreme updates.
POINT_FLOPS = 23 + 10 + 3 * 21 + 2 * 22 + 10
# The engine's test of whether a step's points can move an extreme (mechanics.points_may_move): the cubic's
# coefficients 11, the deflection and rate bounds 9, the dead zone at both ends 2, the four corner
# products and the scaling 6, the damper and the margins 14, the three extremes in force units 6, the
# three comparisons 12. The engine runs POINT_FLOPS only where the test says so (the kernel counts it).
POINT_TEST_FLOPS = 11 + 9 + 2 + 6 + 14 + 6 + 12


def point_share(out: dict, V: int, m: int, S: int, P: int) -> float:
    """Of the record steps with interpolated points (all but each window's first sample, per variant
    and mesh), the share whose points the engine evaluated (raw kernel outputs, STAT_POINT_STEPS)."""
    from herringbone.integrate.kernels.rk4 import STAT_POINT_STEPS

    return float(out["stats"][:V, :, STAT_POINT_STEPS].sum()) / max(V * m * (P * S - 1), 1)


def engine_point_flops(m: int, S: int, T: int, P: int, share: float) -> float:
    """FLOPs per step the engine does not execute of :func:`reduction_flops`' points (negative: the
    test costs more than it saves), amortised over T + P periods."""
    return P / (T + P) * m * (POINT_FLOPS * (1.0 - share) - POINT_TEST_FLOPS)


def reduction_flops(m, S, T, P) -> float:
    """Record-window reductions per step, amortised over T + P periods: per sample the Kv and deflection
    statistics with the interpolated points of its step, the contact fractions and Q folded sums per
    mesh; once per variant the DFT of the
    folded sums (S Q (Q + 1) / 2 residues x L harmonics x m complex products, and the phasor powers)."""
    per_sample = m * (8 + 12) + m * Q_SUB * 2 + m * POINT_FLOPS
    dft = S * Q_SUB * (Q_SUB + 1) // 2 * L_HARM * (4 * m + 6)
    return P / (T + P) * per_sample + dft / ((T + P) * S)


# ------------------------------------------------------------------------------------------ end to end
E2E_VARIANTS, E2E_STEPS, E2E_TRANSIENT, E2E_RECORD = 1024, 128, 50, 16     # the record rounds up to 24


def e2e_tables(V: int):
    """Two variant tables of the paper's set for ``herringbone.simulate``: a grid (32 speeds x V/32
    backlash values, one structure) and a design where every variant has its own sun, planet and
    carrier inertias and helix angle (no two share a structure)."""
    import pandas as pd

    from herringbone.parameters.loading import load_gearset

    base = load_gearset("paper2016").to_dict()
    n_s = 32
    speeds = np.repeat(np.linspace(4000.0, 12000.0, n_s), -(-V // n_s))[:V]
    backl = np.tile(np.linspace(0.0, 20.0, -(-V // n_s)), n_s)[:V]
    grid = pd.DataFrame([dict(base, speed_rpm=float(s), backlash_um=float(b)) for s, b in zip(speeds, backl)])
    rng = np.random.default_rng(7)
    f = rng.uniform(0.8, 1.25, (V, 3))
    distinct = pd.DataFrame([dict(base, speed_rpm=float(s), backlash_um=float(b), helix_angle_deg=float(hx),
                                  inertia_sun_kgm2=base["inertia_sun_kgm2"] * a,
                                  inertia_planet_kgm2=base["inertia_planet_kgm2"] * c,
                                  inertia_carrier_kgm2=base["inertia_carrier_kgm2"] * d)
                             for s, b, hx, (a, c, d) in zip(speeds, backl, rng.uniform(14.0, 20.0, V), f)])
    return {"grid (speed x backlash)": grid, "every variant its own inertias and helix angle": distinct}


def e2e_rows(V: int, S: int, T: int, P: int, run_sparse, repeats: int = 2) -> tuple[list, float]:
    """herringbone.simulate end to end on both tables beside the kernel alone (the engine's own
    timing of its kernel call inside the same simulate call) and beside numba-sparse's kernel on the
    same variants and steps. Returns the rows and e2e_vs_numba (grid)."""
    import herringbone
    from herringbone.integrate.ensemble import kernel_shape_of, pack_variant
    from herringbone.integrate.simulate import _variants
    from herringbone.model.assembly import assemble
    from herringbone.parameters.run_settings import RunSettings

    solver = {"settings": {"steps_per_period": S, "transient_periods": T, "record_periods": P}}
    out, e2e_vs_numba = [], float("nan")
    for name, table in e2e_tables(V).items():
        herringbone.simulate(table.iloc[:8], solver)                  # compile / load the kernel
        best = None
        for _ in range(repeats):
            t0 = time.perf_counter()
            df = herringbone.simulate(table, solver)
            wall = time.perf_counter() - t0
            if best is None or wall < best[0]:
                best = (wall, dict(df.attrs["timings_s"]), df)
        wall, tim, df = best
        rec = int(df["record_periods"].iloc[0])
        steps = int((df["transient_periods"] + df["record_periods"]).mul(df["steps_per_period"]).sum())
        # numba-sparse, kernel alone, on the same variants (packed once, outside its timing)
        gsets = _variants(table, {})[0]
        models = [assemble(g) for g in gsets]
        shape = kernel_shape_of(models[0], n_terms=4, harmonics=L_HARM, subharmonics=Q_SUB, precision="f64",
                                lyapunov=False)
        from herringbone.integrate.ensemble import resolve_for

        st = RunSettings(steps_per_period=S, transient_periods=T, record_periods=P)
        rows = [pack_variant(mdl, resolve_for(mdl, st), shape) for mdl in models]
        pr = np.ascontiguousarray(np.array([r[0] for r in rows]))
        z0 = np.ascontiguousarray(np.array([r[1] for r in rows]))
        nb_wall, _, _ = timed(lambda: run_sparse(pr, z0, S, T, rec, *out_arrays(V, shape.m, rec, S)), 1)
        n_struct = len({(g.helix_angle_deg, g.inertia_sun_kgm2, g.inertia_planet_kgm2, g.inertia_carrier_kgm2)
                        for g in gsets})
        outside = wall - tim["kernel"]
        ratio = nb_wall / wall
        if e2e_vs_numba != e2e_vs_numba:
            e2e_vs_numba = ratio
        out.append((name, V, n_struct, wall, tim["kernel"], outside, outside / wall, steps / wall, nb_wall, ratio))
    return out, e2e_vs_numba


def print_e2e(rows, S, T, P) -> None:
    print(f"\nEnd to end: herringbone.simulate on a table (S={S}, T={T}, P={P} rounded up to a multiple of "
          f"lcm(1..{Q_SUB})), best of two calls; kernel = the engine's kernel call inside it; numba = "
          f"numba-sparse's kernel alone on the same variants")
    print("| design | variants | distinct structures | simulate s | kernel s | outside kernel s | outside % "
          "| variant-steps/s (end to end) | numba-sparse kernel s | end to end / numba kernel |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for (name, V, ns, wall, k, o, frac, rate, nbw, ratio) in rows:
        print(f"| {name} | {V} | {ns} | {wall:.3f} | {k:.3f} | {o:.3f} | {frac:.0%} | {rate:.3g} | {nbw:.3f} "
              f"| {ratio:.2f} |")


# ------------------------------------------------------------------------------------------ driver
def taichi_first_call(cache_dir) -> float:
    """Seconds of the first kernel call (compile or cache load + a tiny run) in a fresh process."""
    env = dict(os.environ)
    if cache_dir:
        env["TI_OFFLINE_CACHE_FILE_PATH"] = cache_dir
    out = subprocess.run([sys.executable, "-c", PROBE % str(ROOT)], capture_output=True, text=True, env=env,
                         check=True)
    return float(out.stdout.strip().splitlines()[-1])


PROBE = ("import time,sys; sys.path.insert(0, %r)\n"
         "from herringbone.parameters.loading import load_gearset; "
         "from herringbone.parameters.run_settings import RunSettings\n"
         "from herringbone.integrate.ensemble import run_batch\n"
         "gs = load_gearset('paper2016'); "
         "st = RunSettings(transient_periods=0, record_periods=12, steps_per_period=8)\n"
         "r = run_batch([gs], st); print(r.timings['kernel'])\n")


def taichi_compile_times() -> tuple[float, float]:
    """(cold, cached) seconds of the first kernel call in a fresh process with an empty / warm cache."""
    with tempfile.TemporaryDirectory() as tmp:
        return taichi_first_call(tmp), taichi_first_call(tmp)


def timed(fn, repeats: int = 2):
    """(best wall s, CPU s of that repeat summed over the process's threads, its result).

    Rates use the best wall time; CPU time shows how many cores were busy (CPU s / wall s)."""
    best = (1e99, 1e99, None)
    for _ in range(repeats):
        c0, t0 = os.times(), time.perf_counter()
        out = fn()
        wall, c1 = time.perf_counter() - t0, os.times()
        cpu = (c1.user - c0.user) + (c1.system - c0.system)
        if wall < best[0]:
            best = (wall, cpu, out)
    return best


def rel_agreement(kv_a, kv_b) -> float:
    return float(np.max(np.abs(kv_a - kv_b) / np.abs(kv_b)))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one variant count, short runs (< 2 minutes)")
    ap.add_argument("--variants", type=int, nargs="*", default=None)
    ap.add_argument("--steps", type=int, default=64, help="RK4 steps per mesh period")
    ap.add_argument("--transient", type=int, default=None)
    ap.add_argument("--record", type=int, default=12)
    ap.add_argument("--e2e-variants", type=int, default=E2E_VARIANTS,
                    help="variants of the end-to-end comparison (0: skip it)")
    args = ap.parse_args(argv)
    S, P = args.steps, args.record
    T = args.transient if args.transient is not None else 20
    counts = args.variants or ([256] if args.quick else [64, 256, 1024, 4096, 16384])
    numpy_max = 256 if args.quick else 4096
    jax_max = 256 if args.quick else 4096
    T_scipy = 2            # scipy runs a short transient; its rate is per equivalent RK4 step
    ncores = os.cpu_count() or 1

    from herringbone.integrate.ensemble import ensure_taichi, integrate_rows, run_batch, worker_slots
    from herringbone.integrate.kernels.rk4 import LANES, N_PINT, get_kernel, shape_lanes
    from herringbone.parameters.run_settings import RunSettings

    ensure_taichi()
    steps = (T + P) * S
    rows = []
    load0 = os.getloadavg()[0]
    print(f"# machine: nproc={ncores}, {cpu_model()}; S={S} steps/period, T={T}, P={P}, "
          f"L={L_HARM}, Q={Q_SUB}; load average at start {load0:.1f}", flush=True)
    print(f"# CPU flags (vector): {' '.join(sorted(f for f in cpu_flags() if f.startswith(('avx', 'fma', 'sse4'))))}"
          f"; f64 lanes per pack: {LANES}", flush=True)
    peak = fma_peak_flops()
    print(f"# scalar f64 FMA peak (all cores, best of 10): {peak / 1e9:.2f} GFLOP/s", flush=True)
    packed = packed_fma_peak_flops()
    if packed:
        print(f"# packed f64 FMA peak ({packed[1]} lanes, all cores, best of 5): {packed[0] / 1e9:.2f} GFLOP/s",
              flush=True)
    else:
        print("# packed f64 FMA probe skipped (no C compiler or no FMA)")
    jax_ok = jax_version()
    print(f"# jax {jax_ok}" if jax_ok else "# jax not installed: the JAX column is skipped "
          "(pip install 'herringbone[bench]')", flush=True)
    if args.quick:
        cold = float("nan")
        cached = taichi_first_call(None)
        print(f"# taichi first call with the offline cache warm: {cached:.1f} s (cold: run without --quick)")
    else:
        cold, cached = taichi_compile_times()
        print(f"# taichi compile (first call, fresh process): cold {cold:.1f} s, cached {cached:.1f} s", flush=True)

    models, st, shape, pr, z0 = make_variants(8, S, T, P)
    t0 = time.perf_counter()
    run_sparse, run_dense = build_numba(shape)
    run_sparse(pr, z0, S, 1, P, *out_arrays(8, shape.m, P, S))
    t_nb_sparse = time.perf_counter() - t0
    GP, KR, CR, FR, Y0 = dense_blocks(models, shape, pr, z0)
    t0 = time.perf_counter()
    run_dense(pr, GP, KR, CR, FR, Y0, S, 1, P, *out_arrays(8, shape.m, P, S))
    t_nb_dense = time.perf_counter() - t0
    fl_sparse, fl_dense = flops_sparse(shape, S, T, P), flops_dense(shape, S, T, P)
    print(f"# FLOPs per RK4 step: sparse physical {fl_sparse:.0f}, dense reduced {fl_dense:.0f} (the stiffness "
          f"table {stiff_flops(shape, S, T, P):.0f} of them, filled per variant by the peers, per slot by the "
          f"engine here)", flush=True)

    from translational_peer import build_numba_translational, make_translational_variants, translational_out_arrays

    models_tr, shape_tr, pr_tr, z0_tr = make_translational_variants(8, S, T, P, L_HARM, Q_SUB)
    t0 = time.perf_counter()
    run_tr = build_numba_translational(shape_tr, L_HARM, Q_SUB)
    run_tr(pr_tr, z0_tr, S, 1, P, *translational_out_arrays(shape_tr, 8, P, S, L_HARM, Q_SUB))
    t_nb_tr = time.perf_counter() - t0
    fl_tr = flops_translational(shape_tr, S, T, P)
    print(f"# translational model (paper2016, model: translational): {shape_tr.n} coordinates, {shape_tr.m} "
          f"half-meshes, {len(shape_tr.k_entries)} K_t/C_t entries, {len(shape_tr.sup_cols)} supports; "
          f"FLOPs per RK4 step {fl_tr:.0f}; f64 lanes per pack {shape_lanes(shape_tr)}", flush=True)

    ratio, fma_fraction, fma_fraction_tr = {}, float("nan"), float("nan")
    for V in counts:
        models, st, shape, pr, z0 = make_variants(V, S, T, P)
        kernel = get_kernel(shape)
        pint = np.zeros((V, N_PINT), dtype=np.int32)
        pint[:, 0], pint[:, 1], pint[:, 2], pint[:, 3], pint[:, 4] = S, T, P, -1, 1

        def taichi_run():
            # The engine's own driver call: packs the variants into lanes, runs the kernel, returns
            # fresh output arrays (as the numba peers' out_arrays).
            return integrate_rows(kernel, shape, pr, pint, z0, record_periods=P)

        # The worker slots' work rows (a few hundred kB) are kept by the driver between calls, as the
        # numba peers' folded sums are; the best of two repeats leaves their first touch out.
        out_arrays(V, shape.m, P, S)[3].fill(0.0)
        reps = 5 if V <= 256 else (2 if V <= 4096 else 1)     # short calls: more repeats against the noise
        wall, cpu, o = timed(taichi_run, reps)
        kv_ti = o["stats"][:, :, 0]
        rate_ti = V * steps / wall
        # The engine fills a worker slot's stiffness table once while the packs repeat its parameters
        # (all variants here share the geometry and S): count at most one fill per slot, not per variant.
        share = point_share(o, V, shape.m, S, P)
        fl_ti = (fl_sparse - stiff_flops(shape, S, T, P) * (1.0 - min(1.0, worker_slots() / V))
                 - engine_point_flops(shape.m, S, T, P, share))
        print(f"# {V} variants: the engine evaluated the interpolated points at {100 * share:.1f} % of the record "
              f"steps (FLOPs per step {fl_ti:.0f} against the peers' {fl_sparse:.0f})", flush=True)
        rows.append(("taichi-sparse", V, cold, wall, cpu, rate_ti, 1.0, 0.0, rate_ti * fl_ti))
        fma_fraction = rate_ti * fl_ti / peak
        GP, KR, CR, FR, Y0 = dense_blocks(models, shape, pr, z0)
        for name, tc, fl in (("numba-sparse", t_nb_sparse, fl_sparse), ("numba-dense", t_nb_dense, fl_dense)):
            def nb_run(name=name):
                oo = out_arrays(V, shape.m, P, S)
                if name == "numba-sparse":
                    run_sparse(pr, z0, S, T, P, *oo)
                else:
                    run_dense(pr, GP, KR, CR, FR, Y0, S, T, P, *oo)
                return oo
            wall, cpu, oo = timed(nb_run, reps)
            r = V * steps / wall
            rows.append((name, V, tc, wall, cpu, r, rate_ti / r, rel_agreement(oo[0][:, :, 0], kv_ti), r * fl))
            ratio.setdefault(name, rate_ti / r)
        # The translational model (docs/model.md section 8) against its own numba peer, same variants.
        models_tr, shape_tr, pr_tr, z0_tr = make_translational_variants(V, S, T, P, L_HARM, Q_SUB)
        kernel_tr = get_kernel(shape_tr)
        wall, cpu, o_tr = timed(lambda: integrate_rows(kernel_tr, shape_tr, pr_tr, pint, z0_tr, record_periods=P),
                                reps)
        kv_tr = o_tr["stats"][:, :, 0]
        rate_tr = V * steps / wall
        share_tr = point_share(o_tr, V, shape_tr.m, S, P)
        fl_ti_tr = (fl_tr - stiff_flops(shape_tr, S, T, P) * (1.0 - min(1.0, worker_slots() / V))
                    - engine_point_flops(shape_tr.m, S, T, P, share_tr))
        rows.append(("taichi-translational", V, cold, wall, cpu, rate_tr, 1.0, 0.0, rate_tr * fl_ti_tr))
        fma_fraction_tr = rate_tr * fl_ti_tr / peak

        def nb_tr():
            oo = translational_out_arrays(shape_tr, V, P, S, L_HARM, Q_SUB)
            run_tr(pr_tr, z0_tr, S, T, P, *oo)
            return oo
        wall, cpu, oo = timed(nb_tr, reps)
        r = V * steps / wall
        # kv_max, the planet groups' load maxima and the bearing resultants (supports along unloaded
        # directions and the axial extremes of the paper's symmetric halves sit at round-off, where a
        # relative difference means nothing)
        cols = [shape_tr.tout_layout[k] for k in ("group", "bear")]
        sel = np.concatenate([np.arange(o, o + ln) for o, ln in cols])
        agr = max(rel_agreement(oo[0][:, :, 0], kv_tr), rel_agreement(oo[4][:, sel], o_tr["tout"][:, sel]))
        rows.append(("numba-translational", V, t_nb_tr, wall, cpu, r, rate_tr / r, agr, r * fl_tr))
        ratio.setdefault("numba-translational", rate_tr / r)
        if jax_ok and V <= jax_max:
            t0 = time.perf_counter()
            run_jax = build_jax(shape, S, T, P)
            run_jax(pr, z0)                                  # trace + XLA compile + one run
            first = time.perf_counter() - t0
            wall, cpu, jo = timed(lambda: run_jax(pr, z0), 2 if V <= 1024 else 1)
            r = V * steps / wall
            rows.append(("jax", V, max(first - wall, 0.0), wall, cpu, r, rate_ti / r,
                         rel_agreement(jo[0][:, :, 0], kv_ti), r * fl_sparse))
            ratio.setdefault("jax", rate_ti / r)
        if V <= numpy_max:
            wall, cpu, stats = timed(lambda: run_numpy(shape, pr, z0, S, T, P), repeats=1)
            r = V * steps / wall
            rows.append(("numpy", V, 0.0, wall, cpu, r, rate_ti / r, rel_agreement(stats[:, :, 0], kv_ti),
                         r * fl_sparse))
            ratio.setdefault("numpy", rate_ti / r)
        if V == counts[0]:
            from herringbone.integrate.reference import simulate_reference
            st_s = RunSettings(transient_periods=T_scipy, record_periods=P, steps_per_period=S)
            wall, cpu, ref = timed(lambda: simulate_reference(models[0], st_s, method="dop853", rtol=1e-8,
                                                              atol=1e-10), repeats=1)
            ti_s = run_batch([models[0]], st_s)
            r = (T_scipy + P) * S / wall
            rows.append(("scipy-dop853", 1, 0.0, wall, cpu, r, rate_ti / r,
                         rel_agreement(ref.per_mesh["kv_max"], ti_s.per_mesh["kv_max"][0]), float("nan")))
            ratio.setdefault("scipy", rate_ti / r)

    e2e, e2e_vs_numba = ([], float("nan"))
    if args.e2e_variants:
        e2e, e2e_vs_numba = e2e_rows(args.e2e_variants, E2E_STEPS, E2E_TRANSIENT, E2E_RECORD, run_sparse)

    # A neighbour on the shared machine can slow the first probe; the peak is the better of two probes,
    # before and after the runs, so that a disturbed probe does not inflate the fractions.
    peak_end = fma_peak_flops()
    print(f"# scalar f64 FMA peak after the runs: {peak_end / 1e9:.2f} GFLOP/s; used: the larger", flush=True)
    if peak_end > peak:
        fma_fraction *= peak / peak_end
        fma_fraction_tr *= peak / peak_end
        peak = peak_end
    print()
    print(f"load average at end {os.getloadavg()[0]:.1f}")
    # "of FMA peak" is issue 3's measure: against the scalar f64 FMA rate measured above. "of 4-lane
    # bound": against 4 x that, the most packed 256-bit f64 code could issue on the same ports.
    # "of packed FMA peak": against the packed probe's measured rate (a full vector register per FMA).
    packed_rate = packed[0] if packed else float("nan")
    print("| implementation | variants | compile s | wall s | CPU s | variant-steps/s "
          "| Taichi / impl | max rel. diff kv_max vs Taichi | GFLOP/s | of FMA peak | of packed FMA peak |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for (name, V, tc, wall, cpu, r, rat, agr, fl) in rows:
        fls = f"{fl / 1e9:.2f}" if np.isfinite(fl) else "-"
        frac = f"{fl / peak:.0%}" if np.isfinite(fl) else "-"
        fracp = f"{fl / packed_rate:.0%}" if np.isfinite(fl) and np.isfinite(packed_rate) else "-"
        tcs = f"{tc:.1f}" if np.isfinite(tc) else "-"
        print(f"| {name} | {V} | {tcs} | {wall:.3f} | {cpu:.3f} | {r:.3g} | {rat:.2f} | {agr:.1e} | {fls} | {frac} "
              f"| {fracp} |")
    if e2e:
        print_e2e(e2e, E2E_STEPS, E2E_TRANSIENT, E2E_RECORD)
    print()
    jx = f"{ratio['jax']:.1f}" if "jax" in ratio else "skipped"
    print(f"taichi_vs_numba={ratio['numba-dense']:.2f} taichi_vs_numpy={ratio['numpy']:.1f} "
          f"taichi_vs_scipy={ratio['scipy']:.0f} fma_fraction={fma_fraction:.2f} "
          f"e2e_vs_numba={e2e_vs_numba:.2f} taichi_vs_jax={jx} "
          f"translational_vs_numba={ratio['numba-translational']:.2f} fma_fraction_translational={fma_fraction_tr:.2f}")


def cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


if __name__ == "__main__":
    main()
