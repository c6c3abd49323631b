"""Taichi kernel for batched shooting: the orbit over q mesh periods with its variational equations.

For every variant (one parallel loop over variants, the time loop inside)
the kernel integrates docs/model.md (3.6) in the dimensionless physical coordinates of (P12) with fixed-step RK4,
**the same steps, stage times and excitation evaluation as the ensemble kernel**, so its discrete
period map is the brute-force integrator's discrete period map, and alongside it a set of tangent
vectors (the variational equations, docs/model.md (5.17)):

    M v'' + C_t v' + K_t v + G^T dF = 0,   dF_m = c_m (G v')_m + k_m(t) h'(delta_m) (G v)_m,

with h' = 1 outside the gap (|delta| > b) and 0 inside; with ``mesh_damping: always`` the damping term
is linear, so the vector field is continuous in the state and piecewise linear in delta: no saltation
terms. Every RK4 stage of a tangent uses the stage state of the orbit (its contact mask and stiffness),
so the tangents are exactly the derivative of the discrete RK4 map wherever it is differentiable.

The driver (:mod:`herringbone.orbits.shooting`) starts the tangents on the reduced basis (columns of
diag(Phi, Phi): 2(n-1) of them, in physical coordinates with no rigid content) and maps the results
back with diag(Phi^T M, Phi^T M): the monodromy in the reduced basis. The rigid coordinate never gets a
force (G phi = 0, K_t phi = C_t phi = 0), so the physical tangents keep Phi^T M phi = 0 in exact
arithmetic and the reduced monodromy is exact.

The tangents live in an ndarray (V, 2(n-1), 2n) and are advanced in a dynamic loop over groups of
:data:`TL` vectors within each step, the vectors of a group in SIMD lanes (locals indexed c TL + lane,
the right-hand side one loop over the lanes), with the orbit's per-stage masks and stiffness held in
locals: one copy of the tangent code, so the cold compile stays short. The parameter row is exactly
:func:`herringbone.integrate.kernels.rk4.param_layout` (the ensemble's packing is reused).

Spur shapes take the ensemble's sub-steps between stiffness jumps (docs/model.md (5.21)): orbit and
tangents restart at every jump with the new plateau, so the monodromy stays the exact derivative of the
period map without saltation terms.

Per-mesh reductions over the q periods, samples at the start of every step as :mod:`herringbone.integrate.metrics`:
Kv max, min and sum, deflection max and min.

The translational model (docs/model.md section 8; ``shape.translational``) takes the right-hand side of
(8.11) and its variational form from :func:`herringbone.integrate.kernels.mechanics.translational_functions`,
the functions the ensemble kernel integrates with: K_t and C_t by their nonzero entries, both flanks of
(8.10) along their own rows with the pin-error offsets, the derivative k on the flank in contact. The
tangents start on the reduced basis of every rigid-body mode (8.12), which get no force
(G R = G_coast R = 0, K_t R = C_t R = 0). Its running reductions of (8.14), (8.19)-(8.22) go to a row
of ``tout`` per variant, in the ensemble's layout (``KernelShape.tout_layout``).
"""


import math
from functools import cache

import taichi as ti

from herringbone.integrate.jumps import JUMP_TOL
from herringbone.integrate.kernels.mechanics import SPUR_EPS_BETA, mesh_functions, translational_functions
from herringbone.integrate.kernels.rk4 import KernelShape, param_layout

TWO_PI = 2.0 * math.pi
STATUS_OK, STATUS_DIVERGED = 0, 1
TL = 4                       # tangent vectors per lane group (one 256-bit register of f64)
# pint columns
SP_STEPS, SP_PERIODS, SP_TANGENTS = range(3)
N_SPINT = 3
N_SSTATS = 5
(SS_KV_MAX, SS_KV_MIN, SS_D_MAX, SS_D_MIN, SS_KV_SUM) = range(N_SSTATS)
BIG = 1e300


@cache
def get_shooting_kernel(shape: KernelShape):
    """The compiled-on-first-call shooting kernel for one topology shape (cached per process)."""
    return _build(shape)


def _build(shape: KernelShape):  # noqa: C901 - one kernel, written out so it unrolls
    n, m, nk = shape.n, shape.m, shape.n_kinds
    real = ti.f64
    g_cols, g_off, pairs = shape.g_cols, shape.g_offsets, shape.pairs
    lay = param_layout(shape)
    O = {k: v[0] for k, v in lay.items()}
    NP = len(pairs)
    f = mesh_functions(shape, real)
    non_finite, excitation, forces, accel, load = f.non_finite, f.excitation, f.forces, f.accel, f.load
    force_points = f.force_points
    wave_ratio = f.wave_ratio
    SPLIT = shape.split_jumps
    NJ = 2 * m
    TR = shape.translational
    tr_orbit = translational_functions(shape, real, 1, 1) if TR else None
    tr_tan = translational_functions(shape, real, TL, 1) if TR else None
    NKE = len(shape.k_entries)
    NGC = sum(len(c) for c in shape.gc_cols)
    NSUP = len(shape.sup_cols)
    NSG = sum(len(c) for c in shape.sup_cols)
    sup_cols, sup_off = shape.sup_cols, shape.sup_offsets
    bpairs, groups, orbit, axial = shape.bearing_pairs, shape.groups, shape.orbit, shape.axial
    TO = {k: v[0] for k, v in shape.tout_layout.items()}

    @ti.func
    def next_split(jph: ti.template(), r, S, a):
        # herringbone.integrate.jumps.step_cuts' next split after a in step r of S (1.0 if none).
        nb = ti.cast(1.0, ti.f64)
        for j in ti.static(range(NJ)):
            pos = jph[j] * ti.cast(S, ti.f64) - ti.cast(r, ti.f64)
            if pos > a + JUMP_TOL and pos < 1.0 - JUMP_TOL:
                nb = ti.min(nb, pos)
        return nb

    @ti.func
    def step_flags(jph: ti.template(), r, S):
        end = 0
        start = 0
        Sf = ti.cast(S, ti.f64)
        for j in ti.static(range(NJ)):
            pos = jph[j] * Sf - ti.cast(r, ti.f64)
            if jph[j] >= 0.0:
                if ti.abs(pos - 1.0) <= JUMP_TOL or ti.abs(pos + Sf - 1.0) <= JUMP_TOL:
                    end = 1
                if pos > 0.0 and pos <= JUMP_TOL:
                    start = 1
        return end, start

    @ti.func
    def sub_excitation(base, mid, jk, delay, km, wcode, wea, web, wra, wph, te_a, te_r, te_phi):
        # excitation() at base, except that a jumping kind reads its plateau at the sub-step's midpoint.
        kv, e, ed = excitation(base, delay, km, wcode, wea, web, wra, wph, te_a, te_r, te_phi)
        for mi in ti.static(range(m)):
            kd = ti.static(shape.kind_of[mi])
            if jk[kd] != 0:
                kv[mi] = ti.cast(km[mi] * wave_ratio(mid - delay[mi], wcode[kd], wea[kd], web[kd], wra[kd], wph[kd]),
                                 real)
        return kv, e, ed

    @ti.func
    def touches(jph: ti.template(), mi, r, S):
        # herringbone.integrate.jumps.steps_touching_jumps for half-mesh mi and step r of S
        t_ = 0
        Sf = ti.cast(S, ti.f64)
        for j in ti.static(range(2)):
            ph = jph[2 * mi + j]
            pos = ph * Sf - ti.cast(r, ti.f64)
            for sh in ti.static(range(3)):
                p_ = pos + (sh - 1) * Sf
                if ph >= 0.0 and p_ >= -JUMP_TOL and p_ <= 1.0 + JUMP_TOL:
                    t_ = 1
        return t_

    @ti.func
    def step_points(stats: ti.template(), v, mi, dp, rp, kp, d, r, k, h, b, c, damp_always, f0):
        # The forces of delta's Hermite interpolant over the step that ends here at its two stationary
        # points join the Kv peaks (docs/model.md (5.22)), as in the ensemble kernel.
        F1, D1, F2, D2, F3, D3, F4, D4, F5, D5 = force_points(dp, rp, ti.cast(d, ti.f64), ti.cast(r, ti.f64), kp,
                                                              ti.cast(k, ti.f64), h, b, ti.cast(c, ti.f64),
                                                              damp_always)
        point_peak(stats, v, mi, F1, D1, b, f0)
        point_peak(stats, v, mi, F2, D2, b, f0)
        point_peak(stats, v, mi, F3, D3, b, f0)
        point_peak(stats, v, mi, F4, D4, b, f0)
        point_peak(stats, v, mi, F5, D5, b, f0)

    @ti.func
    def point_peak(stats: ti.template(), v, mi, F_, D_, b, f0):
        oni = 1
        if ti.static(TR):                          # the translational drive flank: no back-side point
            oni = ti.select(D_ > -b, 1, 0)
        if oni == 1:
            stats[v, mi, SS_KV_MAX] = ti.max(stats[v, mi, SS_KV_MAX], F_ / f0)
            stats[v, mi, SS_KV_MIN] = ti.min(stats[v, mi, SS_KV_MIN], F_ / f0)

    @ti.func
    def peaks(stats: ti.template(), v, F, d, f0):
        for mi in ti.static(range(m)):
            kvv = F[mi] / f0
            stats[v, mi, SS_KV_MAX] = ti.max(stats[v, mi, SS_KV_MAX], kvv)
            stats[v, mi, SS_KV_MIN] = ti.min(stats[v, mi, SS_KV_MIN], kvv)

    @ti.func
    def jump_peaks(stats: ti.template(), v, x, xd, k, e, ed, gval, gcval: ti.template(), d0v: ti.template(), cm,
                   b, damp_always, bv: ti.template(), dav: ti.template(), f0):
        # The force at a spur jump with the plateau k of one side joins the Kv peaks (docs/model.md
        # (5.21)): (P5-P7) along G, or both flanks of (8.10) in the translational model.
        if ti.static(TR):
            Fj = ti.Vector.zero(real, m)
            dcj = ti.Vector.zero(real, m)
            tr_orbit.jump_forces(0, 0, x, xd, k, 0, e, 0, ed, 0, gval, gcval, d0v, cm, bv, dav, Fj, dcj)
            peaks(stats, v, Fj, dcj, f0)
        else:
            d1, _r1, F1 = forces(x, xd, k, e, ed, gval, cm, b, damp_always)
            peaks(stats, v, F1, d1, f0)

    @ti.kernel
    def run(pr: ti.types.ndarray(dtype=ti.f64, ndim=2), pint: ti.types.ndarray(dtype=ti.i32, ndim=2),
            init: ti.types.ndarray(dtype=ti.f64, ndim=2), tan: ti.types.ndarray(dtype=ti.f64, ndim=3),
            final: ti.types.ndarray(dtype=ti.f64, ndim=2), stats: ti.types.ndarray(dtype=ti.f64, ndim=3),
            status: ti.types.ndarray(dtype=ti.i32, ndim=1), tout: ti.types.ndarray(dtype=ti.f64, ndim=2)):
        for v in range(pr.shape[0]):
            minv = load(pr, v, O["minv"], n)
            fext = load(pr, v, O["fext"], n)
            gval = load(pr, v, O["gval"], shape.g_nnz)
            kt = load(pr, v, O["kt"], max(NP, 1))
            ct = load(pr, v, O["ct"], max(NP, 1))
            km = load(pr, v, O["km"], m)
            cm = load(pr, v, O["cm"], m)
            delay = load(pr, v, O["delay"], m)
            wcode = load(pr, v, O["wave_code"], nk)
            wea = load(pr, v, O["wave_ea"], nk)
            web = load(pr, v, O["wave_eb"], nk)
            wra = load(pr, v, O["wave_ratio"], nk)
            wph = load(pr, v, O["wave_phase"], nk)
            b = pr[v, O["b"]]
            te_a = pr[v, O["te_a"]]
            te_r = pr[v, O["te_r"]]
            te_phi = pr[v, O["te_phi"]]
            damp_always = ti.cast(pr[v, O["damp_always"]], ti.i32)
            h = pr[v, O["h"]]
            f0 = pr[v, O["f0"]]
            bound_x = pr[v, O["bound_x"]]
            bv = ti.Vector([ti.cast(b, real)])
            dav = ti.Vector([damp_always])
            # translational parameters (docs/model.md (8.11)); size 1 when unused
            gcval = ti.Vector.zero(real, max(NGC, 1))
            d0v = ti.Vector.zero(real, m)
            ktv = ti.Vector.zero(real, max(NKE, 1))
            ctv = ti.Vector.zero(real, max(NKE, 1))
            supg = ti.Vector.zero(real, max(NSG, 1))
            supk = ti.Vector.zero(real, max(NSUP, 1))
            supc = ti.Vector.zero(real, max(NSUP, 1))
            sups0 = ti.Vector.zero(real, max(NSUP, 1))
            if ti.static(TR):
                if ti.static(NGC > 0):
                    gcval = load(pr, v, O["gcval"], NGC)
                d0v = load(pr, v, O["d0"], m)
                if ti.static(NKE > 0):               # a pair on its bearings alone has no K_t entry
                    ktv = load(pr, v, O["ktv"], NKE)
                    ctv = load(pr, v, O["ctv"], NKE)
                for j in ti.static(range(NSG)):
                    supg[j] = pr[v, O["sup_g"] + j]
                for si in ti.static(range(NSUP)):
                    supk[si] = pr[v, O["sup_k"] + si]
                    supc[si] = pr[v, O["sup_c"] + si]
                    sups0[si] = pr[v, O["sup_s0"] + si]
                for gi in ti.static(range(len(groups))):
                    tout[v, TO["group"] + gi] = -BIG
                for si in ti.static(range(NSUP)):
                    tout[v, TO["sup"] + si] = 0.0
                for bi in ti.static(range(len(bpairs))):
                    tout[v, TO["bear"] + bi] = 0.0
                if ti.static(len(orbit) == 2):
                    tout[v, TO["orbit"]] = 0.0
                for k in ti.static(range(len(axial))):
                    tout[v, TO["ax_max"] + k] = -BIG
                    tout[v, TO["ax_min"] + k] = BIG
            S = pint[v, SP_STEPS]
            NSTEP = pint[v, SP_PERIODS] * S
            NTAN = pint[v, SP_TANGENTS]
            inv_S = 1.0 / ti.cast(S, ti.f64)
            # Spur jump positions in the mesh period (herringbone.integrate.jumps.jump_bases), -1: none.
            jph = ti.Vector.zero(ti.f64, NJ)
            jk = ti.Vector.zero(ti.i32, nk)
            if ti.static(SPLIT):
                for mi in ti.static(range(m)):
                    kd = ti.static(shape.kind_of[mi])
                    frac = wea[kd] - ti.floor(wea[kd])
                    jumps = wcode[kd] == 0.0 and web[kd] <= SPUR_EPS_BETA and frac > 0.0
                    v0 = delay[mi] + 0.0
                    v1 = delay[mi] + frac
                    jph[2 * mi] = ti.select(jumps, v0 - ti.floor(v0), -1.0)
                    jph[2 * mi + 1] = ti.select(jumps, v1 - ti.floor(v1), -1.0)
                    if jumps:
                        jk[kd] = 1

            x = ti.Vector.zero(real, n)
            xd = ti.Vector.zero(real, n)
            for i in ti.static(range(n)):
                x[i] = init[v, i]
                xd[i] = init[v, n + i]
            for mi in ti.static(range(m)):
                stats[v, mi, SS_KV_MAX] = -BIG
                stats[v, mi, SS_KV_MIN] = BIG
                stats[v, mi, SS_D_MAX] = -BIG
                stats[v, mi, SS_D_MIN] = BIG
                stats[v, mi, SS_KV_SUM] = 0.0
            st = STATUS_OK
            k0 = ti.Vector.zero(real, m)
            e0 = ti.Vector.zero(real, m)
            ed0 = ti.Vector.zero(real, m)
            kh, eh, edh = k0, e0, ed0
            k1, e1, ed1 = k0, e0, ed0
            o0 = ti.Vector.zero(real, m)
            o1 = ti.Vector.zero(real, m)
            o2 = ti.Vector.zero(real, m)
            o3 = ti.Vector.zero(real, m)
            c0 = ti.Vector.zero(real, m)              # coast-flank contact masks (translational)
            c1 = ti.Vector.zero(real, m)
            c2 = ti.Vector.zero(real, m)
            c3 = ti.Vector.zero(real, m)
            kk = 0
            first = 1
            dprev = ti.Vector.zero(ti.f64, m)       # deflection, rate and stiffness of the last sample
            rprev = ti.Vector.zero(ti.f64, m)
            kprev = ti.Vector.zero(ti.f64, m)
            cprev = ti.Vector.zero(ti.f64, m)       # its coast deflection (translational)
            tflag = ti.Vector.zero(ti.i32, m)       # its step met a jump of the half-mesh
            while kk < NSTEP:
                for ev in range(1 - first, 3):
                    kv_, e_, ed_ = excitation((ti.cast(kk % S, ti.f64) + 0.5 * ev) * inv_S, delay, km, wcode, wea,
                                              web, wra, wph, te_a, te_r, te_phi)
                    if ev == 0:
                        k0, e0, ed0 = kv_, e_, ed_
                    elif ev == 1:
                        kh, eh, edh = kv_, e_, ed_
                    else:
                        k1, e1, ed1 = kv_, e_, ed_
                first = 0
                # Sub-steps between spur jumps (docs/model.md (5.21)), the ensemble kernel's: [sa, sbv]
                # of the step, hs its length; one sub-step, the whole step, where the step meets no jump.
                r_ = kk % S
                sbv = ti.cast(1.0, ti.f64)
                needs = 0
                endj = 0
                if ti.static(SPLIT):
                    sbv = next_split(jph, r_, S, 0.0)
                    endj, startj = step_flags(jph, r_, S)
                    if sbv < 1.0 or endj == 1 or startj == 1:
                        needs = 1
                k1g, e1g, ed1g = k1, e1, ed1
                sa = ti.cast(0.0, ti.f64)
                while sa < 1.0:
                    hs = h
                    if ti.static(SPLIT):
                        if needs == 1:
                            hs = h * (sbv - sa)
                            rf = ti.cast(r_, ti.f64)
                            mid = (rf + 0.5 * (sa + sbv)) * inv_S
                            k0, e0, ed0 = sub_excitation((rf + sa) * inv_S, mid, jk, delay, km, wcode, wea, web, wra,
                                                         wph, te_a, te_r, te_phi)
                            kh, eh, edh = sub_excitation(mid, mid, jk, delay, km, wcode, wea, web, wra, wph, te_a,
                                                         te_r, te_phi)
                            k1, e1, ed1 = sub_excitation((rf + sbv) * inv_S, mid, jk, delay, km, wcode, wea, web, wra,
                                                         wph, te_a, te_r, te_phi)
                    xs = x
                    xds = xd
                    sum_x = ti.Vector.zero(real, n)
                    sum_v = ti.Vector.zero(real, n)
                    for stage in range(4):
                        ks, es, eds = kh, eh, edh
                        if stage == 0:
                            ks, es, eds = k0, e0, ed0
                        elif stage == 3:
                            ks, es, eds = k1, e1, ed1
                        d1 = ti.Vector.zero(real, m)
                        rate1 = ti.Vector.zero(real, m)
                        dcs = ti.Vector.zero(real, m)         # coast deflection (translational)
                        F1 = ti.Vector.zero(real, m)
                        acc = ti.Vector.zero(real, n)
                        out1 = ti.Vector.zero(real, m)
                        outc = ti.Vector.zero(real, m)
                        if ti.static(TR):
                            dc1 = ti.Vector.zero(real, m)
                            r1 = ti.Vector.zero(real, m)
                            acc = fext
                            tr_orbit.rhs(acc, 0, 0, xs, xds, ks, 0, es, 0, eds, 0, gval, gcval, d0v, ktv, ctv, cm,
                                         bv, dav, d1, dc1, r1, F1)
                            acc = acc * minv
                            rate1 = r1
                            dcs = dc1
                            for mi in ti.static(range(m)):
                                out1[mi] = ti.select(d1[mi] > b, 1.0, 0.0)
                                outc[mi] = ti.select(dc1[mi] < -b, 1.0, 0.0)
                        else:
                            d1, rate1, F1 = forces(xs, xds, ks, es, eds, gval, cm, b, damp_always)
                            out1 = ti.Vector([ti.select(ti.abs(d1[mi]) > b, 1.0, 0.0) for mi in ti.static(range(m))])
                            acc = accel(xs, xds, F1, minv, fext, gval, kt, ct)
                        if stage == 0:
                            o0 = out1
                            c0 = outc
                            if sa == 0.0:                       # a sample: the start of a step
                                for mi in ti.static(range(m)):
                                    pts = kk > 0 and tflag[mi] == 0
                                    if ti.static(TR):
                                        # the drive flank's law alone: the coast flank out of contact (5.22)
                                        pts = pts and cprev[mi] >= -b and dcs[mi] >= -b
                                    if pts:
                                        step_points(stats, v, mi, dprev[mi], rprev[mi], kprev[mi], d1[mi],
                                                    rate1[mi], ks[mi], h, b, cm[mi], damp_always, f0)
                                    dprev[mi] = ti.cast(d1[mi], ti.f64)
                                    rprev[mi] = ti.cast(rate1[mi], ti.f64)
                                    kprev[mi] = ti.cast(ks[mi], ti.f64)
                                    cprev[mi] = ti.cast(dcs[mi], ti.f64)
                                    if ti.static(SPLIT):
                                        tflag[mi] = touches(jph, mi, r_, S)
                                for mi in ti.static(range(m)):
                                    kvv = F1[mi] / f0
                                    stats[v, mi, SS_KV_MAX] = ti.max(stats[v, mi, SS_KV_MAX], kvv)
                                    stats[v, mi, SS_KV_MIN] = ti.min(stats[v, mi, SS_KV_MIN], kvv)
                                    stats[v, mi, SS_D_MAX] = ti.max(stats[v, mi, SS_D_MAX], d1[mi])
                                    stats[v, mi, SS_D_MIN] = ti.min(stats[v, mi, SS_D_MIN], d1[mi])
                                    stats[v, mi, SS_KV_SUM] += kvv
                                if ti.static(TR):
                                    # docs/model.md (8.14), (8.19)-(8.22) at the step start, as the ensemble
                                    for gi in ti.static(range(len(groups))):
                                        sg = ti.cast(0.0, ti.f64)
                                        for mi in ti.static(groups[gi]):
                                            sg += F1[mi]
                                        tout[v, TO["group"] + gi] = ti.max(tout[v, TO["group"] + gi], sg / f0)
                                    fs = ti.Vector.zero(ti.f64, max(NSUP, 1))
                                    for si in ti.static(range(NSUP)):
                                        a_ = sups0[si]
                                        ad = ti.cast(0.0, real)
                                        for j in ti.static(range(len(sup_cols[si]))):
                                            a_ += supg[sup_off[si] + j] * x[sup_cols[si][j]]
                                            ad += supg[sup_off[si] + j] * xd[sup_cols[si][j]]
                                        fs[si] = supk[si] * a_ + supc[si] * ad
                                        tout[v, TO["sup"] + si] = ti.max(tout[v, TO["sup"] + si], ti.abs(fs[si]))
                                    for bi in ti.static(range(len(bpairs))):
                                        i, j = ti.static(bpairs[bi][0], bpairs[bi][1])
                                        tout[v, TO["bear"] + bi] = ti.max(tout[v, TO["bear"] + bi],
                                                                          fs[i] * fs[i] + fs[j] * fs[j])
                                    if ti.static(len(orbit) == 2):
                                        xo = x[orbit[0]]
                                        yo = x[orbit[1]]
                                        tout[v, TO["orbit"]] = ti.max(tout[v, TO["orbit"]], xo * xo + yo * yo)
                                    for k in ti.static(range(len(axial))):
                                        za = x[axial[k]]
                                        tout[v, TO["ax_max"] + k] = ti.max(tout[v, TO["ax_max"] + k], za)
                                        tout[v, TO["ax_min"] + k] = ti.min(tout[v, TO["ax_min"] + k], za)
                        elif stage == 1:
                            o1 = out1
                            c1 = outc
                        elif stage == 2:
                            o2 = out1
                            c2 = outc
                        else:
                            o3 = out1
                            c3 = outc
                        wgt = ti.select((stage == 0) | (stage == 3), 1.0, 2.0)
                        sum_x += wgt * xds
                        sum_v += wgt * acc
                        cnext = ti.select(stage == 2, 1.0, 0.5) * hs
                        xs_new = x + cnext * xds
                        xds = xd + cnext * acc
                        xs = xs_new
                    x = x + (hs / 6.0) * sum_x
                    xd = xd + (hs / 6.0) * sum_v
                    # Tangent vectors: the same RK4 step, each stage with the orbit's stage mask and stiffness;
                    # TL of them at a time in lanes (locals indexed c TL + lane, the right-hand side one
                    # loop over the lanes, which the compiler vectorises).
                    for jg in range((NTAN + TL - 1) // TL):
                        tv = ti.Vector.zero(real, n * TL)
                        tvd = ti.Vector.zero(real, n * TL)
                        tvs = ti.Vector.zero(real, n * TL)
                        tvds = ti.Vector.zero(real, n * TL)
                        stx = ti.Vector.zero(real, n * TL)
                        stv = ti.Vector.zero(real, n * TL)
                        for l in range(TL):
                            jt = jg * TL + l
                            if jt < NTAN:
                                for i in ti.static(range(n)):
                                    tv[i * TL + l] = tan[v, jt, i]
                                    tvd[i * TL + l] = tan[v, jt, n + i]
                        for c in range(n * TL):
                            tvs[c] = tv[c]
                            tvds[c] = tvd[c]
                        for stage in range(4):
                            ks = kh
                            os = o1
                            osc = c1
                            if stage == 0:
                                ks = k0
                                os = o0
                                osc = c0
                            elif stage == 2:
                                os = o2
                                osc = c2
                            elif stage == 3:
                                ks = k1
                                os = o3
                                osc = c3
                            wgt = ti.select((stage == 0) | (stage == 3), 1.0, 2.0)
                            cnext = ti.select(stage == 2, 1.0, 0.5) * hs
                            for l in range(TL):
                                # Variational equations: h' = 1 outside the gap, 0 inside (docs/model.md (5.17)).
                                acc = ti.Vector.zero(real, n)
                                if ti.static(TR):
                                    tr_tan.tangent_rhs(acc, l, 0, tvs, tvds, ks, 0, os, osc, gval, gcval, ktv, ctv, cm,
                                                       dav)
                                for p in ti.static(range(NP)):
                                    i, j = ti.static(pairs[p][0], pairs[p][1])
                                    fp = (kt[p] * (tvs[i * TL + l] - tvs[j * TL + l])
                                          + ct[p] * (tvds[i * TL + l] - tvds[j * TL + l]))
                                    acc[i] -= fp
                                    acc[j] += fp
                                for mi in ti.static(range(0 if TR else m)):
                                    dd = ti.cast(0.0, real)
                                    dr = ti.cast(0.0, real)
                                    for j in ti.static(range(len(g_cols[mi]))):
                                        dd += gval[g_off[mi] + j] * tvs[g_cols[mi][j] * TL + l]
                                        dr += gval[g_off[mi] + j] * tvds[g_cols[mi][j] * TL + l]
                                    dmp = ti.select((damp_always != 0) | (os[mi] > 0.5), cm[mi] * dr, 0.0)
                                    dF = dmp + os[mi] * ks[mi] * dd
                                    for j in ti.static(range(len(g_cols[mi]))):
                                        acc[g_cols[mi][j]] -= gval[g_off[mi] + j] * dF
                                for i in ti.static(range(n)):
                                    a_ = acc[i] * minv[i]
                                    v_ = tvds[i * TL + l]
                                    stx[i * TL + l] += wgt * v_
                                    stv[i * TL + l] += wgt * a_
                                    tvs[i * TL + l] = tv[i * TL + l] + cnext * v_
                                    tvds[i * TL + l] = tvd[i * TL + l] + cnext * a_
                        for l in range(TL):
                            jt = jg * TL + l
                            if jt < NTAN:
                                for i in ti.static(range(n)):
                                    tan[v, jt, i] = tv[i * TL + l] + (hs / 6.0) * stx[i * TL + l]
                                    tan[v, jt, n + i] = tvd[i * TL + l] + (hs / 6.0) * stv[i * TL + l]
                    if ti.static(SPLIT):
                        if needs == 1 and (sbv < 1.0 or endj == 1):
                            # A jump at the sub-step's end: the force's left-hand value joins the peaks,
                            # and at a split also the right-hand one (the next sub-step's plateau).
                            jump_peaks(stats, v, x, xd, k1, e1, ed1, gval, gcval, d0v, cm, b, damp_always, bv, dav, f0)
                            if sbv < 1.0:
                                nxt = next_split(jph, r_, S, sbv)
                                knext, _e, _ed = sub_excitation((ti.cast(r_, ti.f64) + sbv) * inv_S,
                                                                (ti.cast(r_, ti.f64) + 0.5 * (sbv + nxt)) * inv_S, jk,
                                                                delay, km, wcode, wea, web, wra, wph, te_a, te_r,
                                                                te_phi)
                                jump_peaks(stats, v, x, xd, knext, e1, ed1, gval, gcval, d0v, cm, b, damp_always, bv,
                                           dav, f0)
                    sa = sbv
                    if ti.static(SPLIT):
                        if sa < 1.0:
                            sbv = next_split(jph, r_, S, sa)
                k1, e1, ed1 = k1g, e1g, ed1g
                k0, e0, ed0 = k1, e1, ed1
                kk += 1
                if kk % S == 0:
                    bad = 0
                    for i in ti.static(range(n)):
                        if non_finite(x[i]) or non_finite(xd[i]) or ti.abs(x[i]) > bound_x:
                            bad = 1
                    if bad == 1:
                        st = STATUS_DIVERGED
                        kk = NSTEP + 1
            if st == STATUS_OK:
                # The orbit's last step ends on its first sample's phase (5.22), as the ensemble's end sample.
                kz, ez, edz = excitation(0.0, delay, km, wcode, wea, web, wra, wph, te_a, te_r, te_phi)
                if ti.static(SPLIT):
                    kz, ez, edz = sub_excitation(0.0, 0.5 * (next_split(jph, 0, S, 0.0)) * inv_S, jk, delay, km,
                                                 wcode, wea, web, wra, wph, te_a, te_r, te_phi)
                dz = ti.Vector.zero(real, m)
                rz = ti.Vector.zero(real, m)
                dcz = ti.Vector.zero(real, m)
                if ti.static(TR):
                    Fz = ti.Vector.zero(real, m)
                    accz = fext
                    tr_orbit.rhs(accz, 0, 0, x, xd, kz, 0, ez, 0, edz, 0, gval, gcval, d0v, ktv, ctv, cm, bv, dav,
                                 dz, dcz, rz, Fz)
                else:
                    dz, rz, _Fz = forces(x, xd, kz, ez, edz, gval, cm, b, damp_always)
                for mi in ti.static(range(m)):
                    pts = tflag[mi] == 0
                    if ti.static(TR):
                        pts = pts and cprev[mi] >= -b and dcz[mi] >= -b
                    if pts:
                        step_points(stats, v, mi, dprev[mi], rprev[mi], kprev[mi], dz[mi], rz[mi], kz[mi], h, b,
                                    cm[mi], damp_always, f0)
            for i in ti.static(range(n)):
                final[v, i] = x[i]
                final[v, n + i] = xd[i]
            status[v] = st

    return run
