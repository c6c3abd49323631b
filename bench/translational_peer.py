"""The translational model's numba peer for bench/throughput.py (docs/model.md section 8).

The same formulation as the engine's translational kernel, written as a numba user would: physical
coordinates, diagonal M, the sparse symmetric K_t and C_t (supports and twists) as (i, j) entries, the
drive rows G and the coast rows G_coast with the pin-error offsets delta0, the two-flank law of
docs/model.md (8.10), and the record-window reductions of both the rotational model (Kv and deflection
statistics, contact fractions with the coast flank's back-side share, folded Fourier sums, Poincare
points) and the translational one ((8.14), (8.18)-(8.22): each planet group's summed Kv, each
support's |F|, the bearing resultants, the sun orbit radius, the axial extremes). The benchmark's
variants have no transmission error, so neither side of the comparison spends work on it except the
engine's table read.
"""

from __future__ import annotations

import math

import numpy as np

BIG = 1e300


def make_translational_variants(V: int, S: int, T: int, P: int, harmonics: int, subharmonics: int):
    """V variants of the paper's set with real bearings and a floating sun (``model: translational``),
    speed and backlash varied; (models, shape, pr, z0) in the kernel's layout."""
    from herringbone.integrate.ensemble import kernel_shape_of, pack_variant, resolve_for
    from herringbone.model.translational import assemble_translational
    from herringbone.parameters.loading import load_gearset
    from herringbone.parameters.run_settings import RunSettings

    base = load_gearset("paper2016").replace(model="translational")
    st = RunSettings(transient_periods=T, record_periods=P, steps_per_period=S)
    rng = np.random.default_rng(1)
    speeds = np.linspace(4000.0, 12000.0, V)
    backl = rng.uniform(0.0, 20.0, V)
    models = [assemble_translational(base.replace(speed_rpm=float(s), backlash_um=float(b)))
              for s, b in zip(speeds, backl)]
    shape = kernel_shape_of(models[0], n_terms=4, harmonics=harmonics, subharmonics=subharmonics,
                            precision="f64", lyapunov=False)
    run = resolve_for(models[0], st)
    rows = [pack_variant(m, run, shape) for m in models]
    pr = np.ascontiguousarray(np.array([r[0] for r in rows]))
    z0 = np.ascontiguousarray(np.array([r[1] for r in rows]))
    return models, shape, pr, z0


def _cols(cols_list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    width = max([len(c) for c in cols_list] + [1])
    cols = np.zeros((len(cols_list), width), dtype=np.int64)
    nnz = np.zeros(len(cols_list), dtype=np.int64)
    off = np.zeros(len(cols_list), dtype=np.int64)
    o = 0
    for i, c in enumerate(cols_list):
        cols[i, :len(c)] = c
        nnz[i] = len(c)
        off[i] = o
        o += len(c)
    return cols, nnz, off


def translational_out_arrays(shape, V: int, P: int, S: int, harmonics: int, subharmonics: int):
    """Fresh outputs: stats (V, m, 9), harm, poinc, the folded sums and the translational reductions
    (V, size of the kernel's tout row)."""
    m = shape.m
    return (np.zeros((V, m, 9)), np.zeros((V, m, harmonics, subharmonics, 2)), np.zeros((V, P, m, 2)),
            np.zeros((V, S * subharmonics * (subharmonics + 1) // 2, m)),
            np.zeros((V, max(shape.tout_layout["_size"][0], 1))))


def build_numba_translational(shape, harmonics: int, subharmonics: int):
    """run(pr, z0, S, T, P, stats, harm, poinc, fold, tout): prange over variants, RK4 with k(t)
    tabulated once per variant at the 2 S + 1 stage times of a mesh period (as the engine)."""
    import numba as nb
    from step_points import build_step_extremes

    from herringbone.integrate.kernels.rk4 import param_layout

    step_extremes = build_step_extremes()
    lay = param_layout(shape)
    O = {k: v[0] for k, v in lay.items()}
    n, m, NT = shape.n, shape.m, shape.n_terms
    L_H, Q_S = harmonics, subharmonics
    gcols, gnnz, goff = _cols(shape.g_cols)
    ccols, cnnz, coff = _cols(shape.gc_cols)
    scols, snnz, soff = _cols(shape.sup_cols)
    kent = np.array(shape.k_entries, dtype=np.int64).reshape(-1, 2)
    nke = kent.shape[0]
    kind = np.array(shape.kind_of, dtype=np.int64)
    groups_l = [list(g) for g in shape.groups]
    gw = max([len(g) for g in groups_l] + [1])
    grp = np.full((len(groups_l), gw), -1, dtype=np.int64)
    for i, g in enumerate(groups_l):
        grp[i, :len(g)] = g
    ngrp = len(groups_l)
    bp = np.array(shape.bearing_pairs, dtype=np.int64).reshape(-1, 2)
    nbp = bp.shape[0]
    nsup = len(shape.sup_cols)
    has_orbit = len(shape.orbit) == 2
    orb = np.array(shape.orbit if has_orbit else (0, 0), dtype=np.int64)
    axc = np.array(shape.axial, dtype=np.int64)
    nax = axc.shape[0]
    TL = {k: v[0] for k, v in shape.tout_layout.items()}
    t_group, t_sup, t_bear, t_orbit, t_axmax, t_axmin = (TL["group"], TL["sup"], TL["bear"], TL["orbit"],
                                                         TL["ax_max"], TL["ax_min"])
    o_minv, o_fext, o_gval, o_gcval, o_d0 = O["minv"], O["fext"], O["gval"], O["gcval"], O["d0"]
    o_ktv, o_ctv, o_km, o_cm, o_delay = O["ktv"], O["ctv"], O["km"], O["cm"], O["delay"]
    o_ea, o_eb, o_b, o_h, o_f0, o_dstat = O["wave_ea"], O["wave_eb"], O["b"], O["h"], O["f0"], O["dstat"]
    o_da = O["damp_always"]
    o_supg, o_supk, o_supc, o_sups0 = O["sup_g"], O["sup_k"], O["sup_c"], O["sup_s0"]
    TWO_PI = 2.0 * math.pi

    @nb.njit(inline="always", fastmath=True)
    def stiff(p, base, kout):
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
    def rhs(p, x, xd, kv, b, da, d, dc, r, F, acc):
        for i in range(n):
            acc[i] = p[o_fext + i]
        for e in range(nke):
            i, j = kent[e, 0], kent[e, 1]
            kt, ct = p[o_ktv + e], p[o_ctv + e]
            acc[i] -= kt * x[j] + ct * xd[j]
            if i != j:
                acc[j] -= kt * x[i] + ct * xd[i]
        for mi in range(m):
            dd = p[o_d0 + mi]
            rr = 0.0
            for j in range(gnnz[mi]):
                g = p[o_gval + goff[mi] + j]
                dd += g * x[gcols[mi, j]]
                rr += g * xd[gcols[mi, j]]
            cc = p[o_d0 + mi]
            rc = 0.0
            for j in range(cnnz[mi]):
                g = p[o_gcval + coff[mi] + j]
                cc += g * x[ccols[mi, j]]
                rc += g * xd[ccols[mi, j]]
            # docs/model.md (8.10): drive contact beyond +b, coast contact beyond -b on its own row
            on_d = dd > b
            on_c = cc < -b
            fd = (kv[mi] * (dd - b) if on_d else 0.0) + (p[o_cm + mi] * rr if (da != 0.0 or on_d) else 0.0)
            fc = (kv[mi] * (cc + b) if on_c else 0.0) + (p[o_cm + mi] * rc if (da == 0.0 and on_c) else 0.0)
            d[mi] = dd
            dc[mi] = cc
            r[mi] = rr
            F[mi] = fd + fc
            for j in range(gnnz[mi]):
                acc[gcols[mi, j]] -= p[o_gval + goff[mi] + j] * fd
            for j in range(cnnz[mi]):
                acc[ccols[mi, j]] -= p[o_gcval + coff[mi] + j] * fc
        for i in range(n):
            acc[i] *= p[o_minv + i]

    @nb.njit(inline="always", fastmath=True)
    def interval(d0, d1, b):
        dd = d1 - d0
        if dd == 0.0:
            return (1.0 if d0 < b else 0.0), (1.0 if d0 < -b else 0.0)
        tb = min(max((-b - d0) / dd, 0.0), 1.0)
        tu = min(max((b - d0) / dd, 0.0), 1.0)
        bk = tb if dd > 0.0 else 1.0 - tb
        un = tu if dd > 0.0 else 1.0 - tu
        return max(un - bk, 0.0), bk

    @nb.njit(inline="always", fastmath=True)
    def interior(v, p, d, dc, r, kv, h, b, da, f0, dprev, cprev, rprev, kprev, stats):
        # docs/model.md (5.22): the drive flank's points where the coast flank is out of contact
        for mi in range(m):
            if cprev[mi] >= -b and dc[mi] >= -b:
                hi, lo = step_extremes(dprev[mi], rprev[mi], kprev[mi], d[mi], r[mi], kv[mi], h, b, p[o_cm + mi],
                                       da != 0.0, True)
                stats[v, mi, 0] = max(stats[v, mi, 0], hi / f0)
                stats[v, mi, 1] = min(stats[v, mi, 1], lo / f0)

    @nb.njit(inline="always", fastmath=True)
    def reduce(v, rk, S, p, x, xd, d, dc, F, f0, b, dprev, cprev, stats, fold, poinc, r, tout, fs, kv, h, da,
               rprev, kprev):
        if rk > 0:
            interior(v, p, d, dc, r, kv, h, b, da, f0, dprev, cprev, rprev, kprev, stats)
        for mi in range(m):
            rprev[mi] = r[mi]
            kprev[mi] = kv[mi]
        for mi in range(m):
            kvv = F[mi] / f0
            stats[v, mi, 0] = max(stats[v, mi, 0], kvv)
            stats[v, mi, 1] = min(stats[v, mi, 1], kvv)
            stats[v, mi, 2] += kvv
            stats[v, mi, 3] += kvv * kvv
            stats[v, mi, 5] = max(stats[v, mi, 5], d[mi])
            stats[v, mi, 6] = min(stats[v, mi, 6], d[mi])
            if rk > 0:
                sep_d, back_d = interval(dprev[mi], d[mi], b)
                _sep_c, back_c = interval(cprev[mi], dc[mi], b)
                stats[v, mi, 7] += max(sep_d + back_d - back_c, 0.0)
                stats[v, mi, 8] += back_c
            dprev[mi] = d[mi]
            cprev[mi] = dc[mi]
        for qi in range(Q_S):
            row = S * (qi * (qi + 1) // 2) + rk % ((qi + 1) * S)
            for mi in range(m):
                fold[v, row, mi] += d[mi] - p[o_dstat + mi]
        if rk > 0 and rk % S == 0:
            for mi in range(m):
                poinc[v, rk // S - 1, mi, 0] = d[mi]
                poinc[v, rk // S - 1, mi, 1] = r[mi]
        # docs/model.md (8.14), (8.18)-(8.22)
        for gi in range(ngrp):
            sg = 0.0
            for j in range(gw):
                if grp[gi, j] >= 0:
                    sg += F[grp[gi, j]]
            tout[v, t_group + gi] = max(tout[v, t_group + gi], sg / f0)
        for si in range(nsup):
            a_ = p[o_sups0 + si]
            ad = 0.0
            for j in range(snnz[si]):
                g = p[o_supg + soff[si] + j]
                a_ += g * x[scols[si, j]]
                ad += g * xd[scols[si, j]]
            fs[si] = p[o_supk + si] * a_ + p[o_supc + si] * ad
            tout[v, t_sup + si] = max(tout[v, t_sup + si], abs(fs[si]))
        for bi in range(nbp):
            fi, fj = fs[bp[bi, 0]], fs[bp[bi, 1]]
            tout[v, t_bear + bi] = max(tout[v, t_bear + bi], fi * fi + fj * fj)
        if has_orbit:
            xo, yo = x[orb[0]], x[orb[1]]
            tout[v, t_orbit] = max(tout[v, t_orbit], xo * xo + yo * yo)
        for k in range(nax):
            za = x[axc[k]]
            tout[v, t_axmax + k] = max(tout[v, t_axmax + k], za)
            tout[v, t_axmin + k] = min(tout[v, t_axmin + k], za)

    @nb.njit(inline="always", fastmath=True)
    def fold_dft(v, S, fold, harm):
        for qi in range(Q_S):
            qS = (qi + 1) * S
            r0 = S * (qi * (qi + 1) // 2)
            for rr in range(qS):
                ang = -TWO_PI * rr / qS
                zr, zi = math.cos(ang), math.sin(ang)
                pr_, pi_ = zr, zi
                for li in range(L_H):
                    for mi in range(m):
                        dev = fold[v, r0 + rr, mi]
                        harm[v, mi, li, qi, 0] += dev * pr_
                        harm[v, mi, li, qi, 1] += dev * pi_
                    pr_, pi_ = pr_ * zr - pi_ * zi, pr_ * zi + pi_ * zr

    @nb.njit(parallel=True, fastmath=True)
    def run(pr, z0, S, T, P, stats, harm, poinc, fold, tout):
        V = pr.shape[0]
        for v in nb.prange(V):
            p = pr[v]
            b, h, f0, da = p[o_b], p[o_h], p[o_f0], p[o_da]
            x = z0[v, :n].copy()
            xd = z0[v, n:].copy()
            xs = np.empty(n); xds = np.empty(n); acc = np.empty(n); sx = np.empty(n); sv = np.empty(n)
            k0 = np.empty(m); kh = np.empty(m); k1 = np.empty(m)
            d = np.empty(m); dc = np.empty(m); r = np.empty(m); F = np.empty(m)
            dprev = np.zeros(m); cprev = np.zeros(m); fs = np.zeros(max(nsup, 1))
            rprev = np.zeros(m); kprev = np.zeros(m)
            for mi in range(m):
                stats[v, mi, 0] = -BIG; stats[v, mi, 1] = BIG; stats[v, mi, 5] = -BIG; stats[v, mi, 6] = BIG
            for gi in range(ngrp):
                tout[v, t_group + gi] = -BIG
            for k in range(nax):
                tout[v, t_axmax + k] = -BIG
                tout[v, t_axmin + k] = BIG
            for j in range(fold.shape[1]):
                for mi in range(m):
                    fold[v, j, mi] = 0.0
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
                    rhs(p, xs, xds, kv, b, da, d, dc, r, F, acc)
                    if stage == 0 and kk >= TS:
                        reduce(v, kk - TS, S, p, x, xd, d, dc, F, f0, b, dprev, cprev, stats, fold, poinc, r,
                               tout, fs, kv, h, da, rprev, kprev)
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
            rhs(p, x, xd, k0, b, da, d, dc, r, F, acc)
            interior(v, p, d, dc, r, k0, h, b, da, f0, dprev, cprev, rprev, kprev, stats)
            for mi in range(m):
                poinc[v, P - 1, mi, 0] = d[mi]
                poinc[v, P - 1, mi, 1] = r[mi]
            fold_dft(v, S, fold, harm)

    return run
