"""Fixed-step RK4 ensemble kernel: one parallel loop over variants, the time loop inside (MODEL.md 3, 5).

Each variant integrates (M3), M q'' + C_t q' + K_t q + G^T F(t) = F_ext, in physical coordinates and the
dimensionless form of (P12) (x = q / b_hat, tau = omega_0 t, exactly as :mod:`engine.reference`), with
its own parameters, and reduces its record window on the fly as :mod:`engine.metrics` defines: nothing
of size O(steps) is stored.

Why physical coordinates and not the reduced basis q = Phi y: M is diagonal and every row of G has at
most three nonzeros, so one right-hand side costs O(meshes) instead of the O(dof^2) of a dense basis
(MODEL.md 3). The rigid coordinate carries no force, so deflections and Kv do not see it; the driver
starts every variant without rigid momentum, and in f32 the projector P is re-applied every mesh period.

The sparsity pattern of G, the twist pairs and the mesh kinds are the same for every variant of one
topology (planetary with N planets and H halves, or pair with H halves); they are compile-time
constants (:class:`KernelShape`), so the inner loops over meshes, coordinates and RK stages are unrolled
with ``ti.static`` and the state lives in local vectors. Every number (speed, backlash, helix angle and
all derived from it, waveform, stiffness, damping, torque, TE, phasing, stagger, step counts) is a
per-variant parameter in an ndarray, so a kernel compiles once per shape and precision, never per batch
size.

Mesh stiffness and TE are evaluated once per distinct stage time: RK4's stages 2 and 3 share the
half-step time, and stage 4 of one step is stage 1 of the next, so two evaluations per step.
"""



from dataclasses import dataclass
from functools import lru_cache

import taichi as ti

from .mechanics import SPUR_EPS_BETA, TWO_PI, mesh_functions  # noqa: F401 - SPUR_EPS_BETA re-exported
STATUS_OK, STATUS_DIVERGED = 0, 1
N_STATS = 9                  # per-mesh running reductions, see STAT_*
(STAT_KV_MAX, STAT_KV_MIN, STAT_KV_SUM, STAT_KV2_SUM, STAT_BACK_KV_MIN, STAT_D_MAX, STAT_D_MIN,
 STAT_SEP_SUM, STAT_BACK_SUM) = range(N_STATS)
BIG = 1e300                  # "no sample yet" for running minima and maxima
# pint columns (per-variant integers)
PI_STEPS, PI_TRANSIENT, PI_RECORD, PI_SERIES_SLOT, PI_DECIMATE = range(5)
N_PINT = 5


@dataclass(frozen=True)
class KernelShape:
    """Compile-time structure shared by all variants of one topology.

    ``g_cols[m]`` lists the coordinates of the nonzeros of G's row m (at most three), ``pairs`` the
    (i, j) coordinates joined by a twist spring and damper, ``kind_of[m]`` the mesh kind index;
    ``n_terms`` the number of tooth-pair terms of the trapezoid sum (extra terms add exact zeros),
    ``harmonics`` and ``subharmonics`` L and Q of the running Fourier sums.
    """

    n: int
    g_cols: tuple[tuple[int, ...], ...]
    pairs: tuple[tuple[int, int], ...]
    kind_of: tuple[int, ...]
    n_kinds: int
    n_terms: int
    harmonics: int
    subharmonics: int
    precision: str = "f64"
    lyapunov: bool = False

    @property
    def m(self) -> int:
        return len(self.g_cols)

    @property
    def g_offsets(self) -> tuple[int, ...]:
        out, o = [], 0
        for cols in self.g_cols:
            out.append(o)
            o += len(cols)
        return tuple(out)

    @property
    def g_nnz(self) -> int:
        return sum(len(c) for c in self.g_cols)


def param_layout(shape: KernelShape) -> dict[str, tuple[int, int]]:
    """Offsets and lengths of the per-variant real parameters (one row of ``pr``), all dimensionless.

    minv: 1/m; fext: F_ext / (b_hat w0^2); gval: G nonzeros; kt, ct: twist pairs / w0^2, / w0;
    km, cm: mean mesh stiffness / w0^2 and mesh damping / w0; delay: gamma_m (mesh periods);
    wave_*: per kind code (0 TW, 1 SW, 2 constant), eps_alpha, eps_beta, ratio r, phase phi_1;
    b: half backlash / b_hat; te_a, te_r: e_a / b_hat and e_a omega_m / (b_hat w0); te_phi: phi_e;
    damp_always: 1 or 0; h: RK4 step in tau; f0: F_0 / (b_hat w0^2); bound_x, bound_d: divergence
    bounds on |x| and |delta| / b_hat; dstat: static deflections / b_hat (harmonics use delta - static);
    proj_w, phi: the projector P x = x - phi (proj_w . x); t_per_tau: 1 / w0 (seconds).
    """
    n, m, nk = shape.n, shape.m, shape.n_kinds
    items = [("minv", n), ("fext", n), ("gval", shape.g_nnz), ("kt", len(shape.pairs)),
             ("ct", len(shape.pairs)), ("km", m), ("cm", m), ("delay", m),
             ("wave_code", nk), ("wave_ea", nk), ("wave_eb", nk), ("wave_ratio", nk), ("wave_phase", nk),
             ("b", 1), ("te_a", 1), ("te_r", 1), ("te_phi", 1), ("damp_always", 1), ("h", 1), ("f0", 1),
             ("bound_x", 1), ("bound_d", 1), ("dstat", m), ("proj_w", n), ("phi", n), ("t_per_tau", 1)]
    out, o = {}, 0
    for name, length in items:
        out[name] = (o, length)
        o += length
    out["_size"] = (o, 0)
    return out


@lru_cache(maxsize=None)
def get_kernel(shape: KernelShape):
    """The compiled-on-first-call kernel for one shape (cached per process)."""
    return _build(shape)


def _build(shape: KernelShape):  # noqa: C901 - one kernel, written out so it unrolls
    n, m, nk = shape.n, shape.m, shape.n_kinds
    real = ti.f32 if shape.precision == "f32" else ti.f64
    is_f32 = shape.precision == "f32"
    LYAP = shape.lyapunov
    LH, QH = shape.harmonics, shape.subharmonics
    pairs = shape.pairs
    lay = param_layout(shape)
    O = {k: v[0] for k, v in lay.items()}
    NP = len(pairs)
    f = mesh_functions(shape, real)
    non_finite, non_finite64, excitation, forces, accel = f.non_finite, f.non_finite64, f.excitation, f.forces, f.accel
    tangent_accel, load, load64, project, interval = f.tangent_accel, f.load, f.load64, f.project, f.interval

    @ti.kernel
    def run(pr: ti.types.ndarray(dtype=ti.f64, ndim=2), pint: ti.types.ndarray(dtype=ti.i32, ndim=2),
            init: ti.types.ndarray(dtype=ti.f64, ndim=2), stats: ti.types.ndarray(dtype=ti.f64, ndim=3),
            harm: ti.types.ndarray(dtype=ti.f64, ndim=2), poinc: ti.types.ndarray(dtype=ti.f64, ndim=4),
            final: ti.types.ndarray(dtype=ti.f64, ndim=2), status: ti.types.ndarray(dtype=ti.i32, ndim=1),
            status_tau: ti.types.ndarray(dtype=ti.f64, ndim=1), lyap: ti.types.ndarray(dtype=ti.f64, ndim=1),
            series: ti.types.ndarray(dtype=ti.f64, ndim=4), ktab: ti.types.ndarray(dtype=ti.f64, ndim=3),
            fold: ti.types.ndarray(dtype=ti.f64, ndim=3)):
        # One variant per task: without it the CPU backend hands each thread >= 512 iterations
        # and a batch of a few hundred variants runs on one core.
        ti.loop_config(block_dim=1)
        for v in range(pr.shape[0]):
            minv = load(pr, v, O["minv"], n)
            fext = load(pr, v, O["fext"], n)
            gval = load(pr, v, O["gval"], shape.g_nnz)
            kt = load(pr, v, O["kt"], max(NP, 1))
            ct = load(pr, v, O["ct"], max(NP, 1))
            km = load64(pr, v, O["km"], m)
            cm = load(pr, v, O["cm"], m)
            delay = load64(pr, v, O["delay"], m)
            wcode = load64(pr, v, O["wave_code"], nk)
            wea = load64(pr, v, O["wave_ea"], nk)
            web = load64(pr, v, O["wave_eb"], nk)
            wra = load64(pr, v, O["wave_ratio"], nk)
            wph = load64(pr, v, O["wave_phase"], nk)
            dstat = load64(pr, v, O["dstat"], m)
            phi = load(pr, v, O["phi"], n)
            pw = load(pr, v, O["proj_w"], n)
            b = ti.cast(pr[v, O["b"]], real)
            b64 = pr[v, O["b"]]
            te_a = pr[v, O["te_a"]]
            te_r = pr[v, O["te_r"]]
            te_phi = pr[v, O["te_phi"]]
            damp_always = ti.cast(pr[v, O["damp_always"]], ti.i32)
            h = ti.cast(pr[v, O["h"]], real)
            h6 = h / ti.cast(6.0, real)
            f0 = pr[v, O["f0"]]
            bound_x = pr[v, O["bound_x"]]
            bound_d = pr[v, O["bound_d"]]
            S = pint[v, PI_STEPS]
            TS = pint[v, PI_TRANSIENT] * S
            NREC = pint[v, PI_RECORD] * S
            slot = pint[v, PI_SERIES_SLOT]
            dec = ti.max(pint[v, PI_DECIMATE], 1)
            n_series = series.shape[1]
            inv_S = 1.0 / ti.cast(S, ti.f64)

            x = ti.Vector.zero(real, n)
            xd = ti.Vector.zero(real, n)
            for i in ti.static(range(n)):
                x[i] = ti.cast(init[v, i], real)
                xd[i] = ti.cast(init[v, n + i], real)
            vx = ti.Vector.zero(real, n)
            vxd = ti.Vector.zero(real, n)
            lsum = ti.cast(0.0, ti.f64)
            ly0 = (pint[v, PI_TRANSIENT] // 2) * S      # tangent starts mid-transient to align first
            if ti.static(LYAP):
                # A fixed, generic start: every coordinate, no rigid content, unit norm.
                for i in ti.static(range(n)):
                    vx[i] = ti.cast(1.0 / (i + 1.0), real)
                vx = project(vx, phi, pw)
                vx = vx / vx.norm()
            # Running Fourier sums, flattened to (variant, ((l Q + q) m + mesh) 2 + re/im): a 2-D index
            # keeps the address arithmetic short after every store (the compiler reloads the strides
            # of an ndarray after each store to it, as it cannot rule out aliasing).
            # The running Fourier sums live in a local array (a stack buffer, dynamically indexed,
            # not unrolled): the compiler knows nothing else writes it, so the accumulation needs no
            # reloads of the ndarray's pointer and strides after every store.
            hacc = ti.Vector.zero(ti.f64, LH * QH * m * 2)
            for j in range(S * (QH * (QH + 1) // 2)):
                for mi in ti.static(range(m)):
                    fold[v, j, mi] = 0.0
            for mi in ti.static(range(m)):
                stats[v, mi, STAT_KV_MAX] = -BIG
                stats[v, mi, STAT_KV_MIN] = BIG
                stats[v, mi, STAT_KV_SUM] = 0.0
                stats[v, mi, STAT_KV2_SUM] = 0.0
                stats[v, mi, STAT_BACK_KV_MIN] = BIG
                stats[v, mi, STAT_D_MAX] = -BIG
                stats[v, mi, STAT_D_MIN] = BIG
                stats[v, mi, STAT_SEP_SUM] = 0.0
                stats[v, mi, STAT_BACK_SUM] = 0.0
            st = STATUS_OK
            st_tau = ti.cast(0.0, ti.f64)
            d_prev = ti.Vector.zero(ti.f64, m)

            # One copy of the stage code in a dynamic loop over the four RK4 stages (and one of the
            # excitation) keeps the cold compile under 30 s; the meshes and coordinates stay unrolled.
            k0 = ti.Vector.zero(real, m)
            e0 = ti.Vector.zero(real, m)
            ed0 = ti.Vector.zero(real, m)
            kh, eh, edh = k0, e0, ed0
            k1, e1, ed1 = k0, e0, ed0
            kk = 0
            # Stiffness and TE depend only on the position within the current mesh period, and the
            # stage times of every step fall on the 2 S + 1 points (r + c) / S, c in {0, 1/2, 1}, of
            # one period: tabulate them once per variant (row t = 2 r + 2 c) and look them up. Only
            # the position within the current mesh period matters (k and e have period T_m):
            # kk = p S + r gives u = (r + c) / S - gamma exactly at the period starts, so a spur jump
            # there is always taken from the right and u keeps full precision.
            has_te = te_a != 0.0
            for t in range(2 * S + 1):
                kv_, e_, ed_ = excitation(ti.cast(t, ti.f64) * 0.5 * inv_S, delay, km, wcode, wea, web, wra, wph,
                                          te_a, te_r, te_phi)
                for mi in ti.static(range(m)):
                    ktab[v, t, mi] = ti.cast(kv_[mi], ti.f64)
                    ktab[v, t, m + mi] = ti.cast(e_[mi], ti.f64)
                    ktab[v, t, 2 * m + mi] = ti.cast(ed_[mi], ti.f64)
            for mi in ti.static(range(m)):
                k0[mi] = ti.cast(ktab[v, 0, mi], real)
                e0[mi] = ti.cast(ktab[v, 0, m + mi], real)
                ed0[mi] = ti.cast(ktab[v, 0, 2 * m + mi], real)
            while kk < TS + NREC:
                rk = kk - TS
                t1 = 2 * (kk % S)
                for mi in ti.static(range(m)):
                    kh[mi] = ti.cast(ktab[v, t1 + 1, mi], real)
                    k1[mi] = ti.cast(ktab[v, t1 + 2, mi], real)
                if has_te:
                    for mi in ti.static(range(m)):
                        eh[mi] = ti.cast(ktab[v, t1 + 1, m + mi], real)
                        e1[mi] = ti.cast(ktab[v, t1 + 2, m + mi], real)
                        edh[mi] = ti.cast(ktab[v, t1 + 1, 2 * m + mi], real)
                        ed1[mi] = ti.cast(ktab[v, t1 + 2, 2 * m + mi], real)
                xs = x
                xds = xd
                sum_x = ti.Vector.zero(real, n)
                sum_v = ti.Vector.zero(real, n)
                vxs = vx
                vxds = vxd
                sum_tx = ti.Vector.zero(real, n)
                sum_tv = ti.Vector.zero(real, n)
                for stage in range(4):
                    ks, es, eds = kh, eh, edh
                    if stage == 0:
                        ks, es, eds = k0, e0, ed0
                    elif stage == 3:
                        ks, es, eds = k1, e1, ed1
                    d1, r1, F1 = forces(xs, xds, ks, es, eds, gval, cm, b, damp_always)
                    if stage == 0 and rk >= 0:
                        if rk >= 0:
                            # Reductions over samples at the start of every record step (engine.metrics).
                            for mi in ti.static(range(m)):
                                kv = ti.cast(F1[mi], ti.f64) / f0
                                dm = ti.cast(d1[mi], ti.f64)
                                stats[v, mi, STAT_KV_MAX] = ti.max(stats[v, mi, STAT_KV_MAX], kv)
                                stats[v, mi, STAT_KV_MIN] = ti.min(stats[v, mi, STAT_KV_MIN], kv)
                                stats[v, mi, STAT_KV_SUM] += kv
                                stats[v, mi, STAT_KV2_SUM] += kv * kv
                                if dm < -b64:
                                    stats[v, mi, STAT_BACK_KV_MIN] = ti.min(stats[v, mi, STAT_BACK_KV_MIN], kv)
                                stats[v, mi, STAT_D_MAX] = ti.max(stats[v, mi, STAT_D_MAX], dm)
                                stats[v, mi, STAT_D_MIN] = ti.min(stats[v, mi, STAT_D_MIN], dm)
                                if rk > 0:
                                    sp, bk = interval(d_prev[mi], dm, b64)
                                    stats[v, mi, STAT_SEP_SUM] += sp
                                    stats[v, mi, STAT_BACK_SUM] += bk
                                d_prev[mi] = dm
                            # Single-sided DFT at l f_m / q, folded: the phasor of sample rk depends only on
                            # rk mod q S, so each q keeps the running sums of delta - static per residue
                            # (Q per mesh and sample instead of L Q complex products); the DFT of the
                            # folded sums is taken once, after the time loop.
                            for qi in ti.static(range(QH)):
                                frow = S * (qi * (qi + 1) // 2) + rk % ((qi + 1) * S)
                                for mi in ti.static(range(m)):
                                    fold[v, frow, mi] += ti.cast(d1[mi], ti.f64) - dstat[mi]
                            if rk > 0 and rk % S == 0:
                                j = rk // S - 1
                                for mi in ti.static(range(m)):
                                    poinc[v, j, mi, 0] = ti.cast(d1[mi], ti.f64)
                                    poinc[v, j, mi, 1] = ti.cast(r1[mi], ti.f64)
                            if slot >= 0 and rk % dec == 0 and rk // dec < n_series:
                                for mi in ti.static(range(m)):
                                    series[slot, rk // dec, mi, 0] = ti.cast(d1[mi], ti.f64)
                                    series[slot, rk // dec, mi, 1] = ti.cast(F1[mi], ti.f64) / f0
                    acc = accel(xs, xds, F1, minv, fext, gval, kt, ct)
                    wgt = ti.cast(ti.select((stage == 0) | (stage == 3), 1.0, 2.0), real)
                    sum_x += wgt * xds
                    sum_v += wgt * acc
                    cnext = ti.cast(ti.select(stage == 2, 1.0, 0.5), real) * h
                    if ti.static(LYAP):
                        if kk >= ly0:
                            tacc = tangent_accel(vxs, vxds, d1, ks, minv, gval, kt, ct, cm, b, damp_always)
                            sum_tx += wgt * vxds
                            sum_tv += wgt * tacc
                            vxs_new = vx + cnext * vxds
                            vxds = vxd + cnext * tacc
                            vxs = vxs_new
                    xs_new = x + cnext * xds
                    xds = xd + cnext * acc
                    xs = xs_new
                x = x + h6 * sum_x
                xd = xd + h6 * sum_v
                if ti.static(LYAP):
                    if kk >= ly0:
                        vx = vx + h6 * sum_tx
                        vxd = vxd + h6 * sum_tv
                k0, e0, ed0 = k1, e1, ed1
                kk += 1
                if kk % S == 0:
                    if ti.static(is_f32):
                        # Rounding of F_ext . phi would drift the rigid coordinate as t^2 (MODEL.md 3).
                        x = project(x, phi, pw)
                        xd = project(xd, phi, pw)
                    bad = 0
                    for i in ti.static(range(n)):
                        if non_finite(x[i]) or non_finite(xd[i]) or ti.abs(ti.cast(x[i], ti.f64)) > bound_x:
                            bad = 1
                    if bad == 1:
                        st = STATUS_DIVERGED
                        st_tau = ti.cast(kk, ti.f64) * ti.cast(h, ti.f64)
                        kk = TS + NREC + 1          # leave the time loop
                    if ti.static(LYAP):
                        if kk > ly0 and kk <= TS + NREC:
                            vx = project(vx, phi, pw)
                            vxd = project(vxd, phi, pw)
                            nrm = ti.sqrt(ti.cast(vx.dot(vx) + vxd.dot(vxd), ti.f64))
                            if kk > TS:
                                lsum += ti.log(nrm)
                            vx = vx / ti.cast(nrm, real)
                            vxd = vxd / ti.cast(nrm, real)
            if st == STATUS_OK:
                dE, rE, FE = forces(x, xd, k0, e0, ed0, gval, cm, b, damp_always)
                jl = NREC // S - 1
                for mi in ti.static(range(m)):
                    dm = ti.cast(dE[mi], ti.f64)
                    if NREC > 0:
                        sp, bk = interval(d_prev[mi], dm, b64)
                        stats[v, mi, STAT_SEP_SUM] += sp
                        stats[v, mi, STAT_BACK_SUM] += bk
                        poinc[v, jl, mi, 0] = dm
                        poinc[v, jl, mi, 1] = ti.cast(rE[mi], ti.f64)
                    if ti.abs(dm) > bound_d or non_finite64(dm):
                        st = STATUS_DIVERGED
                        st_tau = ti.cast(TS + NREC, ti.f64) * ti.cast(h, ti.f64)
                for mi in ti.static(range(m)):
                    if stats[v, mi, STAT_D_MAX] > bound_d or stats[v, mi, STAT_D_MIN] < -bound_d:
                        st = STATUS_DIVERGED
                        st_tau = ti.cast(TS + NREC, ti.f64) * ti.cast(h, ti.f64)
            # The DFT of the folded sums: base phasor exact per residue r of q S, powers by product.
            for qi in range(QH):
                qS = (qi + 1) * S
                r0 = S * (qi * (qi + 1) // 2)
                for r in range(qS):
                    fv = ti.Vector.zero(ti.f64, m)
                    for mi in ti.static(range(m)):
                        fv[mi] = fold[v, r0 + r, mi]
                    ang = -TWO_PI * ti.cast(r, ti.f64) / ti.cast(qS, ti.f64)
                    zr = ti.cos(ang)
                    zi = ti.sin(ang)
                    pr_ = zr
                    pi_ = zi
                    for li in range(LH):
                        row = (li * QH + qi) * (2 * m)
                        for mi in ti.static(range(m)):
                            hacc[row + 2 * mi] += fv[mi] * pr_
                            hacc[row + 2 * mi + 1] += fv[mi] * pi_
                        tmp = pr_ * zr - pi_ * zi
                        pi_ = pr_ * zi + pi_ * zr
                        pr_ = tmp
            for j in range(LH * QH * m * 2):
                harm[v, j] = hacc[j]
            for i in ti.static(range(n)):
                final[v, i] = ti.cast(x[i], ti.f64)
                final[v, n + i] = ti.cast(xd[i], ti.f64)
            status[v] = st
            status_tau[v] = st_tau
            lyap[v] = lsum

    return run
