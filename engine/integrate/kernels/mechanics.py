"""Taichi functions shared by the ensemble and shooting kernels: stiffness, TE, mesh forces, docs/model.md (3.6).

The right-hand side of docs/model.md (3.6) in physical coordinates, scaled as in (P12), for one variant: the
trapezoid or sinusoidal stiffness of each half-mesh (docs/model.md (2.4), (2.6)), the TE and its rate (docs/model.md
section 4), the mesh deflections and signed forces with the backlash dead zone (P5-P9) and the accelerations
(diagonal M, twist pairs, sparse G); the contact-interval shares of metrics.py. They are built per kernel shape
and precision, so the loops over meshes, coordinates and G's nonzeros unroll with ``ti.static``. The
ensemble kernel uses the stiffness and interval helpers and the lane-wise right-hand sides of
:func:`rotational_functions` and :func:`translational_functions` (every local an array over lanes); the
shooting kernel uses :func:`mesh_functions` for its rotational orbit and the translational functions.
"""


import math
from functools import cache
from types import SimpleNamespace

import taichi as ti

TWO_PI = 2.0 * math.pi
SPUR_EPS_BETA = 1e-12        # the same spur switch as herringbone.model.stiffness.SPUR_EPS_BETA


@cache
def mesh_force_func(real):
    """The mesh-force law of (P5-P7) as a ``ti.func`` in precision ``real``: (deflection delta, its rate,
    stiffness k, half backlash b, damping c, damp_always) -> F = c delta' + k h(delta), the damper in
    contact only (|delta| > b) unless damp_always != 0. The kernels' one statement of the law (numpy's:
    :func:`herringbone.model.assembly.mesh_force`)."""

    @ti.func
    def mesh_force(d, r, k, b, c, damp_always):
        hval = d - ti.min(ti.max(d, -b), b)          # the dead zone h(delta) of (P5)
        damp = ti.select((damp_always != 0) | (ti.abs(d) > b), c * r, ti.cast(0.0, real))
        return damp + k * hval

    return mesh_force



@cache
def two_flank_force_func(real):
    """The two-flank law of docs/model.md (8.10) as a ``ti.func`` in precision ``real``: (drive and
    coast deflections, their rates, k, b, c, damp_always) -> (F_drive, F_coast). Drive contact
    k (d - b) where d > b, coast contact k (d_c + b) <= 0 where d_c < -b; the damper along the drive
    row everywhere (damp_always != 0) or along the flank in contact. The kernels' one statement of it
    (numpy's: :func:`herringbone.model.mesh_force.two_flank_mesh_force`)."""

    @ti.func
    def two_flank_force(d, dc, r, rc, k, b, c, damp_always):
        zero = ti.cast(0.0, real)
        on_d = d > b
        on_c = dc < -b
        fd = ti.select(on_d, k * (d - b), zero) + ti.select((damp_always != 0) | on_d, c * r, zero)
        fc = ti.select(on_c, k * (dc + b), zero) + ti.select((damp_always == 0) & on_c, c * rc, zero)
        return fd, fc

    return two_flank_force

def mesh_functions(shape, real):
    """The ``ti.func`` helpers of one kernel shape (herringbone.integrate.kernels.rk4.KernelShape) and precision."""
    m = shape.m
    NT = shape.n_terms
    g_cols, g_off, pairs, kind_of = shape.g_cols, shape.g_offsets, shape.pairs, shape.kind_of
    NP = len(pairs)
    is_f32 = real == ti.f32
    EXP_SHIFT, EXP_MASK = (23, 0xFF) if is_f32 else (52, 0x7FF)
    UINT = ti.u32 if is_f32 else ti.u64
    mesh_force = mesh_force_func(real)

    @ti.func
    def non_finite(val):
        # Fast-math lets the compiler assume no NaN, so x != x cannot be trusted: test the exponent bits.
        bits = ti.bit_cast(ti.cast(val, real), UINT)
        return ((bits >> EXP_SHIFT) & EXP_MASK) == EXP_MASK

    @ti.func
    def non_finite64(val):
        bits = ti.bit_cast(ti.cast(val, ti.f64), ti.u64)
        return ((bits >> 52) & 0x7FF) == 0x7FF

    @ti.func
    def wave_ratio(u, code, ea, eb, ratio, phase):
        """k / k_m at mesh position u (mesh periods); herringbone.model.stiffness.Waveform, docs/model.md (2.4)
        and (2.6)."""
        w = u - ti.floor(u)
        res = ti.cast(1.0, ti.f64)
        if code == 0:
            if eb > SPUR_EPS_BETA:
                s = ti.cast(0.0, ti.f64)
                for j in ti.static(range(NT)):
                    wn = w + j
                    s += ti.max(0.0, ti.min(ti.min(wn, eb), ti.min(ea, ea + eb - wn)))
                res = s / (ea * eb)
            else:
                c = ti.cast(0.0, ti.f64)
                for j in ti.static(range(NT)):
                    if w + j < ea:
                        c += 1.0
                res = c / ea
        elif code == 1:
            res = 1.0 + ratio * ti.cos(TWO_PI * w - phase)
        return res

    @ti.func
    def excitation(base, delay, km, wcode, wea, web, wra, wph, te_a, te_r, te_phi):
        """Stiffness (scaled), TE and its rate of every half-mesh at ``base`` mesh periods after the
        start of the current period (u = base - gamma_m, docs/model.md (2.9) and (4.1))."""
        kv = ti.Vector.zero(real, m)
        e = ti.Vector.zero(real, m)
        ed = ti.Vector.zero(real, m)
        for mi in ti.static(range(m)):
            kd = ti.static(kind_of[mi])
            u = base - delay[mi]
            kv[mi] = ti.cast(km[mi] * wave_ratio(u, wcode[kd], wea[kd], web[kd], wra[kd], wph[kd]), real)
        if te_a != 0.0:
            for mi in ti.static(range(m)):
                arg = TWO_PI * (base - delay[mi]) + te_phi
                e[mi] = ti.cast(te_a * ti.sin(arg), real)
                ed[mi] = ti.cast(te_r * ti.cos(arg), real)
        return kv, e, ed

    @ti.func
    def forces(x, xd, kv, e, ed, gval, cm, b, damp_always):
        """delta, its rate and the signed force of every half-mesh (P5-P9), scaled."""
        delta = ti.Vector.zero(real, m)
        rate = ti.Vector.zero(real, m)
        F = ti.Vector.zero(real, m)
        for mi in ti.static(range(m)):
            d = -e[mi]
            r = -ed[mi]
            for j in ti.static(range(len(g_cols[mi]))):
                d += gval[g_off[mi] + j] * x[g_cols[mi][j]]
                r += gval[g_off[mi] + j] * xd[g_cols[mi][j]]
            delta[mi] = d
            rate[mi] = r
            F[mi] = mesh_force(d, r, kv[mi], b, cm[mi], damp_always)
        return delta, rate, F

    @ti.func
    def accel(x, xd, F, minv, fext, gval, kt, ct):
        """q'' of docs/model.md (3.6), scaled: M diagonal, twist springs as pairs, G^T F from the sparse rows."""
        acc = fext
        for p in ti.static(range(NP)):
            i, j = ti.static(pairs[p][0], pairs[p][1])
            f = kt[p] * (x[i] - x[j]) + ct[p] * (xd[i] - xd[j])
            acc[i] -= f
            acc[j] += f
        for mi in ti.static(range(m)):
            for j in ti.static(range(len(g_cols[mi]))):
                acc[g_cols[mi][j]] -= gval[g_off[mi] + j] * F[mi]
        return acc * minv

    @ti.func
    def load(pr: ti.template(), v, off: ti.template(), length: ti.template()):
        out = ti.Vector.zero(real, length)
        for i in ti.static(range(length)):
            out[i] = ti.cast(pr[v, off + i], real)
        return out

    @ti.func
    def interval(d0, d1, b):
        """Shares of a step with |delta| <= b and delta < -b, delta linear in the step (metrics.py).

        Branch-free (selects only), so that it vectorises across lanes."""
        dd = d1 - d0
        flat = dd == 0.0
        dds = ti.select(flat, 1.0, dd)
        tb = ti.min(ti.max((-b - d0) / dds, 0.0), 1.0)
        tu = ti.min(ti.max((b - d0) / dds, 0.0), 1.0)
        back = ti.select(flat, ti.select(d0 < -b, 1.0, 0.0), ti.select(dd > 0.0, tb, 1.0 - tb))
        under = ti.select(flat, ti.select(d0 < b, 1.0, 0.0), ti.select(dd > 0.0, tu, 1.0 - tu))
        return ti.max(under - back, 0.0), back

    @ti.func
    def interval2(d0, d1, c0, c1, b):
        """The two-flank shares of metrics.two_flank_interval_fractions: separation from the drive
        deflection d0 -> d1 less back-side contact from the coast deflection c0 -> c1 (docs/model.md (8.10))."""
        sep_d, back_d = interval(d0, d1, b)
        _sep_c, back_c = interval(c0, c1, b)
        return ti.max(sep_d + back_d - back_c, 0.0), back_c

    @ti.func
    def hermite(d0, r0, d1, r1, hh):
        # D(theta) = d0 + a1 theta + a2 theta^2 + a3 theta^3 over one step, docs/model.md (5.22)
        a1 = hh * r0
        a2 = 3.0 * (d1 - d0) - hh * (2.0 * r0 + r1)
        a3 = 2.0 * (d0 - d1) + hh * (r0 + r1)
        return a1, a2, a3

    @ti.func
    def points_may_move(d0, r0, d1, r1, k0, k1, hh, b, c, kmax_f, kmin_f, bmin_f):
        """Whether a point of :func:`force_points` may reach the Kv extremes kmax_f, kmin_f (and the
        back-side minimum bmin_f), all given as force times h (docs/model.md, after (5.22)). Over the step
        the interpolant's deflection lies within d0 +- (|a1| + |a2| + |a3|) and its rate times h within
        +-(|a1| + 2 |a2| + 3 |a3|), the stiffness between k0 and k1; the dead zone is monotone, so k h(delta)
        lies between the products at the corners, and the damper adds at most c |rate|. That bounds every
        point's force and the step's start force. The margins (1e-9 of the terms' sizes) exceed the
        rounding of the points' own arithmetic by far; anything not finite fails the comparisons (True)."""
        a1, a2, a3 = hermite(d0, r0, d1, r1, hh)
        e_d = ti.abs(a1) + ti.abs(a2) + ti.abs(a3)
        dlo = d0 - e_d
        dhi = d0 + e_d
        # the dead zone h(delta) of (P5) at both ends, in f64 (mesh_force works in the kernel's precision)
        hlo = dlo - ti.min(ti.max(dlo, -b), b)
        hhi = dhi - ti.min(ti.max(dhi, -b), b)
        p1 = k0 * hlo
        p2 = k1 * hlo
        p3 = k0 * hhi
        p4 = k1 * hhi
        fhi = ti.max(ti.max(p1, p2), ti.max(p3, p4)) * hh
        flo = ti.min(ti.min(p1, p2), ti.min(p3, p4)) * hh
        dmp = ti.abs(c) * (ti.abs(a1) + 2.0 * ti.abs(a2) + 3.0 * ti.abs(a3) + ti.abs(hh * r1))
        tol = 1e-9 * ((ti.abs(k0) + ti.abs(k1)) * (ti.abs(d0) + e_d + b) * hh + dmp)
        below_max = fhi + dmp + tol + 1e-9 * ti.abs(kmax_f) < kmax_f
        above_min = flo - dmp - tol - 1e-9 * ti.abs(kmin_f) > kmin_f
        no_back = (dlo - 1e-9 * (ti.abs(d0) + e_d + b) > -b) or (flo - dmp - tol - 1e-9 * ti.abs(bmin_f) > bmin_f)
        return not (below_max and above_min and no_back)

    @ti.func
    def force_points(d0, r0, d1, r1, k0, k1, hh, b, c, damp_always):
        """The force of delta's cubic Hermite interpolant over one step at the three points where its force
        is stationary (two in contact, the damper's in the gap) and where it crosses +b and -b (the contact
        side's), docs/model.md (5.22): (F_1, D_1, ..., F_5, D_5), in f64, the operations of
        metrics.interpolated_force_points. Branch-free, so that it vectorises across lanes."""
        a1, a2, a3 = hermite(d0, r0, d1, r1, hh)
        km = 0.5 * (k0 + k1)
        ch = c / hh
        A = 3.0 * km * a3
        B = 2.0 * km * a2 + 6.0 * ch * a3
        C = km * a1 + 2.0 * ch * a2
        disc = ti.max(B * B - 4.0 * A * C, 0.0)
        qq = -0.5 * (B + ti.select(B >= 0.0, 1.0, -1.0) * ti.sqrt(disc))
        th1 = ti.select(A != 0.0, qq / ti.select(A != 0.0, A, 1.0), 0.0)
        th2 = ti.select(qq != 0.0, C / ti.select(qq != 0.0, qq, 1.0), 0.0)
        th3 = ti.select(a3 != 0.0, -a2 / ti.select(a3 != 0.0, 3.0 * a3, 1.0), 0.0)
        th1 = ti.min(ti.max(th1, 0.0), 1.0)
        th2 = ti.min(ti.max(th2, 0.0), 1.0)
        th3 = ti.min(ti.max(th3, 0.0), 1.0)
        D1 = d0 + th1 * (a1 + th1 * (a2 + th1 * a3))
        D2 = d0 + th2 * (a1 + th2 * (a2 + th2 * a3))
        D3 = d0 + th3 * (a1 + th3 * (a2 + th3 * a3))
        F1 = mesh_force(D1, (a1 + th1 * (2.0 * a2 + 3.0 * th1 * a3)) / hh, k0 + (k1 - k0) * th1, b, c, damp_always)
        F2 = mesh_force(D2, (a1 + th2 * (2.0 * a2 + 3.0 * th2 * a3)) / hh, k0 + (k1 - k0) * th2, b, c, damp_always)
        F3 = mesh_force(D3, (a1 + th3 * (2.0 * a2 + 3.0 * th3 * a3)) / hh, k0 + (k1 - k0) * th3, b, c, damp_always)
        f_start = mesh_force(d0, r0, k0, b, c, damp_always)
        F4, D4 = crossing(d0, d1, a1, a2, a3, b, hh, c, f_start)
        F5, D5 = crossing(d0, d1, a1, a2, a3, -b, hh, c, f_start)
        return F1, D1, F2, D2, F3, D3, F4, D4, F5, D5

    @ti.func
    def crossing(d0, d1, a1, a2, a3, level, hh, c, f_start):
        # Where delta's interpolant crosses ``level`` (+-b): the contact side's force c D_theta / h, one
        # Newton step from the chord's crossing; without a crossing, the step's start (F, d0).
        dd = d1 - d0
        cross = (d0 - level) * (d1 - level) < 0.0
        th = ti.select(cross, (level - d0) / ti.select(dd != 0.0, dd, 1.0), 0.0)
        g = d0 + th * (a1 + th * (a2 + th * a3)) - level
        gs = a1 + th * (2.0 * a2 + 3.0 * th * a3)
        th = ti.select(cross and gs != 0.0, th - g / ti.select(gs != 0.0, gs, 1.0), th)
        th = ti.min(ti.max(th, 0.0), 1.0)
        Dt = (a1 + th * (2.0 * a2 + 3.0 * th * a3)) / hh
        return ti.select(cross, c * Dt, f_start), ti.select(cross, level, d0)

    return SimpleNamespace(mesh_force=mesh_force, interval2=interval2, non_finite=non_finite, non_finite64=non_finite64,
                           wave_ratio=wave_ratio, excitation=excitation, forces=forces, accel=accel, load=load,
                           interval=interval, force_points=force_points,
                           points_may_move=points_may_move)


def translational_functions(shape, real, lanes: int, param_lanes: int):
    """The right-hand side of docs/model.md (8.11) and its variational form, lane-wise ``ti.func`` of
    one translational kernel shape: the one statement of them for the ensemble kernel (variants in
    lanes: ``lanes == param_lanes``) and the shooting kernel (its orbit: one lane; its tangents:
    ``lanes`` vectors of one variant, ``param_lanes == 1``).

    A state coordinate i of lane l is ``x[i * lanes + l]``; a parameter entry j of the lane's variant
    ``p[j * param_lanes + pl]``; the stiffness, TE and TE rate of half-mesh mi are read at
    ``kv[ko + mi * param_lanes + pl]`` (and ``ev``/``eo``, ``rv``/``ro``), so that the ensemble passes
    its stage table with offsets and the shooting kernel its stage vectors.
    """
    m = shape.m
    g_cols, g_off = shape.g_cols, shape.g_offsets
    gc_cols, gc_off = shape.gc_cols, shape.gc_offsets
    kpat = shape.k_entries
    NKE = len(kpat)
    W, PW = lanes, param_lanes
    two_flank = two_flank_force_func(real)

    @ti.func
    def supports(acc: ti.template(), l, pl, xs: ti.template(), xds: ti.template(), ktv: ti.template(),
                 ctv: ti.template()):
        # docs/model.md (8.11): supports and twists as the sparse symmetric K_t, C_t.
        for e in ti.static(range(NKE)):
            i, j = ti.static(kpat[e][0], kpat[e][1])
            acc[i] -= ktv[e * PW + pl] * xs[j * W + l] + ctv[e * PW + pl] * xds[j * W + l]
            if ti.static(i != j):
                acc[j] -= ktv[e * PW + pl] * xs[i * W + l] + ctv[e * PW + pl] * xds[i * W + l]

    @ti.func
    def flank_state(mi: ti.template(), l, pl, xs: ti.template(), xds: ti.template(), ev: ti.template(), eo,
                    rv: ti.template(), ro, gval: ti.template(), gcval: ti.template(), d0v: ti.template()):
        # Half-mesh mi's drive and coast deflections and rates (8.10): each flank along its own row
        # (G, G_coast) with the pin-error offset, less the TE and its rate read at ev[eo + ...],
        # rv[ro + ...].
        d = d0v[mi * PW + pl] - ev[eo + mi * PW + pl]
        r = -rv[ro + mi * PW + pl]
        dc = d
        rc = r
        for j in ti.static(range(len(g_cols[mi]))):
            d += gval[(g_off[mi] + j) * PW + pl] * xs[g_cols[mi][j] * W + l]
            r += gval[(g_off[mi] + j) * PW + pl] * xds[g_cols[mi][j] * W + l]
        for j in ti.static(range(len(gc_cols[mi]))):
            dc += gcval[(gc_off[mi] + j) * PW + pl] * xs[gc_cols[mi][j] * W + l]
            rc += gcval[(gc_off[mi] + j) * PW + pl] * xds[gc_cols[mi][j] * W + l]
        return d, r, dc, rc

    @ti.func
    def rhs(acc: ti.template(), l, pl, xs: ti.template(), xds: ti.template(), kv: ti.template(), ko,
            ev: ti.template(), eo, rv: ti.template(), ro, gval: ti.template(), gcval: ti.template(),
            d0v: ti.template(), ktv: ti.template(), ctv: ti.template(), cm: ti.template(), b: ti.template(),
            da: ti.template(), dcur: ti.template(), dccur: ti.template(), rcur: ti.template(),
            Fcur: ti.template()):
        # The forces of (8.11) into acc (which holds F_ext): supports and twists, then both flanks
        # along their own rows with the pin-error offsets (8.10); the drive and coast deflections, the
        # drive rate and the signed mesh force of each half-mesh into dcur, dccur, rcur, Fcur.
        supports(acc, l, pl, xs, xds, ktv, ctv)
        for mi in ti.static(range(m)):
            d, r, dc, rc = flank_state(mi, l, pl, xs, xds, ev, eo, rv, ro, gval, gcval, d0v)
            fd, fc = two_flank(d, dc, r, rc, kv[ko + mi * PW + pl], b[pl], cm[mi * PW + pl], da[pl])
            dcur[mi * PW + pl] = d
            dccur[mi * PW + pl] = dc
            rcur[mi * PW + pl] = r
            Fcur[mi * PW + pl] = fd + fc
            for j in ti.static(range(len(g_cols[mi]))):
                acc[g_cols[mi][j]] -= gval[(g_off[mi] + j) * PW + pl] * fd
            for j in ti.static(range(len(gc_cols[mi]))):
                acc[gc_cols[mi][j]] -= gcval[(gc_off[mi] + j) * PW + pl] * fc

    @ti.func
    def tangent_rhs(acc: ti.template(), l, pl, vs: ti.template(), vds: ti.template(), kv: ti.template(), ko,
                    on_d: ti.template(), on_c: ti.template(), gval: ti.template(), gcval: ti.template(),
                    ktv: ti.template(), ctv: ti.template(), cm: ti.template(), da: ti.template()):
        # The variational equations of (8.11) at the orbit's stage state: the derivative of (8.10) is
        # k on the flank in contact (on_d: d_drive > b, on_c: d_coast < -b, 1.0 or 0.0), the damper where
        # the law has it; piecewise linear, no saltation terms with mesh_damping: always.
        supports(acc, l, pl, vs, vds, ktv, ctv)
        for mi in ti.static(range(m)):
            dd = ti.cast(0.0, real)
            dr = ti.cast(0.0, real)
            dcd = ti.cast(0.0, real)
            dcr = ti.cast(0.0, real)
            for j in ti.static(range(len(g_cols[mi]))):
                dd += gval[(g_off[mi] + j) * PW + pl] * vs[g_cols[mi][j] * W + l]
                dr += gval[(g_off[mi] + j) * PW + pl] * vds[g_cols[mi][j] * W + l]
            for j in ti.static(range(len(gc_cols[mi]))):
                dcd += gcval[(gc_off[mi] + j) * PW + pl] * vs[gc_cols[mi][j] * W + l]
                dcr += gcval[(gc_off[mi] + j) * PW + pl] * vds[gc_cols[mi][j] * W + l]
            k = kv[ko + mi * PW + pl]
            od = on_d[mi * PW + pl]
            oc = on_c[mi * PW + pl]
            always = da[pl] != 0
            dfd = od * k * dd + ti.select(always | (od > 0.5), cm[mi * PW + pl] * dr, ti.cast(0.0, real))
            dfc = oc * k * dcd + ti.select((da[pl] == 0) & (oc > 0.5), cm[mi * PW + pl] * dcr, ti.cast(0.0, real))
            for j in ti.static(range(len(g_cols[mi]))):
                acc[g_cols[mi][j]] -= gval[(g_off[mi] + j) * PW + pl] * dfd
            for j in ti.static(range(len(gc_cols[mi]))):
                acc[gc_cols[mi][j]] -= gcval[(gc_off[mi] + j) * PW + pl] * dfc

    @ti.func
    def jump_forces(l, pl, xs: ti.template(), xds: ti.template(), kv: ti.template(), ko, ev: ti.template(), eo,
                    rv: ti.template(), ro, gval: ti.template(), gcval: ti.template(), d0v: ti.template(),
                    cm: ti.template(), b: ti.template(), da: ti.template(), Fj: ti.template(), dcj: ti.template()):
        # The signed force F_drive + F_coast of (8.10) and the coast deflection of every half-mesh at one
        # state, with the stiffness read at kv[ko + ...] (a plateau on one side of a spur jump,
        # docs/model.md (5.21)): the one-sided values that join the Kv peaks (5.5) at a jump.
        for mi in ti.static(range(m)):
            d, r, dc, rc = flank_state(mi, l, pl, xs, xds, ev, eo, rv, ro, gval, gcval, d0v)
            fd, fc = two_flank(d, dc, r, rc, kv[ko + mi * PW + pl], b[pl], cm[mi * PW + pl], da[pl])
            Fj[mi] = fd + fc
            dcj[mi] = dc

    return SimpleNamespace(supports=supports, rhs=rhs, tangent_rhs=tangent_rhs, jump_forces=jump_forces)


def rotational_functions(shape, real, lanes: int, param_lanes: int):
    """The right-hand side of docs/model.md (3.6) and its variational form (5.17), lane-wise ``ti.func`` of
    one rotational kernel shape, in the layout of :func:`translational_functions`: a state coordinate i
    of lane l is ``x[i * lanes + l]``, a parameter entry j of the lane's variant ``p[j * param_lanes + pl]``,
    the stiffness, TE and TE rate of half-mesh mi ``kv[ko + mi * param_lanes + pl]`` (``ev``/``eo``,
    ``rv``/``ro``). Twist pairs first, then the meshes in order: the operations of
    :func:`mesh_functions`' ``forces`` and ``accel`` in the same order."""
    m = shape.m
    g_cols, g_off, pairs = shape.g_cols, shape.g_offsets, shape.pairs
    NP = len(pairs)
    W, PW = lanes, param_lanes
    mesh_force = mesh_force_func(real)

    @ti.func
    def twists(acc: ti.template(), l, pl, xs: ti.template(), xds: ti.template(), kt: ti.template(),
               ct: ti.template()):
        # The twist springs and dampers of docs/model.md (3.6) as (i, j) pairs.
        for p in ti.static(range(NP)):
            i, j = ti.static(pairs[p][0], pairs[p][1])
            fp = (kt[p * PW + pl] * (xs[i * W + l] - xs[j * W + l])
                  + ct[p * PW + pl] * (xds[i * W + l] - xds[j * W + l]))
            acc[i] -= fp
            acc[j] += fp

    @ti.func
    def rhs(acc: ti.template(), l, pl, xs: ti.template(), xds: ti.template(), kv: ti.template(), ko,
            ev: ti.template(), eo, rv: ti.template(), ro, gval: ti.template(), kt: ti.template(),
            ct: ti.template(), cm: ti.template(), b: ti.template(), da: ti.template(), dcur: ti.template(),
            rcur: ti.template(), Fcur: ti.template()):
        # The forces of (3.6) into acc (which holds F_ext): twist pairs, then per half-mesh the deflection
        # and its rate along G's row less the TE, the dead zone h(delta) of (P5) and the force law (P5-P7),
        # and G^T F; the deflection, rate and force of each half-mesh into dcur, rcur, Fcur.
        twists(acc, l, pl, xs, xds, kt, ct)
        for mi in ti.static(range(m)):
            d = -ev[eo + mi * PW + pl]
            r = -rv[ro + mi * PW + pl]
            for j in ti.static(range(len(g_cols[mi]))):
                d += gval[(g_off[mi] + j) * PW + pl] * xs[g_cols[mi][j] * W + l]
                r += gval[(g_off[mi] + j) * PW + pl] * xds[g_cols[mi][j] * W + l]
            F = mesh_force(d, r, kv[ko + mi * PW + pl], b[pl], cm[mi * PW + pl], da[pl])
            dcur[mi * PW + pl] = d
            rcur[mi * PW + pl] = r
            Fcur[mi * PW + pl] = F
            for j in ti.static(range(len(g_cols[mi]))):
                acc[g_cols[mi][j]] -= gval[(g_off[mi] + j) * PW + pl] * F

    @ti.func
    def tangent_rhs(acc: ti.template(), l, pl, vs: ti.template(), vds: ti.template(), kv: ti.template(), ko,
                    dcur: ti.template(), gval: ti.template(), kt: ti.template(), ct: ti.template(),
                    cm: ti.template(), b: ti.template(), da: ti.template()):
        # The variational equations (5.17) of (3.6) at the stage's deflections dcur: dh/ddelta = 1 outside
        # the gap, 0 inside; the damper where the law has it.
        twists(acc, l, pl, vs, vds, kt, ct)
        for mi in ti.static(range(m)):
            dd = ti.cast(0.0, real)
            dr = ti.cast(0.0, real)
            for j in ti.static(range(len(g_cols[mi]))):
                dd += gval[(g_off[mi] + j) * PW + pl] * vs[g_cols[mi][j] * W + l]
                dr += gval[(g_off[mi] + j) * PW + pl] * vds[g_cols[mi][j] * W + l]
            outside = ti.abs(dcur[mi * PW + pl]) > b[pl]
            dF = (ti.select((da[pl] != 0) | outside, cm[mi * PW + pl] * dr, ti.cast(0.0, real))
                  + ti.select(outside, kv[ko + mi * PW + pl] * dd, ti.cast(0.0, real)))
            for j in ti.static(range(len(g_cols[mi]))):
                acc[g_cols[mi][j]] -= gval[(g_off[mi] + j) * PW + pl] * dF

    return SimpleNamespace(twists=twists, rhs=rhs, tangent_rhs=tangent_rhs)
