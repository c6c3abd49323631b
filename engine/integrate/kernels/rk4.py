"""Fixed-step RK4 ensemble kernel: variants in SIMD lanes, one parallel loop, the time loop inside
(docs/model.md sections 3 and 5).

Each variant integrates docs/model.md (3.6), M q'' + C_t q' + K_t q + G^T F(t) = F_ext, in physical coordinates and the
dimensionless form of (P12) (x = q / b_hat, tau = omega_0 t, exactly as :mod:`herringbone.integrate.reference`), with
its own parameters, and reduces its record window on the fly as :mod:`herringbone.integrate.metrics` defines: nothing
of size O(steps) is stored per variant.

Why physical coordinates and not the reduced basis q = Phi y: M is diagonal and every row of G has at
most three nonzeros, so one right-hand side costs O(meshes) instead of the O(dof^2) of a dense basis
(docs/model.md section 3). The rigid coordinate carries no force, so deflections and Kv do not see it; the driver
starts every variant without rigid momentum, and in f32 the projector P is re-applied every mesh period.

The translational model (docs/model.md section 8, "Time integration") runs through the same kernel,
its additions behind ``ti.static`` switches on :class:`KernelShape` fields that are empty for the
rotational model (whose compiled code is unchanged by them): rows of G and G_coast with up to ten
nonzeros and the two-flank law (8.10) with the pin-error offsets delta0, K_t and C_t by their nonzero
entries (supports and twists), the projector with every rigid-body mode in f32, and the running
reductions of (8.14), (8.19)-(8.22) in a row of ``tout`` per variant. M must be diagonal there too.

Lanes. The driver packs variants that share their step counts (steps per period S, transient and
record periods) into packs of :func:`lanes_for` variants (f64: 4 with AVX2, 8 with AVX-512, one vector
register, :func:`host_lanes`; twice as many in f32); a pack
is integrated by one thread, each variant in its own lane: every local is an array indexed
``c * lanes + lane`` and the arithmetic of a right-hand side is one
loop over the lanes, which the compiler turns into packed (AVX) instructions. The lanes never mix: every
lane does exactly the operations a lone variant would, so results do not depend on which variants share
a pack, and a diverging lane is flagged (its state reset to zero, its results discarded) while the
others go on.

Work arrays per thread, not per variant. The parallel loop runs over worker slots, one per thread, and
each slot takes the next pack from a shared counter; its stiffness/TE table of one mesh period and its
folded Fourier sums live in the slot's rows of two work arrays, reused pack after pack. Per variant the
kernel keeps only its parameters, state, reductions, Poincare points and harmonics.

The sparsity pattern of G, the twist pairs and the mesh kinds are the same for every variant of one
topology (planetary with N planets and H halves, or pair with H halves); they are compile-time
constants (:class:`KernelShape`), so the loops over meshes and coordinates are unrolled with
``ti.static``. Every number (speed, backlash, helix angle and all derived from it, waveform, stiffness,
damping, torque, TE, phasing, stagger, step counts) is a per-variant parameter in an ndarray, so a
kernel compiles once per shape and precision, never per batch size.

Mesh stiffness and TE are evaluated once per distinct stage time: RK4's stages 2 and 3 share the
half-step time, and stage 4 of one step is stage 1 of the next, so two table rows per step.

Spur shapes (``split_jumps``) split a step that contains stiffness jumps into RK4 sub-steps between them
(docs/model.md (5.21)): the stage loop runs four more stages per sub-step, each sub-step with its own
plateau computed on the fly; the samples stay on the grid, and the one-sided forces at the jumps join the
Kv peaks. Other shapes compile without this code.

The kernel body reads as the algorithm: per pack the setup (lane clocks, parameters, spur jump positions,
the stiffness table, empty reductions), then per step the stages (right-hand side and RK4 stage of every
lane, sub-steps at spur jumps) and the reductions of the step's sample, and the outputs after the time
loop. Each job is a lane-wise ``ti.func`` (inlined by Taichi, so the compiled code does the operations
the written-out body did, in the same order); the right-hand sides are those of
:mod:`herringbone.integrate.kernels.mechanics`.
"""



import os
from dataclasses import dataclass
from functools import cache

import taichi as ti

from herringbone.integrate.jumps import JUMP_TOL
from herringbone.integrate.kernels.mechanics import (  # noqa: F401 - SPUR_EPS_BETA re-exported
    SPUR_EPS_BETA,
    TWO_PI,
    mesh_functions,
    rotational_functions,
    translational_functions,
)

STATUS_OK, STATUS_DIVERGED = 0, 1
LANE_CHOICES = (1, 2, 4, 8)
LANES_ENV = "HERRINGBONE_LANES"


def host_lanes(flags: set[str] | None = None) -> int:
    """f64 variants per pack for this host: ``HERRINGBONE_LANES`` if set (1, 2, 4 or 8), else from the
    CPU's vector width: 8 with AVX-512 (one 512-bit register), otherwise 4 (one 256-bit AVX2 register).

    Measured on an AMD EPYC (Zen 3, AVX2, bench/lanes.py --widths): 8 lanes ran 2.3x slower than 4
    (two registers per operation, spills) and took many times longer to compile; 4 and 8 lanes give
    bit-identical results, so the automatic choice is one of them. 1 and 2 lanes (for measurements
    only) differ from them at round-off: with so few lanes LLVM vectorises across the operations of a
    variant instead of across lanes, and fast-math lets it reorder those sums."""
    env = os.environ.get(LANES_ENV, "").strip()
    if env:
        if not env.isdigit() or int(env) not in LANE_CHOICES:
            raise ValueError(f"{LANES_ENV} must be one of {', '.join(map(str, LANE_CHOICES))}, got {env!r}")
        return int(env)
    if flags is None:
        flags = set()
        try:
            with open("/proc/cpuinfo") as fh:
                for line in fh:
                    if line.startswith("flags"):
                        flags = set(line.split(":", 1)[1].split())
                        break
        except OSError:
            pass
    return 8 if "avx512f" in flags else 4


LANES = host_lanes()         # variants per pack in f64 (chosen once per process)


TRANSLATIONAL_LANES = 1       # f64 lanes of the translational kernel unless HERRINGBONE_LANES is set


def lanes_for(precision: str, translational: bool = False) -> int:
    """Variants per pack: LANES in f64, twice as many in f32 (the same register width).

    The translational kernel packs TRANSLATIONAL_LANES (twice as many in f32) on every host unless
    ``HERRINGBONE_LANES`` says otherwise: its state (about 23 coordinates, six copies of them per lane
    in RK4) and its stage table (9 numbers per half-mesh and lane) no longer fit the registers with four
    lanes, and the spilled code ran 3.3-5.6x slower than one lane on an AMD EPYC (Zen 3, 1024 variants of
    the paper's set, bench/throughput.py), where the rotational kernel gains from four."""
    lanes = LANES if not translational or os.environ.get(LANES_ENV, "").strip() else TRANSLATIONAL_LANES
    return 2 * lanes if precision == "f32" else lanes


def shape_lanes(shape) -> int:
    """Variants per pack of a kernel shape (:func:`lanes_for` of its precision and model)."""
    return lanes_for(shape.precision, bool(getattr(shape, "translational", False)))
N_STATS = 10                 # per-mesh running reductions, see STAT_*
(STAT_KV_MAX, STAT_KV_MIN, STAT_KV_SUM, STAT_KV2_SUM, STAT_BACK_KV_MIN, STAT_D_MAX, STAT_D_MIN,
 STAT_SEP_SUM, STAT_BACK_SUM, STAT_POINT_STEPS) = range(N_STATS)
# STAT_POINT_STEPS counts the record steps whose interpolated points (docs/model.md (5.22)) the kernel
# evaluated for the lane's pack and mesh (the work done; bench/throughput.py counts FLOPs with it).
BIG = 1e300                  # "no sample yet" for running minima and maxima
# pint columns (per-variant integers; a pack's lanes share the first three and the decimation)
PI_STEPS, PI_TRANSIENT, PI_RECORD, PI_SERIES_SLOT, PI_DECIMATE = range(5)
N_PINT = 5
# lint columns (per lane of a pack): output row of the lane's variant (-1: a padding lane), series slot,
# steps per period, transient and record periods
LI_ROW, LI_SERIES, LI_STEPS, LI_TRANSIENT, LI_RECORD = range(5)
N_LINT = 5


@dataclass(frozen=True)
class KernelShape:
    """Compile-time structure shared by all variants of one topology.

    ``g_cols[m]`` lists the coordinates of the nonzeros of G's row m (any number: three in the
    rotational model, up to ten in the translational one), ``pairs`` the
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
    # The translational model (docs/model.md section 8); every field below is empty for the rotational
    # one, whose kernel is then the code it always was (each addition sits behind ti.static).
    translational: bool = False
    gc_cols: tuple[tuple[int, ...], ...] = ()        # coast-flank rows of G_coast, as g_cols
    k_entries: tuple[tuple[int, int], ...] = ()      # (i <= j) nonzeros of K_t or C_t (symmetric)
    sup_cols: tuple[tuple[int, ...], ...] = ()       # per elastic support, the nonzeros of its row
    bearing_pairs: tuple[tuple[int, int], ...] = ()  # support indices whose resultant is a bearing load
    groups: tuple[tuple[int, ...], ...] = ()         # half-meshes of one planet and kind (8.14)
    orbit: tuple[int, ...] = ()                      # (sun_x, sun_y) coordinates, or ()
    axial: tuple[int, ...] = ()                      # axial coordinates
    n_rigid: int = 1                                 # rigid-body modes removed in f32
    split_jumps: bool = False     # spur stiffness jumps: steps containing them are split, docs/model.md (5.21)
    # Evaluate the interpolated points of (5.22) at every record step, also where they cannot move an
    # extreme (the same results; tests compare the two kernels bit for bit).
    every_point: bool = False

    @property
    def m(self) -> int:
        return len(self.g_cols)

    @property
    def gc_offsets(self) -> tuple[int, ...]:
        out, o = [], 0
        for cols in self.gc_cols:
            out.append(o)
            o += len(cols)
        return tuple(out)

    @property
    def sup_offsets(self) -> tuple[int, ...]:
        out, o = [], 0
        for cols in self.sup_cols:
            out.append(o)
            o += len(cols)
        return tuple(out)

    @property
    def tout_layout(self) -> dict[str, tuple[int, int]]:
        """Offsets and lengths of the translational running reductions (one row of ``tout``): the
        maximum of each planet group's summed Kv, of each support's |F| and each bearing pair's F^2
        (scaled), of the sun's x^2 + y^2, and the maxima and minima of the axial coordinates."""
        items = [("group", len(self.groups)), ("sup", len(self.sup_cols)), ("bear", len(self.bearing_pairs)),
                 ("orbit", 1 if self.orbit else 0), ("ax_max", len(self.axial)), ("ax_min", len(self.axial))]
        out, o = {}, 0
        for name, ln in items:
            out[name] = (o, ln)
            o += ln
        out["_size"] = (o, 0)
        return out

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
             ("bound_x", 1), ("bound_d", 1), ("dstat", m), ("proj_w", shape.n_rigid * n),
             ("phi", shape.n_rigid * n), ("t_per_tau", 1)]
    if shape.translational:
        # gcval: G_coast nonzeros; d0: delta0 / b_hat; ktv, ctv: K_t, C_t entries / w0^2, / w0; per
        # support the row's nonzeros, k / w0^2, c / w0 and its constant stretch / b_hat.
        ns = len(shape.sup_cols)
        items += [("gcval", sum(len(c) for c in shape.gc_cols)), ("d0", m), ("ktv", len(shape.k_entries)),
                  ("ctv", len(shape.k_entries)), ("sup_g", sum(len(c) for c in shape.sup_cols)),
                  ("sup_k", ns), ("sup_c", ns), ("sup_s0", ns)]
    out, o = {}, 0
    for name, length in items:
        out[name] = (o, length)
        o += length
    out["_size"] = (o, 0)
    return out


@cache
def get_kernel(shape: KernelShape):
    """The compiled-on-first-call kernel for one shape (cached per process)."""
    return _build(shape)


def _build(shape: KernelShape):  # noqa: C901 - one kernel, written out so it unrolls
    n, m, nk = shape.n, shape.m, shape.n_kinds
    real = ti.f32 if shape.precision == "f32" else ti.f64
    is_f32 = shape.precision == "f32"
    LYAP = shape.lyapunov
    SPLIT = shape.split_jumps
    NJ = 2 * m                 # jump candidates per lane: two per half-mesh (docs/model.md (5.21))
    LH, QH = shape.harmonics, shape.subharmonics
    W = shape_lanes(shape)
    MW = m * W                 # one number per half-mesh and lane
    NS = N_STATS
    pairs = shape.pairs
    NP = len(pairs)
    NPB = max(NP, 1)
    NNZ = shape.g_nnz
    g_cols, g_off, kind_of = shape.g_cols, shape.g_offsets, shape.kind_of
    lay = param_layout(shape)
    O = {k: v[0] for k, v in lay.items()}
    f = mesh_functions(shape, real)
    non_finite, non_finite64, wave_ratio, interval = f.non_finite, f.non_finite64, f.wave_ratio, f.interval
    mesh_force = f.mesh_force
    force_points = f.force_points
    points_may_move = f.points_may_move
    interval2 = f.interval2
    # Translational model (docs/model.md section 8): compile-time patterns, empty for the rotational one.
    TR = shape.translational
    if TR and LYAP:
        raise ValueError("the Lyapunov tangent is not available for the translational model")
    # The translational right-hand side, shared with the shooting kernel (variants in lanes)
    trf = translational_functions(shape, real, W, W) if TR else None
    tr_rhs = trf.rhs if TR else None
    tr_jump_forces = trf.jump_forces if TR else None
    # The rotational one (docs/model.md (3.6) and its variational form), lane-wise as well
    rot = rotational_functions(shape, real, W, W)
    rot_rhs, rot_tangent = rot.rhs, rot.tangent_rhs
    gc_cols = shape.gc_cols
    kpat = shape.k_entries
    NKE = len(kpat)
    sup_cols, sup_off = shape.sup_cols, shape.sup_offsets
    NSUP = len(sup_cols)
    bpairs = shape.bearing_pairs
    groups = shape.groups
    orbit, axial = shape.orbit, shape.axial
    NRIG = shape.n_rigid
    TL = {k: v[0] for k, v in shape.tout_layout.items()}
    NTO = shape.tout_layout["_size"][0]
    NTOB = max(NTO, 1)
    NGC_T = sum(len(c) for c in gc_cols)
    NSG_T = sum(len(c) for c in sup_cols)
    NGC = max(NGC_T, 1)
    NSG = max(NSG_T, 1)

    MW = m * W
    # The parameters the stiffness/TE table is made of (with the steps per period).
    TABLE_KEY = tuple(O["km"] + i for i in range(m)) + tuple(
        O[name] + i for name, ln in (("delay", m), ("wave_code", nk), ("wave_ea", nk), ("wave_eb", nk),
                                     ("wave_ratio", nk), ("wave_phase", nk), ("te_a", 1), ("te_r", 1),
                                     ("te_phi", 1)) for i in range(ln))
    NKEY = len(TABLE_KEY)

    @ti.func
    def advance(acc, l, wgt, hc, minv: ti.template(), y: ti.template(), yd: ti.template(), ys: ti.template(),
                yds: ti.template(), sy: ti.template(), syd: ti.template()):
        # One RK4 stage of lane l: its share of the weighted sums, and the state for the next stage
        # (acc holds the stage's forces; dividing by the diagonal mass here is M^-1 of docs/model.md (3.6)).
        for i in ti.static(range(n)):
            a = acc[i] * minv[i * W + l]
            v_ = yds[i * W + l]
            sy[i * W + l] += wgt * v_
            syd[i * W + l] += wgt * a
            ys[i * W + l] = y[i * W + l] + hc * v_
            yds[i * W + l] = yd[i * W + l] + hc * a

    @ti.func
    def projectn(x: ti.template(), xd: ti.template(), pw: ti.template(), phi: ti.template(), l):
        # P of docs/model.md (8.12) with NRIG rigid-body modes: every mode's content taken out at once.
        s1 = ti.Vector.zero(real, NRIG)
        s2 = ti.Vector.zero(real, NRIG)
        for k in ti.static(range(NRIG)):
            for i in ti.static(range(n)):
                s1[k] += pw[(k * n + i) * W + l] * x[i * W + l]
                s2[k] += pw[(k * n + i) * W + l] * xd[i * W + l]
        for k in ti.static(range(NRIG)):
            for i in ti.static(range(n)):
                x[i * W + l] -= phi[(k * n + i) * W + l] * s1[k]
                xd[i * W + l] -= phi[(k * n + i) * W + l] * s2[k]
    @ti.func
    def next_split(jph: ti.template(), l, r, S, a):
        # The next jump after a within step r of S (a fraction of the step), 1.0 if none: the repeated
        # minimum of herringbone.integrate.jumps.step_splits, in the same operations.
        nb = ti.cast(1.0, ti.f64)
        for j in ti.static(range(NJ)):
            pos = jph[j * W + l] * ti.cast(S, ti.f64) - ti.cast(r, ti.f64)
            if pos > a + JUMP_TOL and pos < 1.0 - JUMP_TOL:
                nb = ti.min(nb, pos)
        return nb

    @ti.func
    def peak_update(sts: ti.template(), c, F, d, b, f0):
        # Kv peaks of mesh-lane c with one more value (docs/model.md (5.5)); back-side minimum where d < -b.
        kv = ti.cast(F, ti.f64) / f0
        sts[STAT_KV_MAX * MW + c] = ti.max(sts[STAT_KV_MAX * MW + c], kv)
        sts[STAT_KV_MIN * MW + c] = ti.min(sts[STAT_KV_MIN * MW + c], kv)
        if d < -b:
            sts[STAT_BACK_KV_MIN * MW + c] = ti.min(sts[STAT_BACK_KV_MIN * MW + c], kv)

    @ti.func
    def step_flags(jph: ti.template(), l, r, S):
        # (a jump on the step's end, a jump just after its start): herringbone.integrate.jumps.step_cuts.
        end = 0
        start = 0
        Sf = ti.cast(S, ti.f64)
        for j in ti.static(range(NJ)):
            pos = jph[j * W + l] * Sf - ti.cast(r, ti.f64)
            if jph[j * W + l] >= 0.0:
                if ti.abs(pos - 1.0) <= JUMP_TOL or ti.abs(pos + Sf - 1.0) <= JUMP_TOL:
                    end = 1
                if pos > 0.0 and pos <= JUMP_TOL:
                    start = 1
        return end, start

    @ti.func
    def fill_substep(pr: ti.template(), g, l, r, S, a, bnd, jkind: ti.template(), kb: ti.template()):
        # Stiffness, TE and TE rate at the three stage points of the sub-step [a, bnd] of step r (the
        # layout of kb): a jumping kind keeps its plateau (read at the midpoint), the others and the TE
        # are read at each point.
        inv_s = 1.0 / ti.cast(S, ti.f64)
        rf = ti.cast(r, ti.f64)
        mid = (rf + 0.5 * (a + bnd)) * inv_s
        te_a = pr[g, O["te_a"], l]
        for q in ti.static(range(3)):
            base = mid
            if ti.static(q == 0):
                base = (rf + a) * inv_s
            if ti.static(q == 2):
                base = (rf + bnd) * inv_s
            for mi in ti.static(range(m)):
                kd = ti.static(kind_of[mi])
                dl = pr[g, O["delay"] + mi, l]
                kbase = ti.select(jkind[kd * W + l] != 0, mid, base)
                kb[q * 3 * MW + mi * W + l] = ti.cast(pr[g, O["km"] + mi, l] * wave_ratio(
                    kbase - dl, pr[g, O["wave_code"] + kd, l], pr[g, O["wave_ea"] + kd, l],
                    pr[g, O["wave_eb"] + kd, l], pr[g, O["wave_ratio"] + kd, l],
                    pr[g, O["wave_phase"] + kd, l]), real)
                e_ = ti.cast(0.0, real)
                ed_ = ti.cast(0.0, real)
                if te_a != 0.0:
                    arg = TWO_PI * (base - dl) + pr[g, O["te_phi"], l]
                    e_ = ti.cast(te_a * ti.sin(arg), real)
                    ed_ = ti.cast(pr[g, O["te_r"], l] * ti.cos(arg), real)
                kb[q * 3 * MW + MW + mi * W + l] = e_
                kb[q * 3 * MW + 2 * MW + mi * W + l] = ed_

    # ------------------------------------------------------------------ per pack: setup
    @ti.func
    def lane_clocks(lint: ti.template(), g, Sl: ti.template(), TSl: ti.template(), NRl: ti.template(),
                    ENDl: ti.template(), ly0l: ti.template(), rowl: ti.template(), serl: ti.template()):
        # Step counts per lane (docs/model.md (5.1)-(5.4)): lanes of one pack may differ in steps per
        # period, transient and record window; the time loop runs to the longest, and each lane reduces
        # its own window. Returns (any lane keeps a time series, the largest S, the last step, one S for
        # all lanes: table rows shared, one S, transient and record: one clock).
        has_series = 0
        Smax = 1
        max_end = 0
        for l in range(W):
            rowl[l] = lint[g, l, LI_ROW]
            serl[l] = lint[g, l, LI_SERIES]
            if serl[l] >= 0:
                has_series = 1
            Sl[l] = lint[g, l, LI_STEPS]
            TSl[l] = lint[g, l, LI_TRANSIENT] * Sl[l]
            NRl[l] = lint[g, l, LI_RECORD] * Sl[l]
            ENDl[l] = TSl[l] + NRl[l]
            ly0l[l] = (lint[g, l, LI_TRANSIENT] // 2) * Sl[l]   # tangent starts mid-transient
            Smax = ti.max(Smax, Sl[l])
            max_end = ti.max(max_end, ENDl[l])
        uni_s = 1
        uni = 1
        for l in range(W):
            if Sl[l] != Sl[0]:
                uni_s = 0
            if Sl[l] != Sl[0] or TSl[l] != TSl[0] or NRl[l] != NRl[0]:
                uni = 0
        return has_series, Smax, max_end, uni_s, uni

    @ti.func
    def load_parameters(pr: ti.template(), init: ti.template(), g, minv: ti.template(), fext: ti.template(),
                        gval: ti.template(), kt: ti.template(), ct: ti.template(), cm: ti.template(),
                        b: ti.template(), da: ti.template(), h: ti.template(), b64: ti.template(),
                        f0: ti.template(), bound_x: ti.template(), bound_d: ti.template(), dstat: ti.template(),
                        phi: ti.template(), pw: ti.template(), gcval: ti.template(), d0v: ti.template(),
                        ktv: ti.template(), ctv: ti.template(), supg: ti.template(), supk: ti.template(),
                        supc: ti.template(), sups0: ti.template(), x: ti.template(), xd: ti.template()):
        # The pack's per-lane parameters (the rows of param_layout) and start states into the local
        # arrays, index c * W + lane; returns 1 if any lane has a TE (docs/model.md section 4).
        has_te = 0
        for l in range(W):
            for i in ti.static(range(n)):
                minv[i * W + l] = ti.cast(pr[g, O["minv"] + i, l], real)
                fext[i * W + l] = ti.cast(pr[g, O["fext"] + i, l], real)
                for k in ti.static(range(NRIG)):
                    phi[(k * n + i) * W + l] = ti.cast(pr[g, O["phi"] + k * n + i, l], real)
                    pw[(k * n + i) * W + l] = ti.cast(pr[g, O["proj_w"] + k * n + i, l], real)
                x[i * W + l] = ti.cast(init[g, i, l], real)
                xd[i * W + l] = ti.cast(init[g, n + i, l], real)
            for j in ti.static(range(NNZ)):
                gval[j * W + l] = ti.cast(pr[g, O["gval"] + j, l], real)
            for p in ti.static(range(NP)):
                kt[p * W + l] = ti.cast(pr[g, O["kt"] + p, l], real)
                ct[p * W + l] = ti.cast(pr[g, O["ct"] + p, l], real)
            for mi in ti.static(range(m)):
                cm[mi * W + l] = ti.cast(pr[g, O["cm"] + mi, l], real)
                dstat[mi * W + l] = pr[g, O["dstat"] + mi, l]
            b[l] = ti.cast(pr[g, O["b"], l], real)
            b64[l] = pr[g, O["b"], l]
            da[l] = ti.cast(pr[g, O["damp_always"], l], ti.i32)
            h[l] = ti.cast(pr[g, O["h"], l], real)
            f0[l] = pr[g, O["f0"], l]
            bound_x[l] = pr[g, O["bound_x"], l]
            bound_d[l] = pr[g, O["bound_d"], l]
            if pr[g, O["te_a"], l] != 0.0:
                has_te = 1
            if ti.static(TR):
                for j in ti.static(range(NGC_T)):
                    gcval[j * W + l] = ti.cast(pr[g, O["gcval"] + j, l], real)
                for mi in ti.static(range(m)):
                    d0v[mi * W + l] = ti.cast(pr[g, O["d0"] + mi, l], real)
                for e in ti.static(range(NKE)):
                    ktv[e * W + l] = ti.cast(pr[g, O["ktv"] + e, l], real)
                    ctv[e * W + l] = ti.cast(pr[g, O["ctv"] + e, l], real)
                for j in ti.static(range(NSG_T)):
                    supg[j * W + l] = ti.cast(pr[g, O["sup_g"] + j, l], real)
                for si in ti.static(range(NSUP)):
                    supk[si * W + l] = ti.cast(pr[g, O["sup_k"] + si, l], real)
                    supc[si * W + l] = ti.cast(pr[g, O["sup_c"] + si, l], real)
                    sups0[si * W + l] = ti.cast(pr[g, O["sup_s0"] + si, l], real)
        return has_te

    @ti.func
    def jump_positions(pr: ti.template(), g, jph: ti.template(), jkind: ti.template()):
        # Spur jump positions in the mesh period per lane (herringbone.integrate.jumps.jump_bases,
        # docs/model.md (5.21)): -1 where a half-mesh has none; jkind marks the kinds whose stiffness jumps.
        for l in range(W):
            for mi in ti.static(range(m)):
                kd = ti.static(kind_of[mi])
                ea = pr[g, O["wave_ea"] + kd, l]
                frac = ea - ti.floor(ea)
                jumps = (pr[g, O["wave_code"] + kd, l] == 0.0
                         and pr[g, O["wave_eb"] + kd, l] <= SPUR_EPS_BETA and frac > 0.0)
                v0 = pr[g, O["delay"] + mi, l] + 0.0
                v1 = pr[g, O["delay"] + mi, l] + frac
                jph[2 * mi * W + l] = ti.select(jumps, v0 - ti.floor(v0), -1.0)
                jph[(2 * mi + 1) * W + l] = ti.select(jumps, v1 - ti.floor(v1), -1.0)
                if jumps:
                    jkind[kd * W + l] = 1

    @ti.func
    def fill_table(pr: ti.template(), g, slot, ktab: ti.template(), tkey: ti.template(), tvalid,
                   Sl: ti.template(), Smax):
        # Stiffness (docs/model.md (2.4), (2.6)) and TE (section 4) depend only on the position within the
        # current mesh period, and the stage times of every step fall on the 2 S + 1 points (r + c) / S,
        # c in {0, 1/2, 1}, of one period: tabulate them once per pack (row t = 2 r + 2 c) in the slot's
        # work rows. kk = p S + r gives u = (r + c) / S - gamma exactly at the period starts, so a spur
        # jump there is always taken from the right and u keeps full precision. tkey holds what the
        # slot's table was filled from: a pack whose lanes repeat it (a grid over speed, backlash,
        # torque) reuses the table.
        same = tvalid
        for l in range(W):
            if ti.cast(Sl[l], ti.f64) != tkey[l]:
                same = 0
            tkey[l] = ti.cast(Sl[l], ti.f64)
            for k in ti.static(range(NKEY)):
                v = pr[g, TABLE_KEY[k], l]
                if v != tkey[(k + 1) * W + l]:
                    same = 0
                tkey[(k + 1) * W + l] = v
        for t in range(2 * Smax + 1):
            for l in range(W):
                if same == 0 and t <= 2 * Sl[l]:
                    base = ti.cast(t, ti.f64) * 0.5 * (1.0 / ti.cast(Sl[l], ti.f64))
                    te_a = pr[g, O["te_a"], l]
                    for mi in ti.static(range(m)):
                        kd = ti.static(kind_of[mi])
                        u = base - pr[g, O["delay"] + mi, l]
                        ktab[slot, t][mi * W + l] = ti.cast(ti.cast(pr[g, O["km"] + mi, l] * wave_ratio(
                            u, pr[g, O["wave_code"] + kd, l], pr[g, O["wave_ea"] + kd, l],
                            pr[g, O["wave_eb"] + kd, l], pr[g, O["wave_ratio"] + kd, l],
                            pr[g, O["wave_phase"] + kd, l]), real), ti.f64)
                        e_ = ti.cast(0.0, ti.f64)
                        ed_ = ti.cast(0.0, ti.f64)
                        if te_a != 0.0:
                            arg = TWO_PI * u + pr[g, O["te_phi"], l]
                            e_ = ti.cast(ti.cast(te_a * ti.sin(arg), real), ti.f64)
                            ed_ = ti.cast(ti.cast(pr[g, O["te_r"], l] * ti.cos(arg), real), ti.f64)
                        ktab[slot, t][MW + mi * W + l] = e_
                        ktab[slot, t][2 * MW + mi * W + l] = ed_

    @ti.func
    def reset_reductions(slot, fold: ti.template(), Smax, sts: ti.template(), tst: ti.template()):
        # Running reductions (herringbone.integrate.metrics, docs/model.md (5.5)-(5.6)) with no sample
        # yet, the slot's folded Fourier sums (5.8) zeroed, and the translational maxima of (8.14),
        # (8.19)-(8.22).
        for c in range(MW):
            sts[STAT_KV_MAX * MW + c] = -BIG
            sts[STAT_KV_MIN * MW + c] = BIG
            sts[STAT_BACK_KV_MIN * MW + c] = BIG
            sts[STAT_D_MAX * MW + c] = -BIG
            sts[STAT_D_MIN * MW + c] = BIG
        for j in range(Smax * (QH * (QH + 1) // 2)):
            fold[slot, j] = ti.Vector.zero(ti.f64, MW)
        if ti.static(TR):
            for l in range(W):
                for gi in ti.static(range(len(groups))):
                    tst[(TL["group"] + gi) * W + l] = -BIG
                for k in ti.static(range(len(axial))):
                    tst[(TL["ax_max"] + k) * W + l] = -BIG
                    tst[(TL["ax_min"] + k) * W + l] = BIG

    @ti.func
    def tangent_start(vx: ti.template(), pw: ti.template(), phi: ti.template()):
        # The tangent of docs/model.md (5.11) from a fixed, generic start: every coordinate, no rigid
        # content, unit norm.
        for l in range(W):
            s_ = ti.cast(0.0, real)
            for i in ti.static(range(n)):
                s_ += pw[i * W + l] * ti.cast(1.0 / (i + 1.0), real)
            nrm2 = ti.cast(0.0, real)
            for i in ti.static(range(n)):
                vx[i * W + l] = ti.cast(1.0 / (i + 1.0), real) - phi[i * W + l] * s_
                nrm2 += vx[i * W + l] * vx[i * W + l]
            for i in ti.static(range(n)):
                vx[i * W + l] = vx[i * W + l] / ti.sqrt(nrm2)

    # ------------------------------------------------------------------ per step: stages
    @ti.func
    def table_rows(ktab: ti.template(), slot, kb: ti.template(), rl: ti.template(), uni_s, has_te):
        # The table rows of the half step and the end of this step (t1 + 1, t1 + 2, t1 = 2 r) into
        # kb's points 1 and 2: whole rows where the lanes share S (without TE only the stiffness).
        if uni_s == 1:
            t1 = 2 * rl[0]
            if has_te == 1:
                rh = ktab[slot, t1 + 1]
                re_ = ktab[slot, t1 + 2]
                for c in ti.static(range(3 * MW)):
                    kb[3 * MW + c] = ti.cast(rh[c], real)
                    kb[6 * MW + c] = ti.cast(re_[c], real)
            else:
                for c in ti.static(range(MW)):
                    kb[3 * MW + c] = ti.cast(ktab[slot, t1 + 1][c], real)
                    kb[6 * MW + c] = ti.cast(ktab[slot, t1 + 2][c], real)
        else:
            for l in range(W):
                t1 = 2 * rl[l]
                for q3 in ti.static(range(3)):
                    for mi in ti.static(range(m)):
                        kb[3 * MW + q3 * MW + mi * W + l] = ti.cast(
                            ktab[slot, t1 + 1][q3 * MW + mi * W + l], real)
                        kb[6 * MW + q3 * MW + mi * W + l] = ti.cast(
                            ktab[slot, t1 + 2][q3 * MW + mi * W + l], real)

    @ti.func
    def sample_flags(kk, TSl: ti.template(), NRl: ti.template(), ENDl: ti.template(), ly0l: ti.template(),
                     rl: ti.template(), act: ti.template()):
        # Which lanes' record windows (docs/model.md (5.4)) hold sample kk (act); returns (any lane's
        # tangent runs, lanes recording, lanes ending at kk, lanes at a mesh period's start).
        any_ly = 0
        n_rec = 0
        n_end = 0
        n_edge0 = 0
        for l in range(W):
            rk_ = kk - TSl[l]
            if rk_ >= 0 and rk_ < NRl[l]:
                act[l] = 1
                n_rec += 1
            if kk == ENDl[l]:
                n_end += 1
            if kk >= ly0l[l] and kk < ENDl[l]:
                any_ly = 1
            if rl[l] == 0:
                n_edge0 += 1
        return any_ly, n_rec, n_end, n_edge0

    @ti.func
    def stage_start(x: ti.template(), xd: ti.template(), xs: ti.template(), xds: ti.template(),
                    sx: ti.template(), sv: ti.template(), vx: ti.template(), vxd: ti.template(),
                    vxs: ti.template(), vxds: ti.template(), stx: ti.template(), stv: ti.template()):
        # The start of one RK4 (sub-)step: stage state = state, weighted sums zero (tangent likewise).
        for c in range(n * W):
            xs[c] = x[c]
            xds[c] = xd[c]
            sx[c] = ti.cast(0.0, real)
            sv[c] = ti.cast(0.0, real)
            if ti.static(LYAP):
                vxs[c] = vx[c]
                vxds[c] = vxd[c]
                stx[c] = ti.cast(0.0, real)
                stv[c] = ti.cast(0.0, real)

    @ti.func
    def first_substep(pr: ti.template(), g, jph: ti.template(), jkind: ti.template(), rl: ti.template(),
                      Sl: ti.template(), h: ti.template(), hs: ti.template(), sb: ti.template(),
                      endj: ti.template(), need: ti.template(), kend: ti.template(), kb: ti.template()):
        # Sub-steps between spur jumps (docs/model.md (5.21)): [0, sb] is the step's first sub-step per
        # lane, hs its length, endj a jump on the step's end; without a jump in the step, one sub-step,
        # the whole step. Returns 1 if any lane splits (its stage table then comes from fill_substep and
        # the step's end values wait in kend).
        any_split = 0
        for l in range(W):
            sb[l] = next_split(jph, l, rl[l], Sl[l], 0.0)
            e_j, s_j = step_flags(jph, l, rl[l], Sl[l])
            endj[l] = e_j
            if sb[l] < 1.0 or e_j == 1 or s_j == 1:
                need[l] = 1
                any_split = 1
        if any_split == 1:
            for c in ti.static(range(3 * MW)):
                kend[c] = kb[6 * MW + c]
            for l in range(W):
                if need[l] == 1:
                    hs[l] = h[l] * ti.cast(sb[l], real)
                    fill_substep(pr, g, l, rl[l], Sl[l], 0.0, sb[l], jkind, kb)
        return any_split

    @ti.func
    def state_stage(po, wgt, cnext, hs: ti.template(), fext: ti.template(), minv: ti.template(),
                    kb: ti.template(), gval: ti.template(), gcval: ti.template(), d0v: ti.template(),
                    kt: ti.template(), ct: ti.template(), ktv: ti.template(), ctv: ti.template(),
                    cm: ti.template(), b: ti.template(), da: ti.template(), x: ti.template(), xd: ti.template(),
                    xs: ti.template(), xds: ti.template(), sx: ti.template(), sv: ti.template(),
                    dcur: ti.template(), dccur: ti.template(), rcur: ti.template(), Fcur: ti.template()):
        # One RK4 stage of every lane: the right-hand side of docs/model.md (3.6) (translational: (8.11))
        # at the stage state with the stiffness and TE of table point po, then the stage's share of the
        # RK4 sums and the next stage state.
        for l in range(W):
            acc = ti.Vector.zero(real, n)
            for i in ti.static(range(n)):
                acc[i] = fext[i * W + l]
            if ti.static(TR):
                tr_rhs(acc, l, l, xs, xds, kb, po, kb, po + MW, kb, po + 2 * MW, gval, gcval, d0v,
                       ktv, ctv, cm, b, da, dcur, dccur, rcur, Fcur)
            else:
                rot_rhs(acc, l, l, xs, xds, kb, po, kb, po + MW, kb, po + 2 * MW, gval, kt, ct, cm, b, da,
                        dcur, rcur, Fcur)
            advance(acc, l, wgt, cnext * hs[l], minv, x, xd, xs, xds, sx, sv)

    @ti.func
    def tangent_stage(po, wgt, cnext, hs: ti.template(), minv: ti.template(), kb: ti.template(),
                      gval: ti.template(), kt: ti.template(), ct: ti.template(), cm: ti.template(),
                      b: ti.template(), da: ti.template(), dcur: ti.template(), vx: ti.template(),
                      vxd: ti.template(), vxs: ti.template(), vxds: ti.template(), stx: ti.template(),
                      stv: ti.template()):
        # The same stage of the variational equations (5.17) of (3.6), at the state stage's deflections.
        for l in range(W):
            tac = ti.Vector.zero(real, n)
            rot_tangent(tac, l, l, vxs, vxds, kb, po, dcur, gval, kt, ct, cm, b, da)
            advance(tac, l, wgt, cnext * hs[l], minv, vx, vxd, vxs, vxds, stx, stv)

    @ti.func
    def rk4_combine(l, kk, hs: ti.template(), ly0l: ti.template(), ENDl: ti.template(), x: ti.template(),
                    xd: ti.template(), sx: ti.template(), sv: ti.template(), vx: ti.template(),
                    vxd: ti.template(), stx: ti.template(), stv: ti.template()):
        # The end of lane l's RK4 (sub-)step: x += h/6 (k1 + 2 k2 + 2 k3 + k4); the tangent only while it
        # runs (from mid-transient to the end of the record window).
        h6 = hs[l] / ti.cast(6.0, real)
        for i in ti.static(range(n)):
            x[i * W + l] += h6 * sx[i * W + l]
            xd[i * W + l] += h6 * sv[i * W + l]
            if ti.static(LYAP):
                on_ly = kk >= ly0l[l] and kk < ENDl[l]
                vx[i * W + l] += ti.select(on_ly, h6 * stx[i * W + l], ti.cast(0.0, real))
                vxd[i * W + l] += ti.select(on_ly, h6 * stv[i * W + l], ti.cast(0.0, real))

    @ti.func
    def jump_deflections(l, kb: ti.template(), gval: ti.template(), x: ti.template(), xd: ti.template(),
                         dj: ti.template(), rj: ti.template()):
        # Lane l's mesh deflections and rates at a spur jump, with the TE of kb's point 2 (the jump's time).
        for mi in ti.static(range(m)):
            d = -kb[7 * MW + mi * W + l]
            r = -kb[8 * MW + mi * W + l]
            for j in ti.static(range(len(g_cols[mi]))):
                d += gval[(g_off[mi] + j) * W + l] * x[g_cols[mi][j] * W + l]
                r += gval[(g_off[mi] + j) * W + l] * xd[g_cols[mi][j] * W + l]
            dj[mi] = d
            rj[mi] = r

    @ti.func
    def jump_peaks(l, kb: ti.template(), kq: ti.template(), dj: ti.template(), rj: ti.template(), b: ti.template(),
                   cm: ti.template(), da: ti.template(), f0: ti.template(), sts: ti.template()):
        # The one-sided mesh forces of lane l at a spur jump (deflections dj, rj; the stiffness of kb's
        # point kq, the plateau on one side) join the Kv peaks (5.5), docs/model.md (5.21).
        for mi in ti.static(range(m)):
            peak_update(sts, mi * W + l, mesh_force(dj[mi], rj[mi], kb[kq * 3 * MW + mi * W + l], b[l],
                                                    cm[mi * W + l], da[l]), dj[mi], b[l], f0[l])

    @ti.func
    def flank_jump_peaks(l, kq, kb: ti.template(), x: ti.template(), xd: ti.template(), gval: ti.template(),
                         gcval: ti.template(), d0v: ti.template(), cm: ti.template(), b: ti.template(),
                         da: ti.template(), f0: ti.template(), sts: ti.template()):
        # The translational model's one-sided forces of lane l at a spur jump: both flanks (8.10) with
        # the stiffness, TE and TE rate of kb's point kq (the plateau on one side), into the Kv peaks
        # (5.5); the back-side minimum where the coast deflection is below -b, docs/model.md (5.21).
        Fj = ti.Vector.zero(real, m)
        dcj = ti.Vector.zero(real, m)
        tr_jump_forces(l, l, x, xd, kb, kq * 3 * MW, kb, kq * 3 * MW + MW, kb, kq * 3 * MW + 2 * MW, gval, gcval,
                       d0v, cm, b, da, Fj, dcj)
        for mi in ti.static(range(m)):
            peak_update(sts, mi * W + l, Fj[mi], dcj[mi], b[l], f0[l])

    @ti.func
    def next_substep(pr: ti.template(), g, kk, jph: ti.template(), jkind: ti.template(), rl: ti.template(),
                     Sl: ti.template(), act: ti.template(), h: ti.template(), hs: ti.template(),
                     sa: ti.template(), sb: ti.template(), kb: ti.template(), gval: ti.template(),
                     gcval: ti.template(), d0v: ti.template(), b: ti.template(), cm: ti.template(),
                     da: ti.template(), f0: ti.template(),
                     sts: ti.template(), ly0l: ti.template(), ENDl: ti.template(), x: ti.template(),
                     xd: ti.template(), sx: ti.template(), sv: ti.template(), vx: ti.template(),
                     vxd: ti.template(), stx: ti.template(), stv: ti.template()):
        # The end of a sub-step (docs/model.md (5.21)): returns 1 if another follows in any lane, and then
        # every lane ends its sub-step and sets up the next (lanes past their last jump go on with empty
        # sub-steps, no change, until every lane has reached the step's end). At a jump inside a record
        # step the force takes both one-sided values; the peaks (5.5) include them.
        more = 0
        for l in range(W):
            if sb[l] < 1.0:
                more = 1
        if more == 1:
            for l in range(W):
                rk4_combine(l, kk, hs, ly0l, ENDl, x, xd, sx, sv, vx, vxd, stx, stv)
                a_ = sb[l]
                b_ = ti.cast(1.0, ti.f64)
                if a_ < 1.0:
                    b_ = next_split(jph, l, rl[l], Sl[l], a_)
                sa[l] = a_
                sb[l] = b_
                hs[l] = h[l] * ti.cast(b_ - a_, real)
                at_jump = a_ < 1.0 and act[l] == 1
                dj = ti.Vector.zero(real, m)
                rj = ti.Vector.zero(real, m)
                if at_jump:
                    if ti.static(TR):
                        flank_jump_peaks(l, 2, kb, x, xd, gval, gcval, d0v, cm, b, da, f0, sts)
                    else:
                        jump_deflections(l, kb, gval, x, xd, dj, rj)
                        jump_peaks(l, kb, 2, dj, rj, b, cm, da, f0, sts)
                if a_ < 1.0:
                    fill_substep(pr, g, l, rl[l], Sl[l], a_, b_, jkind, kb)
                if at_jump:
                    # the TE of the new sub-step's start is that of the jump's instant (the same position)
                    if ti.static(TR):
                        flank_jump_peaks(l, 0, kb, x, xd, gval, gcval, d0v, cm, b, da, f0, sts)
                    else:
                        jump_peaks(l, kb, 0, dj, rj, b, cm, da, f0, sts)
        return more

    # ------------------------------------------------------------------ per step: reductions
    @ti.func
    def end_sample(kk, ENDl: ti.template(), NRl: ti.template(), Sl: ti.template(), rowl: ti.template(),
                   h: ti.template(), b64: ti.template(), bound_d: ti.template(), dcur: ti.template(),
                   dccur: ti.template(), rcur: ti.template(), d_prev: ti.template(), dc_prev: ti.template(),
                   x: ti.template(), xd: ti.template(), sts: ti.template(), st: ti.template(),
                   st_tau: ti.template(), poinc: ti.template(), final: ti.template(), kb: ti.template(),
                   r_prev: ti.template(), k_prev: ti.template(), jtouch: ti.template(), cm: ti.template(),
                   da: ti.template(), f0: ti.template()):
        # The end sample of a lane: closes its last contact interval (5.6), is its last section point
        # (5.9), is checked against the bounds of (5.12), and its state is the lane's final state.
        for l in range(W):
            if kk == ENDl[l]:
                row = rowl[l]
                jl = NRl[l] // Sl[l] - 1
                for mi in ti.static(range(m)):
                    dm = ti.cast(dcur[mi * W + l], ti.f64)
                    pts = jtouch[mi * W + l] == 0
                    if ti.static(TR):
                        pts = (pts and dc_prev[mi * W + l] >= -b64[l]
                               and ti.cast(dccur[mi * W + l], ti.f64) >= -b64[l])
                    step_points(mi * W + l, pts, rcur, kb, d_prev, r_prev, k_prev, dcur, h[l], b64[l],
                                cm[mi * W + l], da[l], f0[l], sts)
                    sp, bk = interval(d_prev[mi * W + l], dm, b64[l])
                    if ti.static(TR):
                        sp, bk = interval2(d_prev[mi * W + l], dm, dc_prev[mi * W + l],
                                           ti.cast(dccur[mi * W + l], ti.f64), b64[l])
                    sts[STAT_SEP_SUM * MW + mi * W + l] += sp
                    sts[STAT_BACK_SUM * MW + mi * W + l] += bk
                    if row >= 0 and st[l] == STATUS_OK:
                        poinc[row, jl, mi, 0] = dm
                        poinc[row, jl, mi, 1] = ti.cast(rcur[mi * W + l], ti.f64)
                    if st[l] == STATUS_OK and (ti.abs(dm) > bound_d[l] or non_finite64(dm)
                                               or sts[STAT_D_MAX * MW + mi * W + l] > bound_d[l]
                                               or sts[STAT_D_MIN * MW + mi * W + l] < -bound_d[l]):
                        st[l] = STATUS_DIVERGED
                        st_tau[l] = ti.cast(ENDl[l], ti.f64) * ti.cast(h[l], ti.f64)
                if row >= 0:
                    for i in ti.static(range(n)):
                        final[row, i] = ti.cast(x[i * W + l], ti.f64)
                        final[row, n + i] = ti.cast(xd[i * W + l], ti.f64)

    @ti.func
    def sample_reductions(kk, act: ti.template(), TSl: ti.template(), f0: ti.template(), b64: ti.template(),
                          dcur: ti.template(), dccur: ti.template(), Fcur: ti.template(), d_prev: ti.template(),
                          dc_prev: ti.template(), sts: ti.template(), rcur: ti.template(), kb: ti.template(),
                          r_prev: ti.template(), k_prev: ti.template(), jtouch: ti.template(), h: ti.template(),
                          cm: ti.template(), da: ti.template()):
        # The running reductions of one record sample (herringbone.integrate.metrics): Kv and deflection
        # extremes and sums (5.5), with the interpolated points of the step that ends here (5.22),
        # back-side Kv minimum, the contact-interval shares of that step (5.6); translational: the coast
        # flank's back-side contact (8.10).
        for mi in ti.static(range(m)):
            # The interpolated points of the step for all lanes of the pack at once, skipped where a
            # bound shows that none of them can move an extreme (their with_point updates would all be
            # no-ops, so the results are the same bit for bit).
            need = 0
            pon = ti.Vector.zero(ti.i32, W)
            for l in range(W):
                c = mi * W + l
                pts = points_on(kk, c, l, act, TSl, jtouch, dc_prev, dccur, b64)
                pon[l] = ti.select(pts, 1, 0)
                if ti.static(shape.every_point):
                    need += pon[l]
                else:
                    need += points_needed(c, pts, kb, d_prev, r_prev, k_prev, dcur, rcur, h[l], b64[l], cm[c],
                                          f0[l], sts)
            if need > 0:
                for l in range(W):
                    c = mi * W + l
                    step_points(c, pon[l] == 1, rcur, kb, d_prev, r_prev, k_prev, dcur, h[l], b64[l], cm[c],
                                da[l], f0[l], sts)
                    sts[STAT_POINT_STEPS * MW + c] += 1.0
        for mi in ti.static(range(m)):
            for l in range(W):
                c = mi * W + l
                on = act[l] == 1
                first = kk == TSl[l]
                kv = ti.cast(Fcur[c], ti.f64) / f0[l]
                dm = ti.cast(dcur[c], ti.f64)
                bb = b64[l]
                sp, bk = interval(d_prev[c], dm, bb)
                dback = dm                      # the deflection of back-side contact
                if ti.static(TR):
                    dback = ti.cast(dccur[c], ti.f64)
                    sp, bk = interval2(d_prev[c], dm, dc_prev[c], dback, bb)
                    dc_prev[c] = ti.select(on, dback, dc_prev[c])
                kmax = sts[STAT_KV_MAX * MW + c]
                kmin = sts[STAT_KV_MIN * MW + c]
                bmin = sts[STAT_BACK_KV_MIN * MW + c]
                dmax = sts[STAT_D_MAX * MW + c]
                dmin = sts[STAT_D_MIN * MW + c]
                sts[STAT_KV_MAX * MW + c] = ti.select(on, ti.max(kmax, kv), kmax)
                sts[STAT_KV_MIN * MW + c] = ti.select(on, ti.min(kmin, kv), kmin)
                sts[STAT_KV_SUM * MW + c] += ti.select(on, kv, 0.0)
                sts[STAT_KV2_SUM * MW + c] += ti.select(on, kv * kv, 0.0)
                sts[STAT_BACK_KV_MIN * MW + c] = ti.select(on and dback < -bb, ti.min(bmin, kv), bmin)
                sts[STAT_D_MAX * MW + c] = ti.select(on, ti.max(dmax, dm), dmax)
                sts[STAT_D_MIN * MW + c] = ti.select(on, ti.min(dmin, dm), dmin)
                sts[STAT_SEP_SUM * MW + c] += ti.select(on and not first, sp, 0.0)
                sts[STAT_BACK_SUM * MW + c] += ti.select(on and not first, bk, 0.0)
                d_prev[c] = ti.select(on, dm, d_prev[c])
                r_prev[c] = ti.select(on, ti.cast(rcur[c], ti.f64), r_prev[c])
                k_prev[c] = ti.select(on, ti.cast(kb[c], ti.f64), k_prev[c])

    @ti.func
    def points_on(kk, c, l, act: ti.template(), TSl: ti.template(), jtouch: ti.template(), dc_prev: ti.template(),
                  dccur: ti.template(), b64: ti.template()):
        # Whether the step ending at record sample kk takes mesh-lane c's interpolated points (5.22): not
        # at the window's first sample, nor after a spur jump (the jump's own forces join the peaks).
        pts = act[l] == 1 and kk != TSl[l] and jtouch[c] == 0
        if ti.static(TR):
            # the drive flank's law alone: the coast flank out of contact at both ends (5.22)
            pts = pts and dc_prev[c] >= -b64[l] and ti.cast(dccur[c], ti.f64) >= -b64[l]
        return pts

    @ti.func
    def points_needed(c, on, kb: ti.template(), d_prev: ti.template(), r_prev: ti.template(), k_prev: ti.template(),
                      dcur: ti.template(), rcur: ti.template(), hl, bb, cc, f0l, sts: ti.template()):
        # 1 where a point of (5.22) in this step may move mesh-lane c's Kv extremes, 0 where none can
        # (f0 <= 0 or not finite: 1).
        hh = ti.cast(hl, ti.f64)
        may = points_may_move(d_prev[c], r_prev[c], ti.cast(dcur[c], ti.f64), ti.cast(rcur[c], ti.f64), k_prev[c],
                              ti.cast(kb[c], ti.f64), hh, bb, ti.cast(cc, ti.f64),
                              sts[STAT_KV_MAX * MW + c] * f0l * hh, sts[STAT_KV_MIN * MW + c] * f0l * hh,
                              sts[STAT_BACK_KV_MIN * MW + c] * f0l * hh)
        return ti.select(on and (may or not f0l > 0.0), 1, 0)

    @ti.func
    def step_points(c, on, rcur: ti.template(), kb: ti.template(), d_prev: ti.template(), r_prev: ti.template(),
                    k_prev: ti.template(), dcur: ti.template(), hl, bb, cc, dal, f0l, sts: ti.template()):
        # The Kv extremes of mesh-lane c take the forces of delta's Hermite interpolant over the step that
        # ends at this sample, at its stationary points and its crossings of +-b (docs/model.md (5.22));
        # kb's point 0 holds the stiffness of this sample.
        F1, D1, F2, D2, F3, D3, F4, D4, F5, D5 = force_points(
            d_prev[c], r_prev[c], ti.cast(dcur[c], ti.f64), ti.cast(rcur[c], ti.f64), k_prev[c],
            ti.cast(kb[c], ti.f64), ti.cast(hl, ti.f64), bb, ti.cast(cc, ti.f64), dal)
        kmax = sts[STAT_KV_MAX * MW + c]
        kmin = sts[STAT_KV_MIN * MW + c]
        bmin = sts[STAT_BACK_KV_MIN * MW + c]
        kmax, kmin, bmin = with_point(kmax, kmin, bmin, F1, D1, on, bb, f0l)
        kmax, kmin, bmin = with_point(kmax, kmin, bmin, F2, D2, on, bb, f0l)
        kmax, kmin, bmin = with_point(kmax, kmin, bmin, F3, D3, on, bb, f0l)
        kmax, kmin, bmin = with_point(kmax, kmin, bmin, F4, D4, on, bb, f0l)
        kmax, kmin, bmin = with_point(kmax, kmin, bmin, F5, D5, on, bb, f0l)
        sts[STAT_KV_MAX * MW + c] = kmax
        sts[STAT_KV_MIN * MW + c] = kmin
        sts[STAT_BACK_KV_MIN * MW + c] = bmin

    @ti.func
    def with_point(kmax, kmin, bmin, F_, D_, on, bb, f0l):
        # (Kv max, min, back-side min) with one interpolated point of (5.22) where ``on``
        kv_ = F_ / f0l
        oni = on
        if ti.static(TR):
            oni = on and D_ > -bb                # the translational drive flank: no back-side point
        return (ti.select(oni, ti.max(kmax, kv_), kmax), ti.select(oni, ti.min(kmin, kv_), kmin),
                ti.select(oni and D_ < -bb, ti.min(bmin, kv_), bmin))

    @ti.func
    def touch_flags(jtouch: ti.template(), jph: ti.template(), rl: ti.template(), Sl: ti.template()):
        # Whether the step starting now meets a stiffness jump of each half-mesh, inside it or on either
        # end: herringbone.integrate.jumps.steps_touching_jumps, the same test.
        for mi in ti.static(range(m)):
            for l in range(W):
                Sf = ti.cast(Sl[l], ti.f64)
                t_ = 0
                for j in ti.static(range(2)):
                    ph = jph[(2 * mi + j) * W + l]
                    pos = ph * Sf - ti.cast(rl[l], ti.f64)
                    for sh in ti.static(range(3)):
                        p_ = pos + (sh - 1) * Sf
                        if ph >= 0.0 and p_ >= -JUMP_TOL and p_ <= 1.0 + JUMP_TOL:
                            t_ = 1
                jtouch[mi * W + l] = t_

    @ti.func
    def translational_reductions(act: ti.template(), f0: ti.template(), Fcur: ti.template(), x: ti.template(),
                                 xd: ti.template(), sups0: ti.template(), supg: ti.template(),
                                 supk: ti.template(), supc: ti.template(), tst: ti.template()):
        # docs/model.md (8.14), (8.18)-(8.22) at the record samples: each planet group's summed Kv, each
        # support's |F| and each bearing pair's F^2, the sun's orbit radius^2, the axial extremes.
        for l in range(W):
            if act[l] == 1:
                for gi in ti.static(range(len(groups))):
                    sg = ti.cast(0.0, ti.f64)
                    for mi in ti.static(groups[gi]):
                        sg += ti.cast(Fcur[mi * W + l], ti.f64)
                    o_ = (TL["group"] + gi) * W + l
                    tst[o_] = ti.max(tst[o_], sg / f0[l])
                fs = ti.Vector.zero(ti.f64, max(NSUP, 1))
                for si in ti.static(range(NSUP)):
                    a_ = sups0[si * W + l]
                    ad = ti.cast(0.0, real)
                    for j in ti.static(range(len(sup_cols[si]))):
                        a_ += supg[(sup_off[si] + j) * W + l] * x[sup_cols[si][j] * W + l]
                        ad += supg[(sup_off[si] + j) * W + l] * xd[sup_cols[si][j] * W + l]
                    fs[si] = ti.cast(supk[si * W + l] * a_ + supc[si * W + l] * ad, ti.f64)
                    o_ = (TL["sup"] + si) * W + l
                    tst[o_] = ti.max(tst[o_], ti.abs(fs[si]))
                for bi in ti.static(range(len(bpairs))):
                    i, j = ti.static(bpairs[bi][0], bpairs[bi][1])
                    o_ = (TL["bear"] + bi) * W + l
                    tst[o_] = ti.max(tst[o_], fs[i] * fs[i] + fs[j] * fs[j])
                if ti.static(len(orbit) == 2):
                    xo = ti.cast(x[orbit[0] * W + l], ti.f64)
                    yo = ti.cast(x[orbit[1] * W + l], ti.f64)
                    o_ = TL["orbit"] * W + l
                    tst[o_] = ti.max(tst[o_], xo * xo + yo * yo)
                for k in ti.static(range(len(axial))):
                    za = ti.cast(x[axial[k] * W + l], ti.f64)
                    o1 = (TL["ax_max"] + k) * W + l
                    o2 = (TL["ax_min"] + k) * W + l
                    tst[o1] = ti.max(tst[o1], za)
                    tst[o2] = ti.min(tst[o2], za)

    @ti.func
    def fold_sample(slot, fold: ti.template(), uni, Smax, act: ti.template(), Sl: ti.template(),
                    rq: ti.template(), dcur: ti.template(), dstat: ti.template()):
        # Single-sided DFT (5.8) at l f_m / q, folded: the phasor of sample rk depends only on rk mod q S,
        # so each q keeps the running sums of delta - static per residue (rows Smax q (q - 1) / 2 +
        # residue); their DFT is taken once, after the time loop.
        dev = ti.Vector.zero(ti.f64, MW)
        for c in ti.static(range(MW)):
            dev[c] = ti.cast(dcur[c], ti.f64) - dstat[c]
        if uni == 1:
            for qi in ti.static(range(QH)):
                fr = Smax * (qi * (qi + 1) // 2) + rq[qi * W]
                fold[slot, fr] = fold[slot, fr] + dev
        else:
            for l in range(W):
                if act[l] == 1:
                    for qi in ti.static(range(QH)):
                        fr = Smax * (qi * (qi + 1) // 2) + rq[qi * W + l]
                        for mi in ti.static(range(m)):
                            fold[slot, fr][mi * W + l] = (fold[slot, fr][mi * W + l]
                                                          + dev[mi * W + l])
        for l in range(W):
            if act[l] == 1:
                for qi in ti.static(range(QH)):
                    nq = rq[qi * W + l] + 1
                    rq[qi * W + l] = ti.select(nq == (qi + 1) * Sl[l], 0, nq)

    @ti.func
    def section_points(kk, act: ti.template(), TSl: ti.template(), rowl: ti.template(), rl: ti.template(),
                       Sl: ti.template(), dcur: ti.template(), rcur: ti.template(), poinc: ti.template()):
        # Poincare section points (5.9): the samples at the starts of the record periods.
        for l in range(W):
            rk_ = kk - TSl[l]
            if act[l] == 1 and rowl[l] >= 0 and rk_ > 0 and rl[l] == 0:
                j = rk_ // Sl[l] - 1
                for mi in ti.static(range(m)):
                    poinc[rowl[l], j, mi, 0] = ti.cast(dcur[mi * W + l], ti.f64)
                    poinc[rowl[l], j, mi, 1] = ti.cast(rcur[mi * W + l], ti.f64)

    @ti.func
    def series_sample(kk, act: ti.template(), TSl: ti.template(), serl: ti.template(), dec, n_series,
                      f0: ti.template(), dcur: ti.template(), Fcur: ti.template(), x: ti.template(),
                      xd: ti.template(), series: ti.template()):
        # Every dec-th record sample of a lane that keeps a time series: delta and Kv per mesh;
        # translational: the state of the sample (columns m + i: x_i, x_i'), from which the driver forms
        # the translations and the support forces of docs/model.md (8.19).
        for l in range(W):
            rk_ = kk - TSl[l]
            sl = serl[l]
            if act[l] == 1 and sl >= 0:
                if rk_ % dec == 0 and rk_ // dec < n_series:
                    for mi in ti.static(range(m)):
                        series[sl, rk_ // dec, mi, 0] = ti.cast(dcur[mi * W + l], ti.f64)
                        series[sl, rk_ // dec, mi, 1] = (ti.cast(Fcur[mi * W + l], ti.f64)
                                                         / f0[l])
                    if ti.static(TR):
                        for i in ti.static(range(n)):
                            series[sl, rk_ // dec, m + i, 0] = ti.cast(x[i * W + l], ti.f64)
                            series[sl, rk_ // dec, m + i, 1] = ti.cast(xd[i * W + l], ti.f64)

    @ti.func
    def next_clocks(rl: ti.template(), Sl: ti.template()):
        # One step on every lane's clock within its mesh period; returns how many lanes start a new one.
        n_edge = 0
        for l in range(W):
            rl[l] += 1
            if rl[l] == Sl[l]:
                rl[l] = 0
                n_edge += 1
        return n_edge

    @ti.func
    def period_ends(kk, rl: ti.template(), ENDl: ti.template(), TSl: ti.template(), ly0l: ti.template(),
                    h: ti.template(), bound_x: ti.template(), pw: ti.template(), phi: ti.template(),
                    x: ti.template(), xd: ti.template(), vx: ti.template(), vxd: ti.template(),
                    st: ti.template(), st_tau: ti.template(), lsum: ti.template()):
        # The end of a lane's mesh period: in f32 the projector P of docs/model.md section 3 ((8.12) with
        # several rigid-body modes), the divergence check of (5.12) on the state, and the tangent's
        # projection and renormalisation with its log growth (5.11). Returns the lanes still running.
        n_live = 0
        for l in range(W):
            if rl[l] == 0 and kk <= ENDl[l]:
                if ti.static(is_f32):
                    # Rounding of F_ext . phi would drift the rigid coordinate as t^2 (docs/model.md section 3).
                    if ti.static(NRIG == 1):
                        s1 = ti.cast(0.0, real)
                        s2 = ti.cast(0.0, real)
                        for i in ti.static(range(n)):
                            s1 += pw[i * W + l] * x[i * W + l]
                            s2 += pw[i * W + l] * xd[i * W + l]
                        for i in ti.static(range(n)):
                            x[i * W + l] -= phi[i * W + l] * s1
                            xd[i * W + l] -= phi[i * W + l] * s2
                    else:
                        projectn(x, xd, pw, phi, l)
                bad = 0
                for i in ti.static(range(n)):
                    if (non_finite(x[i * W + l]) or non_finite(xd[i * W + l])
                            or ti.abs(ti.cast(x[i * W + l], ti.f64)) > bound_x[l]):
                        bad = 1
                if bad == 1 and st[l] == STATUS_OK:
                    st[l] = STATUS_DIVERGED
                    st_tau[l] = ti.cast(kk, ti.f64) * ti.cast(h[l], ti.f64)
                if st[l] != STATUS_OK:
                    # A diverged lane goes on from rest so that it never computes with infinities; its
                    # results are discarded.
                    for i in ti.static(range(n)):
                        x[i * W + l] = ti.cast(0.0, real)
                        xd[i * W + l] = ti.cast(0.0, real)
                        vx[i * W + l] = ti.cast(0.0, real)
                        vxd[i * W + l] = ti.cast(0.0, real)
                if ti.static(LYAP):
                    if kk > ly0l[l] and st[l] == STATUS_OK:
                        s1 = ti.cast(0.0, real)
                        s2 = ti.cast(0.0, real)
                        for i in ti.static(range(n)):
                            s1 += pw[i * W + l] * vx[i * W + l]
                            s2 += pw[i * W + l] * vxd[i * W + l]
                        nrm2 = ti.cast(0.0, ti.f64)
                        for i in ti.static(range(n)):
                            vx[i * W + l] -= phi[i * W + l] * s1
                            vxd[i * W + l] -= phi[i * W + l] * s2
                            nrm2 += ti.cast(vx[i * W + l] * vx[i * W + l]
                                            + vxd[i * W + l] * vxd[i * W + l], ti.f64)
                        nrm = ti.sqrt(nrm2)
                        if kk > TSl[l]:
                            lsum[l] += ti.log(nrm)
                        for i in ti.static(range(n)):
                            vx[i * W + l] = vx[i * W + l] / ti.cast(nrm, real)
                            vxd[i * W + l] = vxd[i * W + l] / ti.cast(nrm, real)
            if st[l] == STATUS_OK and kk <= ENDl[l]:
                n_live += 1
        return n_live

    # ------------------------------------------------------------------ per pack: outputs
    @ti.func
    def harmonics(slot, fold: ti.template(), Smax, Sl: ti.template(), uni_s, hacc: ti.template()):
        # The DFT (5.8) of the folded sums, all meshes and lanes at once: base phasor exact per residue r
        # of q S (one per lane, shared when the lanes share S), powers by product; hacc index
        # ((l Q + q) 2 + re/im) MW + mesh W + lane.
        for qi in range(QH):
            r0 = Smax * (qi * (qi + 1) // 2)
            for r in range((qi + 1) * Smax):
                fv = fold[slot, r0 + r]
                zr = ti.Vector.zero(ti.f64, W)
                zi = ti.Vector.zero(ti.f64, W)
                if uni_s == 1:
                    ang = -TWO_PI * ti.cast(r, ti.f64) / ti.cast((qi + 1) * Smax, ti.f64)
                    c0 = ti.cos(ang)
                    s0 = ti.sin(ang)
                    for l in ti.static(range(W)):
                        zr[l] = c0
                        zi[l] = s0
                else:
                    for l in ti.static(range(W)):
                        qS = (qi + 1) * Sl[l]
                        if r < qS:
                            ang = -TWO_PI * ti.cast(r, ti.f64) / ti.cast(qS, ti.f64)
                            zr[l] = ti.cos(ang)
                            zi[l] = ti.sin(ang)
                pr_ = zr
                pi_ = zi
                for li in range(LH):
                    hb = (li * QH + qi) * 2 * MW
                    for c in ti.static(range(MW)):
                        hacc[hb + c] += fv[c] * pr_[c % W]
                        hacc[hb + MW + c] += fv[c] * pi_[c % W]
                    tmp = pr_ * zr - pi_ * zi
                    pi_ = pr_ * zi + pi_ * zr
                    pr_ = tmp

    @ti.func
    def write_outputs(lint: ti.template(), g, hacc: ti.template(), sts: ti.template(), st: ti.template(),
                      st_tau: ti.template(), lsum: ti.template(), tst: ti.template(), harm: ti.template(),
                      stats: ti.template(), status: ti.template(), status_tau: ti.template(),
                      lyap: ti.template(), tout: ti.template()):
        # The outputs of the lanes that hold a variant.
        for l in range(W):
            row = lint[g, l, LI_ROW]
            if row >= 0:
                for lq in range(LH * QH):
                    for mi in ti.static(range(m)):
                        harm[row, lq * 2 * m + 2 * mi] = hacc[lq * 2 * MW + mi * W + l]
                        harm[row, lq * 2 * m + 2 * mi + 1] = hacc[lq * 2 * MW + MW + mi * W + l]
                for mi in ti.static(range(m)):
                    for k in ti.static(range(NS)):
                        stats[row, mi, k] = sts[k * MW + mi * W + l]
                status[row] = st[l]
                status_tau[row] = st_tau[l]
                lyap[row] = lsum[l]
                if ti.static(TR):
                    for k in ti.static(range(NTO)):
                        tout[row, k] = tst[k * W + l]

    @ti.kernel
    def run(pr: ti.types.ndarray(dtype=ti.f64, ndim=3), pint: ti.types.ndarray(dtype=ti.i32, ndim=2),
            lint: ti.types.ndarray(dtype=ti.i32, ndim=3), init: ti.types.ndarray(dtype=ti.f64, ndim=3),
            stats: ti.types.ndarray(dtype=ti.f64, ndim=3), harm: ti.types.ndarray(dtype=ti.f64, ndim=2),
            poinc: ti.types.ndarray(dtype=ti.f64, ndim=4), final: ti.types.ndarray(dtype=ti.f64, ndim=2),
            status: ti.types.ndarray(dtype=ti.i32, ndim=1), status_tau: ti.types.ndarray(dtype=ti.f64, ndim=1),
            lyap: ti.types.ndarray(dtype=ti.f64, ndim=1), series: ti.types.ndarray(dtype=ti.f64, ndim=4),
            ktab: ti.types.ndarray(dtype=ti.types.vector(3 * MW, ti.f64), ndim=2),
            fold: ti.types.ndarray(dtype=ti.types.vector(MW, ti.f64), ndim=2),
            queue: ti.types.ndarray(dtype=ti.i32, ndim=1), tout: ti.types.ndarray(dtype=ti.f64, ndim=2)):
        # One worker slot per task: without it the CPU backend hands each thread >= 512 iterations.
        ti.loop_config(block_dim=1)
        for slot in range(ktab.shape[0]):
            tkey = ti.Vector.zero(ti.f64, (NKEY + 1) * W)    # what the slot's table was filled from
            tvalid = 0
            g = ti.atomic_add(queue[0], 1)
            while g < pr.shape[0]:
                # ---- setup of the pack
                Sl = ti.Vector.zero(ti.i32, W)
                TSl = ti.Vector.zero(ti.i32, W)
                NRl = ti.Vector.zero(ti.i32, W)
                ENDl = ti.Vector.zero(ti.i32, W)
                ly0l = ti.Vector.zero(ti.i32, W)
                rl = ti.Vector.zero(ti.i32, W)               # step within the lane's current mesh period
                rq = ti.Vector.zero(ti.i32, QH * W)          # record sample index mod q S, per q and lane
                rowl = ti.Vector.zero(ti.i32, W)             # output row of the lane (-1: padding)
                serl = ti.Vector.zero(ti.i32, W)             # its time-series slot (-1: none)
                has_series, Smax, max_end, uni_s, uni = lane_clocks(lint, g, Sl, TSl, NRl, ENDl, ly0l, rowl, serl)
                dec = ti.max(pint[g, PI_DECIMATE], 1)
                n_series = series.shape[1]

                # Per-lane parameters in local arrays, index c * W + lane.
                minv = ti.Vector.zero(real, n * W)
                fext = ti.Vector.zero(real, n * W)
                gval = ti.Vector.zero(real, NNZ * W)
                kt = ti.Vector.zero(real, NPB * W)
                ct = ti.Vector.zero(real, NPB * W)
                cm = ti.Vector.zero(real, m * W)
                b = ti.Vector.zero(real, W)
                da = ti.Vector.zero(ti.i32, W)
                h = ti.Vector.zero(real, W)
                b64 = ti.Vector.zero(ti.f64, W)
                f0 = ti.Vector.zero(ti.f64, W)
                bound_x = ti.Vector.zero(ti.f64, W)
                bound_d = ti.Vector.zero(ti.f64, W)
                dstat = ti.Vector.zero(ti.f64, m * W)
                phi = ti.Vector.zero(real, NRIG * n * W)
                pw = ti.Vector.zero(real, NRIG * n * W)
                # translational parameters (size 1 when unused)
                gcval = ti.Vector.zero(real, NGC * W)
                d0v = ti.Vector.zero(real, m * W)
                ktv = ti.Vector.zero(real, max(NKE, 1) * W)
                ctv = ti.Vector.zero(real, max(NKE, 1) * W)
                supg = ti.Vector.zero(real, NSG * W)
                supk = ti.Vector.zero(real, max(NSUP, 1) * W)
                supc = ti.Vector.zero(real, max(NSUP, 1) * W)
                sups0 = ti.Vector.zero(real, max(NSUP, 1) * W)
                x = ti.Vector.zero(real, n * W)
                xd = ti.Vector.zero(real, n * W)
                has_te = load_parameters(pr, init, g, minv, fext, gval, kt, ct, cm, b, da, h, b64, f0, bound_x,
                                         bound_d, dstat, phi, pw, gcval, d0v, ktv, ctv, supg, supk, supc, sups0, x, xd)
                jph = ti.Vector.zero(ti.f64, NJ * W)
                jkind = ti.Vector.zero(ti.i32, nk * W)
                if ti.static(SPLIT):
                    jump_positions(pr, g, jph, jkind)
                fill_table(pr, g, slot, ktab, tkey, tvalid, Sl, Smax)
                tvalid = 1
                sts = ti.Vector.zero(ti.f64, NS * MW)            # index stat MW + mesh W + lane
                d_prev = ti.Vector.zero(ti.f64, m * W)
                dc_prev = ti.Vector.zero(ti.f64, m * W)       # coast deflection (translational)
                r_prev = ti.Vector.zero(ti.f64, m * W)        # rate and stiffness of the last record sample
                k_prev = ti.Vector.zero(ti.f64, m * W)
                jtouch = ti.Vector.zero(ti.i32, m * W)        # the last step met a jump of the half-mesh
                tst = ti.Vector.zero(ti.f64, NTOB * W)        # translational reductions, index c W + lane
                reset_reductions(slot, fold, Smax, sts, tst)
                st = ti.Vector.zero(ti.i32, W)
                st_tau = ti.Vector.zero(ti.f64, W)
                lsum = ti.Vector.zero(ti.f64, W)

                # Stiffness, TE and TE rate at the three stage points of the current step (0: start,
                # 1: half step, 2: end): kb[(3 point + quantity) MW + mesh W + lane], the table's layout.
                kb = ti.Vector.zero(real, 9 * MW)
                row0 = ktab[slot, 0]
                for c in ti.static(range(3 * MW)):
                    kb[c] = ti.cast(row0[c], real)
                dcur = ti.Vector.zero(real, m * W)
                dccur = ti.Vector.zero(real, m * W)
                rcur = ti.Vector.zero(real, m * W)
                Fcur = ti.Vector.zero(real, m * W)
                xs = ti.Vector.zero(real, n * W)
                xds = ti.Vector.zero(real, n * W)
                sx = ti.Vector.zero(real, n * W)
                sv = ti.Vector.zero(real, n * W)
                vx = ti.Vector.zero(real, n * W)
                vxd = ti.Vector.zero(real, n * W)
                vxs = ti.Vector.zero(real, n * W)
                vxds = ti.Vector.zero(real, n * W)
                stx = ti.Vector.zero(real, n * W)
                stv = ti.Vector.zero(real, n * W)
                if ti.static(LYAP):
                    tangent_start(vx, pw, phi)

                # ---- the time loop
                kk = 0
                live = 1
                while kk <= max_end and live == 1:
                    table_rows(ktab, slot, kb, rl, uni_s, has_te)
                    act = ti.Vector.zero(ti.i32, W)          # the lane's record window holds this sample
                    any_ly, n_rec, n_end, n_edge0 = sample_flags(kk, TSl, NRl, ENDl, ly0l, rl, act)
                    stage_start(x, xd, xs, xds, sx, sv, vx, vxd, vxs, vxds, stx, stv)
                    hs = h
                    sa = ti.Vector.zero(ti.f64, W)
                    sb = ti.Vector.zero(ti.f64, W)
                    kend = ti.Vector.zero(real, 3 * MW)
                    endj = ti.Vector.zero(ti.i32, W)
                    need = ti.Vector.zero(ti.i32, W)
                    any_split = 0
                    if ti.static(SPLIT):
                        any_split = first_substep(pr, g, jph, jkind, rl, Sl, h, hs, sb, endj, need, kend, kb)
                    stage = 0
                    send = 4
                    while stage < send:
                        # ---- one RK4 stage (four per sub-step), the samples at stage 0 of a step
                        sst = stage % 4
                        po = ti.select(sst == 0, 0, ti.select(sst == 3, 2, 1)) * 3 * MW
                        wgt = ti.cast(ti.select((sst == 0) | (sst == 3), 1.0, 2.0), real)
                        cnext = ti.cast(ti.select(sst == 2, 1.0, 0.5), real)
                        state_stage(po, wgt, cnext, hs, fext, minv, kb, gval, gcval, d0v, kt, ct, ktv, ctv, cm, b,
                                    da, x, xd, xs, xds, sx, sv, dcur, dccur, rcur, Fcur)
                        if ti.static(LYAP):
                            if any_ly == 1:
                                tangent_stage(po, wgt, cnext, hs, minv, kb, gval, kt, ct, cm, b, da, dcur, vx, vxd,
                                              vxs, vxds, stx, stv)
                        if stage == 0 and n_end > 0:
                            end_sample(kk, ENDl, NRl, Sl, rowl, h, b64, bound_d, dcur, dccur, rcur, d_prev,
                                       dc_prev, x, xd, sts, st, st_tau, poinc, final, kb, r_prev, k_prev, jtouch,
                                       cm, da, f0)
                        if stage == 0 and n_rec > 0:
                            sample_reductions(kk, act, TSl, f0, b64, dcur, dccur, Fcur, d_prev, dc_prev, sts, rcur,
                                              kb, r_prev, k_prev, jtouch, h, cm, da)
                            if ti.static(SPLIT):
                                touch_flags(jtouch, jph, rl, Sl)
                            if ti.static(TR):
                                translational_reductions(act, f0, Fcur, x, xd, sups0, supg, supk, supc, tst)
                            fold_sample(slot, fold, uni, Smax, act, Sl, rq, dcur, dstat)
                            if n_edge0 > 0:
                                section_points(kk, act, TSl, rowl, rl, Sl, dcur, rcur, poinc)
                            if has_series == 1:
                                series_sample(kk, act, TSl, serl, dec, n_series, f0, dcur, Fcur, x, xd, series)
                        if ti.static(SPLIT):
                            if sst == 3 and any_split == 1:
                                if next_substep(pr, g, kk, jph, jkind, rl, Sl, act, h, hs, sa, sb, kb, gval, gcval,
                                                d0v, b, cm, da, f0, sts, ly0l, ENDl, x, xd, sx, sv, vx, vxd, stx,
                                                stv) == 1:
                                    stage_start(x, xd, xs, xds, sx, sv, vx, vxd, vxs, vxds, stx, stv)
                                    send += 4
                        stage += 1
                    for l in range(W):
                        rk4_combine(l, kk, hs, ly0l, ENDl, x, xd, sx, sv, vx, vxd, stx, stv)
                    if ti.static(SPLIT):
                        if any_split == 1:
                            for l in range(W):
                                if endj[l] == 1 and act[l] == 1:
                                    # The step ends on a jump: its left-hand force joins the peaks (the
                                    # right-hand one is the next sample).
                                    if ti.static(TR):
                                        flank_jump_peaks(l, 2, kb, x, xd, gval, gcval, d0v, cm, b, da, f0, sts)
                                    else:
                                        dj = ti.Vector.zero(real, m)
                                        rj = ti.Vector.zero(real, m)
                                        jump_deflections(l, kb, gval, x, xd, dj, rj)
                                        jump_peaks(l, kb, 2, dj, rj, b, cm, da, f0, sts)
                            for c in ti.static(range(3 * MW)):
                                kb[6 * MW + c] = kend[c]
                    for c in range(3 * MW):
                        kb[c] = kb[6 * MW + c]
                    kk += 1
                    if next_clocks(rl, Sl) > 0:
                        if period_ends(kk, rl, ENDl, TSl, ly0l, h, bound_x, pw, phi, x, xd, vx, vxd, st, st_tau,
                                       lsum) == 0:
                            live = 0                         # every lane diverged or done: leave the loop

                # ---- outputs of the pack
                hacc = ti.Vector.zero(ti.f64, LH * QH * 2 * MW)
                harmonics(slot, fold, Smax, Sl, uni_s, hacc)
                write_outputs(lint, g, hacc, sts, st, st_tau, lsum, tst, harm, stats, status, status_tau, lyap,
                              tout)
                g = ti.atomic_add(queue[0], 1)

    return run
