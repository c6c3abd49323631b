"""Ensemble driver: many variants through the Taichi RK4 kernel at once (docs/model.md sections 3 and 5).

The driver assembles every variant (:func:`herringbone.model.assembly.assemble`), resolves its run settings
(:func:`herringbone.parameters.run_settings.resolve_run` with the modal data of :mod:`herringbone.model.modes`),
packs the dimensionless per-variant parameters into numpy arrays, groups variants by kernel shape (topology,
N, halves), chunks each group to a memory budget, packs each chunk's variants into SIMD lanes
(:func:`lane_packs`, :func:`integrate_rows`), calls the kernel and turns its running reductions into
the metrics of :mod:`herringbone.integrate.metrics`.

Memory: per variant O(states + P x meshes + meshes x L x Q) numbers (parameters, state, reductions,
Poincare points, harmonics), independent of the number of steps and of the steps per period; about
18 kB for the paper's set with P = 48 (:func:`bytes_per_variant`). The stiffness/TE table of one mesh
period (3 m (2 S + 1) numbers per lane) and the folded Fourier sums (m S Q (Q + 1) / 2 per lane) are
work rows of the kernel's worker slots, one slot per thread, reused pack after pack
(:func:`slot_bytes`: about 0.39 MB per slot at S = 64). :data:`DEFAULT_MEMORY_BUDGET_MB` bounds one
chunk. Time series are stored only for the rows asked for, decimated.

Preparation is proportional to what differs (:mod:`herringbone.integrate.preparation`): models,
modes, default run settings, static states and the structural part of the parameter rows are computed
once per distinct structure and shared by the variants that repeat it (a speed x backlash grid has one),
the per-variant parameters and the results are computed with numpy over the stacked arrays of a chunk.
``share_preparation=False`` prepares each variant on its own; both give the same numbers bit for bit.

Results are bit-identical whatever the batch size, chunking or order: each variant is integrated in
one SIMD lane from its own parameters, lanes never mix, and every lane runs the same compiled code.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from herringbone.integrate.jumps import has_jumps
from herringbone.integrate.metrics import PER_MESH_METRICS, detect_periods, kind_columns, mesh_columns, regime_of
from herringbone.integrate.packing import pack_variant
from herringbone.integrate.preparation import (
    Preparation,
    assemble_all,
    is_translational,
    shape_key,
    translational_pattern,
    twist_pairs,
)
from herringbone.integrate.taichi_trace import shorten_source_info
from herringbone.integrate.translational_series import translational_series
from herringbone.model.assembly import Model, assemble
from herringbone.model.modes import modal_analysis, slowest_decay_rate
from herringbone.model.stiffness import SPUR_EPS_BETA, n_pair_terms
from herringbone.model.translational import translational_column_names, translational_columns
from herringbone.parameters.gearset import GearSet
from herringbone.parameters.run_settings import DEFAULT_MEMORY_BUDGET_MB, ResolvedRun, RunSettings, resolve_run

UM = 1e-6
MIN_PAIR_TERMS = 4                 # one compiled trapezoid sum serves every contact ratio up to 3
# Largest Lyapunov exponent per mesh period above which a non-periodic response is called chaotic; a
# finite-time estimate over 48 periods of a quasi-periodic orbit scatters by about +-0.005.
CHAOS_LYAPUNOV_PER_PERIOD = 0.01

_TI_LOCK = threading.Lock()
_TI_READY = False
_TI_THREADS = 1
OFFLINE_CACHE_SUBDIR = "herringbone-bd1-llvm-opt"


def _default_ti_cache() -> str:
    base = os.environ.get("TI_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache", "taichi")
    return os.path.join(base, "ticache")


def ensure_taichi(threads: int | None = None) -> None:
    """Initialise Taichi once per process (CPU, f64 default), never at import time.

    The block settings follow ANCHORS.md: Taichi's default CPU loop gives each thread a chunk of at
    least 512 iterations, which leaves one core idle for small batches; block size 1 without the
    adaptive split keeps both cores busy (the ensemble kernel loops over one worker slot per thread).

    Taichi's own IR optimiser is off (``advanced_optimization=False``): its store-to-load forwarding
    took 25 of the 28 s of the old scalar kernel's cold compile, and on the lane kernel it gains
    nothing that LLVM's optimiser (which vectorises the lane loops) does not do anyway: the lane kernel
    compiles in 10-12.5 s with it off and 87 s with it on, and runs at the same speed.
    """
    global _TI_READY, _TI_THREADS
    with _TI_LOCK:
        if _TI_READY:
            return
        import taichi as ti

        shorten_source_info()
        kw = dict(arch=ti.cpu, default_fp=ti.f64, default_ip=ti.i32, fast_math=True,
                  advanced_optimization=False, unrolling_limit=0,
                  make_cpu_multithreading_loop=False, cpu_block_dim_adaptive=False, default_cpu_block_dim=1,
                  offline_cache=True, log_level=ti.WARN)
        if not os.environ.get("TI_OFFLINE_CACHE_FILE_PATH"):
            # Taichi 1.7.4's offline-cache key leaves out make_cpu_multithreading_loop and the block
            # settings: a kernel compiled once with the defaults (each thread a contiguous chunk of
            # >= 512 variants) is loaded back under these settings too, and batches below 1024 variants
            # then run on one thread. A cache directory of our own holds only kernels built with them
            # (and with the optimiser setting above, which the key may leave out as well).
            kw["offline_cache_file_path"] = os.path.join(_default_ti_cache(), OFFLINE_CACHE_SUBDIR)
        if threads:
            kw["cpu_max_num_threads"] = int(threads)
        ti.init(**kw)
        _TI_THREADS = int(threads) if threads else (os.cpu_count() or 1)
        _TI_READY = True


def worker_slots() -> int:
    """Worker slots of the kernel (one per Taichi thread): each has its own work rows."""
    return max(_TI_THREADS, 1)


# ---------------------------------------------------------------------------------------- results
@dataclass
class BatchResult:
    """Raw per-variant arrays of one batch (physical units). Meshes are padded with NaN to the largest
    mesh count of the batch when topologies are mixed; ``mesh_names[v]`` names variant v's meshes.

    per_mesh[metric]: (V, meshes) for metric in herringbone.integrate.metrics.PER_MESH_METRICS;
    poincare_defl_um, poincare_rate_mm_s: (V, P, meshes), the section at the end of each record period;
    harmonics_um: (V, meshes, L, Q) amplitude 2|c| at l f_m / q; final_q_m, final_qd_m_s: (V, n)
    (padded); status: 'ok' | 'diverged' | 'failed'; diverged_at_s: time of divergence (NaN if none);
    period: (V,) int; lyapunov_1_s: (V,) (NaN unless requested); series: {row: dict of arrays}.
    """

    models: list
    runs: list
    mesh_names: list
    per_mesh: dict
    poincare_defl_um: np.ndarray
    poincare_rate_mm_s: np.ndarray
    harmonics_um: np.ndarray
    final_q_m: np.ndarray
    final_qd_m_s: np.ndarray
    status: np.ndarray
    status_detail: list
    diverged_at_s: np.ndarray
    period: np.ndarray
    lyapunov_1_s: np.ndarray
    series: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)     # seconds: 'prepare' (assembly, modes, packing), 'kernel', 'results'
    # per variant, the translational columns of docs/model.md (8.14), (8.18)-(8.22) ({} for rotational rows)
    extra_columns: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.models)

    def final_state(self, v: int) -> tuple[np.ndarray, np.ndarray]:
        """(q, qd) of variant v at the end of its record window: a start for ``initial_state: previous``."""
        n = self.models[v].n_coords
        return self.final_q_m[v, :n].copy(), self.final_qd_m_s[v, :n].copy()

    def dynamics(self) -> np.ndarray:
        """periodic | quasi_periodic | chaotic | aperiodic (docs/model.md (5.11)); '' where not ok."""
        out = []
        for v in range(len(self)):
            if self.status[v] != "ok":
                out.append("")
            elif self.period[v] > 0:
                out.append("periodic")
            elif np.isfinite(self.lyapunov_1_s[v]):
                per_period = self.lyapunov_1_s[v] * self.models[v].T_m
                out.append("chaotic" if per_period > CHAOS_LYAPUNOV_PER_PERIOD else "quasi_periodic")
            else:
                out.append("aperiodic")
        return np.array(out, dtype=object)

    def rows(self) -> list[dict]:
        """One dict of docs/model.md section 7 result columns per variant (metrics, regime, period, ...)."""
        out: list[dict] = [{} for _ in range(len(self))]
        for members, cols in self._column_groups():
            keys = list(cols)
            for c, v in enumerate(members):
                row = {k: cols[k][c] for k in keys}
                if row["lyapunov_1_s"] is None:
                    del row["lyapunov_1_s"]
                out[v] = row
        return out

    def columns(self) -> dict[str, list]:
        """The result columns of :meth:`rows`, one list per column over all variants (None where a
        column does not apply to a variant's topology or, for lyapunov_1_s, was not computed)."""
        V = len(self)
        out: dict[str, list] = {}
        for members, cols in self._column_groups():
            if members == list(range(V)):
                out.update(cols)                       # one group of all variants in order: its lists
                continue
            for k, vals in cols.items():
                col = out.get(k)
                if col is None:
                    col = out[k] = [None] * V
                for c, v in enumerate(members):
                    col[v] = vals[c]
        return out

    def _column_groups(self):
        """(variant indices, {column: values}) per group of variants with the same meshes, each column
        computed over the group's stacked arrays (the values of the per-variant formulas)."""
        dyn = self.dynamics()
        groups: dict = {}
        for v, model in enumerate(self.models):
            key = (model.mesh_names, model.kinds, model.kind_index.tobytes(), is_translational(model))
            groups.setdefault(key, []).append(v)
        for members in groups.values():
            model = self.models[members[0]]
            idx = np.asarray(members, dtype=np.int64)
            m = model.n_meshes
            pm = {k: np.asarray(a[idx, :m], dtype=float) for k, a in self.per_mesh.items()}
            cols: dict[str, list] = {}
            for k, val in kind_columns(pm, model.kind_index, model.kinds).items():
                cols[k] = np.asarray(val, dtype=float).tolist()
            for k, val in mesh_columns(pm, model.mesh_names).items():
                cols[k] = np.asarray(val, dtype=float).tolist()
            ok = self.status[idx] == "ok"
            regime = regime_of(pm["sep_frac"], pm["back_frac"])
            cols["regime"] = [str(r) if o else "" for r, o in zip(regime, ok)]
            cols["period"] = np.asarray(self.period[idx], dtype=np.int64).tolist()
            cols["dynamics"] = [str(d) for d in dyn[idx]]
            cols["lyapunov_1_s"] = [float(x) if np.isfinite(x) else None for x in self.lyapunov_1_s[idx]]
            cols["status"] = [str(x) for x in self.status[idx]]
            runs = [self.runs[v] for v in members]
            cols["status_detail"] = ["; ".join([d for d in [self.status_detail[v], *run.notes] if d])
                                     for v, run in zip(members, runs)]
            cols["steps_per_period"] = [run.steps_per_period for run in runs]
            cols["transient_periods"] = [run.transient_periods for run in runs]
            cols["record_periods"] = [run.record_periods for run in runs]
            cols["initial_state"] = [run.initial_state for run in runs]
            cols["mesh_frequency_hz"] = [self.models[v].omega_m / (2.0 * math.pi) for v in members]
            if self.extra_columns:
                names: dict = {}
                for v in members:
                    names.update(dict.fromkeys(self.extra_columns[v]))
                for k in names:
                    cols[k] = [self.extra_columns[v].get(k) for v in members]
            yield members, cols


# ---------------------------------------------------------------------------------------- packing
def resolve_for(model: Model, settings: RunSettings) -> ResolvedRun:
    """Steps from the highest natural frequency, transient from the slowest modal decay (docs/model.md (5.1), (5.2))."""
    modes = modal_analysis(model)
    return resolve_run(settings, model.T_m, max(m.frequency_hz for m in modes), slowest_decay_rate(modes),
                       has_jumps(model))


def kernel_shape_of(model: Model, *, n_terms: int, harmonics: int, subharmonics: int, precision: str,
                    lyapunov: bool):
    """The compile-time structure of a model's topology (see herringbone.integrate.kernels.rk4.KernelShape)."""
    from herringbone.integrate.kernels.rk4 import KernelShape

    g_cols = tuple(tuple(int(c) for c in np.flatnonzero(row != 0.0)) for row in model.G)
    extra = {}
    if is_translational(model):
        gc, ke, sup, bp, grp, orb, ax, nr = translational_pattern(model)
        pairs = ()
        extra = dict(translational=True, gc_cols=gc, k_entries=ke, sup_cols=sup, bearing_pairs=bp, groups=grp,
                     orbit=orb, axial=ax, n_rigid=nr)
    else:
        pairs = twist_pairs(model)
    return KernelShape(n=model.n_coords, g_cols=g_cols, pairs=pairs,
                       kind_of=tuple(int(k) for k in model.kind_index), n_kinds=len(model.kinds),
                       n_terms=n_terms, harmonics=harmonics, subharmonics=subharmonics,
                       precision=precision, lyapunov=bool(lyapunov),
                       split_jumps=has_jumps(model), **extra)


def n_terms_for(models: Sequence[Model]) -> int:
    need = MIN_PAIR_TERMS
    for mdl in models:
        for wf in mdl.waveforms:
            if wf.code == 0:
                eb = wf.eb if wf.eb > SPUR_EPS_BETA else 0.0
                need = max(need, n_pair_terms(wf.ea, eb))
    return need


def ktab_shape(shape, slots: int, steps_per_period: int) -> tuple[int, int, int]:
    """The kernel's work table of stiffness, TE and TE rate at the 2 S + 1 stage times of one mesh
    period, one row of (2 S + 1) x 3 x meshes x lanes numbers per worker slot, refilled for a pack
    unless its lanes repeat the table parameters of the slot's previous pack."""
    from herringbone.integrate.kernels.rk4 import shape_lanes

    return (slots, 2 * int(steps_per_period) + 1, 3 * shape.m * shape_lanes(shape))


def fold_shape(shape, slots: int, steps_per_period: int) -> tuple[int, int, int]:
    """The kernel's folded Fourier sums: for q = 1..Q the sums of delta - static per residue of the
    sample index modulo q S, S Q (Q + 1) / 2 x meshes x lanes numbers per worker slot."""
    from herringbone.integrate.kernels.rk4 import shape_lanes

    Q = shape.subharmonics
    return (slots, max(int(steps_per_period) * Q * (Q + 1) // 2, 1), shape.m * shape_lanes(shape))


_SCRATCH = threading.local()


def scratch(name: str, shape: tuple[int, ...]) -> np.ndarray:
    """A C-contiguous work array of ``shape`` for the kernel, kept per calling thread and reused by
    later calls whose rows have the same size.

    The kernel overwrites what it uses. Fresh pages cost a page fault each on first touch, which a
    reused array pays once."""
    pool = getattr(_SCRATCH, "pool", None)
    if pool is None:
        pool = _SCRATCH.pool = {}
    buf = pool.get(name)
    if buf is None or buf.shape[1:] != tuple(shape[1:]) or buf.shape[0] < shape[0]:
        buf = np.zeros(shape)
        pool[name] = buf
    return buf[:shape[0]]


def release_scratch() -> None:
    """Drop this thread's kernel work arrays (they are otherwise kept for the next batch)."""
    _SCRATCH.pool = {}


def bytes_per_variant(shape, record_periods: int) -> int:
    """Kernel memory of one variant: parameters (in its pack), initial and final state, reductions,
    harmonics and Poincare points. Independent of the steps (per period and in all)."""
    from herringbone.integrate.kernels.rk4 import N_LINT, N_PINT, N_STATS, param_layout

    m, n = shape.m, shape.n
    words = (param_layout(shape)["_size"][0] + 2 * n * 2 + m * N_STATS + m * shape.harmonics * shape.subharmonics * 2
             + record_periods * m * 2 + 2)
    return 8 * words + 4 * (N_PINT + N_LINT + 1)


def slot_bytes(shape, steps_per_period: int) -> int:
    """Work memory of one worker slot: its stiffness/TE table and folded Fourier sums (all lanes)."""
    return 8 * (int(np.prod(ktab_shape(shape, 1, steps_per_period)))
                + int(np.prod(fold_shape(shape, 1, steps_per_period))))


def lane_packs(pint: np.ndarray, lanes: int = 4) -> np.ndarray:
    """Rows grouped into packs of ``lanes`` for the kernel: (packs, lanes) row indices, -1 for padding.

    A pack's lanes run one time loop to the longest of them, so rows are sorted by steps per period,
    transient and record periods before they are cut into packs: a grid design fills whole packs with
    equal step counts (one shared clock), a space-filling design (every speed its own steps) packs
    neighbours whose runs differ little. Costlier packs come first so that the worker slots finish
    together. Which rows share a pack never changes a row's results."""
    from herringbone.integrate.kernels.rk4 import PI_DECIMATE, PI_RECORD, PI_STEPS, PI_TRANSIENT

    LANES = int(lanes)
    V = pint.shape[0]
    dec, S, T, P = (pint[:, k].astype(np.int64) for k in (PI_DECIMATE, PI_STEPS, PI_TRANSIENT, PI_RECORD))
    order = np.lexsort((np.arange(V), P, T, S, dec))
    # Cut the sorted rows into packs, starting a new pack where the decimation changes.
    starts = [0]
    for i in np.flatnonzero(np.diff(dec[order])) + 1:
        starts.append(int(i))
    starts.append(V)
    packs = []
    for a_, b_ in zip(starts[:-1], starts[1:]):
        seg = order[a_:b_]
        pad = (-len(seg)) % LANES
        packs.append(np.concatenate([seg, np.full(pad, -1, dtype=np.int64)]).reshape(-1, LANES))
    packs = np.concatenate(packs) if packs else np.zeros((0, LANES), dtype=np.int64)
    src = np.where(packs >= 0, packs, packs[:, :1])
    cost = (S[src] * (T[src] + P[src])).max(axis=1)
    return packs[np.argsort(-cost, kind="stable")]


def integrate_rows(kernel, shape, pr: np.ndarray, pint: np.ndarray, init: np.ndarray, *, record_periods: int,
                   n_series: int = 1, series_slots: int = 0) -> dict:
    """Run the kernel on rows of packed parameters (:func:`pack_variant`), one row per variant: packs
    the rows into lanes, provides the worker slots' work rows and returns the raw per-row outputs
    (dimensionless, the kernel's layout): stats, harm, poinc, final, status, status_tau, lyap, series
    ((slots, samples, m, 2): delta, Kv per mesh; a translational shape adds n columns of the state x, x')."""
    from herringbone.integrate.kernels.rk4 import (
        LI_RECORD,
        LI_ROW,
        LI_SERIES,
        LI_STEPS,
        LI_TRANSIENT,
        N_LINT,
        N_STATS,
        PI_RECORD,
        PI_SERIES_SLOT,
        PI_STEPS,
        PI_TRANSIENT,
        shape_lanes,
    )

    V = pr.shape[0]
    m, n = shape.m, shape.n
    out = dict(stats=np.zeros((V, m, N_STATS)), harm=np.zeros((V, shape.harmonics * shape.subharmonics * m * 2)),
               poinc=np.full((V, max(record_periods, 1), m, 2), np.nan), final=np.zeros((V, 2 * n)),
               status=np.zeros(V, dtype=np.int32), status_tau=np.zeros(V), lyap=np.zeros(V),
               series=np.full((max(series_slots, 1), max(n_series, 1), m + (n if shape.translational else 0), 2),
                              np.nan),
               tout=np.zeros((V, max(shape.tout_layout["_size"][0], 1))))
    if not V:
        return out
    packs = lane_packs(pint, shape_lanes(shape))
    src = np.where(packs >= 0, packs, packs[:, :1])             # padding lanes repeat the pack's first row
    pr3 = np.ascontiguousarray(pr[src].transpose(0, 2, 1))
    init3 = np.ascontiguousarray(init[src].transpose(0, 2, 1))
    pint_g = np.ascontiguousarray(pint[src[:, 0]])
    lint = np.zeros((len(packs), packs.shape[1], N_LINT), dtype=np.int32)
    lint[:, :, LI_ROW] = packs
    lint[:, :, LI_SERIES] = np.where(packs >= 0, pint[src, PI_SERIES_SLOT], -1)
    lint[:, :, LI_STEPS] = pint[src, PI_STEPS]
    lint[:, :, LI_TRANSIENT] = pint[src, PI_TRANSIENT]
    lint[:, :, LI_RECORD] = pint[src, PI_RECORD]
    s_max = int(pint[:, PI_STEPS].max())
    slots = worker_slots()
    ktab = scratch("ktab", ktab_shape(shape, slots, s_max))
    fold = scratch("fold", fold_shape(shape, slots, s_max))
    queue = np.zeros(1, dtype=np.int32)
    kernel(pr3, pint_g, lint, init3, out["stats"], out["harm"], out["poinc"], out["final"], out["status"],
           out["status_tau"], out["lyap"], out["series"], ktab, fold, queue, out["tout"])
    return out


# ---------------------------------------------------------------------------------------- running
def run_batch(items: Sequence[GearSet | Model], settings: RunSettings | Sequence[RunSettings] | None = None, *,
              initial_states: Sequence | None = None, time_series_rows: Sequence[int] = (), decimate: int = 1,
              threads: int | None = None, share_preparation: bool = True) -> BatchResult:
    """Integrate a batch of variants with fixed-step RK4 and reduce their record windows (docs/model.md section 5).

    items: GearSet or assembled Model per variant; they may differ in every parameter, including the
      topology and the number of planets (variants are grouped by kernel shape; each shape compiles
      once per process and precision).
    settings: one RunSettings for all, or one per variant (steps per period, transient, record window,
      L harmonics, Q subharmonics, period test, precision, Lyapunov exponent); a variant's own steps
      per period is ``dataclasses.replace(settings, steps_per_period=S)``. ``precision`` is 'f64' or
      'f32' (state and arithmetic; reductions accumulate in f64); ``lyapunov`` also integrates a
      tangent vector for the largest Lyapunov exponent (1/s). The kernel arrays of one chunk stay
      below the smallest ``memory_budget_mb`` of the batch.
    initial_states: None, or per variant None | (q_m, qd_m_s) in physical coordinates (a neighbour's
      :meth:`BatchResult.final_state` for ``initial_state: previous``); the rigid-mode content is removed.
    time_series_rows: indices of the variants whose record window is kept, every ``decimate`` steps:
      result.series[row] = {'t_s', 'delta_um', 'kv', 'force_n'} with arrays (samples, meshes); a
      translational row adds the bodies' translations and support forces, (samples,) each
      (:mod:`herringbone.integrate.translational_series`).
    share_preparation: compute geometry, modes, default run settings, static states and the
      structural kernel parameters once per distinct structure (:mod:`herringbone.integrate.preparation`);
      False prepares every variant on its own (the same numbers, bit for bit, only slower).
    """
    ensure_taichi(threads)

    from herringbone.integrate.kernels.rk4 import (
        N_PINT,
        N_STATS,
        PI_DECIMATE,
        PI_RECORD,
        PI_SERIES_SLOT,
        PI_STEPS,
        PI_TRANSIENT,
        STAT_BACK_KV_MIN,
        STAT_BACK_SUM,
        STAT_D_MAX,
        STAT_D_MIN,
        STAT_KV2_SUM,
        STAT_KV_MAX,
        STAT_KV_MIN,
        STAT_KV_SUM,
        STAT_SEP_SUM,
        STATUS_OK,
        get_kernel,
    )

    t_prep = time.perf_counter()
    timings = {"prepare": 0.0, "kernel": 0.0}
    if share_preparation:
        models = assemble_all(items)
    else:
        models = [it if isinstance(it, Model) or is_translational(it) else assemble(it) for it in items]
    prep = Preparation(models) if share_preparation else None
    V = len(models)
    if isinstance(settings, RunSettings) or settings is None:
        settings_list = [settings or RunSettings()] * V
    else:
        settings_list = list(settings)
    if len(settings_list) != V:
        raise ValueError(f"{len(settings_list)} run settings for {V} variants")
    if prep is not None:
        runs = prep.resolve(settings_list)
    else:
        runs = [resolve_for(mdl, st) for mdl, st in zip(models, settings_list)]
    memory_budget_mb = min((st.memory_budget_mb for st in settings_list), default=DEFAULT_MEMORY_BUDGET_MB)
    prev = list(initial_states) if initial_states is not None else [None] * V
    series_rows = [int(r) for r in time_series_rows]
    dec = max(int(decimate), 1)

    m_max = max(m.n_meshes for m in models) if V else 0
    n_max = max(m.n_coords for m in models) if V else 0
    P_max = max(r.record_periods for r in runs) if V else 0
    L_max = max(r.harmonics for r in runs) if V else 0
    Q_max = max(r.subharmonics for r in runs) if V else 0
    per_mesh = {k: np.full((V, m_max), np.nan) for k in PER_MESH_METRICS}
    pdefl = np.full((V, P_max, m_max), np.nan)
    prate = np.full((V, P_max, m_max), np.nan)
    harm_out = np.full((V, m_max, L_max, Q_max), np.nan)
    fq = np.full((V, n_max), np.nan)
    fqd = np.full((V, n_max), np.nan)
    status = np.array(["ok"] * V, dtype=object)
    detail = [""] * V
    div_t = np.full(V, np.nan)
    period = np.zeros(V, dtype=np.int64)
    lyap = np.full(V, np.nan)
    series = {}
    extra: list[dict] = [{} for _ in range(V)]
    refused = {}
    for v, (mdl, run) in enumerate(zip(models, runs)):
        if is_translational(mdl):
            extra[v] = dict.fromkeys(translational_column_names(mdl), math.nan)
            # docs/model.md section 8, "Time integration": what the kernel does not carry
            if not mdl.mass_is_diagonal:
                refused[v] = ("model: the ensemble kernel needs a diagonal mass matrix; rigid pins on a floating "
                              "carrier with unequally spaced planets couple it (use the reference integrator)")
            elif run.lyapunov:
                refused[v] = "lyapunov: the Lyapunov tangent is not available for model 'translational'"
    for v, why in refused.items():
        status[v] = "failed"
        detail[v] = why

    # Group by kernel shape: same topology, N, halves, L, Q, precision, tangent -> one compiled kernel.
    groups: dict = {}
    for v, (mdl, run) in enumerate(zip(models, runs)):
        if v in refused:
            continue
        if prep is not None:
            key = prep.group_key(v, run.harmonics, run.subharmonics)
        else:
            key = shape_key(mdl) + (run.harmonics, run.subharmonics)
        key = key + (run.precision, run.lyapunov)
        groups.setdefault(key, []).append(v)

    for key, members in groups.items():
        gm = [models[v] for v in members]
        shape = kernel_shape_of(gm[0], n_terms=n_terms_for(gm), harmonics=key[-4], subharmonics=key[-3],
                                precision=key[-2], lyapunov=key[-1])
        kernel = get_kernel(shape)
        P_g = max(runs[v].record_periods for v in members)
        per_var = bytes_per_variant(shape, P_g)
        work = worker_slots() * slot_bytes(shape, max(runs[v].steps_per_period for v in members))
        chunk = max(1, int(max(memory_budget_mb * 1e6 - work, 0.0) // per_var))
        timings["prepare"] += time.perf_counter() - t_prep
        for c0 in range(0, len(members), chunk):
            idx = members[c0:c0 + chunk]
            _run_chunk(kernel, shape, idx, models, runs, prev, series_rows, dec, P_g,
                       per_mesh, pdefl, prate, harm_out, fq, fqd, status, detail, div_t, lyap, series,
                       timings=timings, prep=prep, extra=extra,
                       consts=dict(N_PINT=N_PINT, N_STATS=N_STATS, PI_DECIMATE=PI_DECIMATE, PI_RECORD=PI_RECORD,
                                   PI_SERIES_SLOT=PI_SERIES_SLOT, PI_STEPS=PI_STEPS, PI_TRANSIENT=PI_TRANSIENT,
                                   STATUS_OK=STATUS_OK, STAT=(STAT_KV_MAX, STAT_KV_MIN, STAT_KV_SUM,
                                                              STAT_KV2_SUM, STAT_BACK_KV_MIN, STAT_D_MAX,
                                                              STAT_D_MIN, STAT_SEP_SUM, STAT_BACK_SUM)))
    # docs/model.md (5.10) for the variants that ran, over the stacked points of equal record window and meshes
    by_window: dict = {}
    for v in range(V):
        if status[v] == "ok":
            by_window.setdefault((runs[v].record_periods, models[v].n_meshes), []).append(v)
    for (P, m), vs in by_window.items():
        iv = np.asarray(vs, dtype=np.int64)
        period[iv] = detect_periods(pdefl[iv, :P, :m], prate[iv, :P, :m],
                                    np.array([runs[v].period_tol for v in vs], dtype=float),
                                    np.array([runs[v].period_max for v in vs], dtype=np.int64),
                                    np.array([models[v].omega_m for v in vs], dtype=float))
    return BatchResult(models=models, runs=runs, mesh_names=[m.mesh_names for m in models], per_mesh=per_mesh,
                       poincare_defl_um=pdefl, poincare_rate_mm_s=prate, harmonics_um=harm_out, final_q_m=fq,
                       final_qd_m_s=fqd, status=status, status_detail=detail, diverged_at_s=div_t,
                       period=period, lyapunov_1_s=lyap, series=series, timings=timings, extra_columns=extra)


def _run_chunk(kernel, shape, idx, models, runs, prev, series_rows, dec, P_g, per_mesh, pdefl, prate, harm_out,
               fq, fqd, status, detail, div_t, lyap, series, timings, consts, prep=None, extra=None):
    C = consts
    t_prep = time.perf_counter()
    Vc = len(idx)
    m, n = shape.m, shape.n
    LH, QH = shape.harmonics, shape.subharmonics
    if prep is not None:
        pr, init = prep.pack(idx, runs, shape, prev)
    else:
        rows = [pack_variant(models[v], runs[v], shape, prev[v]) for v in idx]
        pr = np.ascontiguousarray(np.array([r[0] for r in rows]))
        init = np.ascontiguousarray(np.array([r[1] for r in rows]))
    pint = np.zeros((Vc, C["N_PINT"]), dtype=np.int32)
    pint[:, C["PI_STEPS"]] = [runs[v].steps_per_period for v in idx]
    pint[:, C["PI_TRANSIENT"]] = [runs[v].transient_periods for v in idx]
    pint[:, C["PI_RECORD"]] = [runs[v].record_periods for v in idx]
    pint[:, C["PI_SERIES_SLOT"]] = -1
    pint[:, C["PI_DECIMATE"]] = dec
    slots = {}
    wanted = set(series_rows)
    for c, v in enumerate(idx):
        if v in wanted:
            slots[v] = len(slots)
            pint[c, C["PI_SERIES_SLOT"]] = slots[v]
    n_series = 1
    if slots:
        n_series = max((runs[v].record_periods * runs[v].steps_per_period - 1) // dec + 1 for v in slots)
    t0 = time.perf_counter()
    timings["prepare"] += t0 - t_prep
    raw = integrate_rows(kernel, shape, pr, pint, init, record_periods=P_g, n_series=n_series,
                         series_slots=len(slots))
    timings["kernel"] += time.perf_counter() - t0
    stats, harm, poinc, final = raw["stats"], raw["harm"], raw["poinc"], raw["final"]
    st, st_tau, ly, ser = raw["status"], raw["status_tau"], raw["lyap"], raw["series"]
    from herringbone.integrate.kernels.rk4 import param_layout

    lay = param_layout(shape)
    t_post = time.perf_counter()
    # Fast-math code may read a NaN parameter as an ordinary number (a NaN TE amplitude compares
    # equal to 0): non-finite inputs are refused here, not left to the kernel.
    finite = {k: np.isfinite(pr[:, o:o + ln]).all(axis=1) for k, (o, ln) in lay.items() if ln}
    bad = ~np.logical_and.reduce(list(finite.values())) if finite else np.zeros(Vc, dtype=bool)

    (S_MAX, S_MIN, S_SUM, S_SUM2, S_BACK, S_DMAX, S_DMIN, S_SEP, S_BACKF) = C["STAT"]
    iv = np.asarray(idx, dtype=np.int64)
    L = np.array([models[v].length_scale_m for v in idx])
    w = np.array([models[v].omega_ref for v in idx])
    T_m = np.array([models[v].T_m for v in idx])
    P_v = np.array([runs[v].record_periods for v in idx], dtype=np.int64)
    nrec = P_v * np.array([runs[v].steps_per_period for v in idx], dtype=np.int64)
    fq[iv, :n] = final[:, :n] * L[:, None]
    fqd[iv, :n] = final[:, n:] * L[:, None] * w[:, None]
    diverged = (st != C["STATUS_OK"]) & ~bad
    ok = ~bad & ~diverged
    for c in np.flatnonzero(bad):
        v = idx[c]
        status[v] = "failed"
        detail[v] = "non-finite parameter(s): " + ", ".join(k for k, f in finite.items() if not f[c])
    for c in np.flatnonzero(diverged):
        v = idx[c]
        status[v] = "diverged"
        div_t[v] = st_tau[c] / w[c]
        detail[v] = f"diverged at t = {div_t[v]:.6g} s"
    fq[iv[~ok], :n] = np.nan
    fqd[iv[~ok], :n] = np.nan
    c_ok = np.flatnonzero(ok)
    v_ok = iv[c_ok]
    s = stats[c_ok]
    Lo, nr = L[c_ok, None], nrec[c_ok, None]
    back = s[:, :, S_BACK]
    per_mesh["kv_max"][v_ok, :m] = s[:, :, S_MAX]
    per_mesh["kv_min"][v_ok, :m] = s[:, :, S_MIN]
    per_mesh["kv_mean"][v_ok, :m] = s[:, :, S_SUM] / nr
    per_mesh["kv_rms"][v_ok, :m] = np.sqrt(s[:, :, S_SUM2] / nr)
    per_mesh["kv_back_max"][v_ok, :m] = np.where(back < 1e299, np.maximum(0.0, -back), 0.0)
    per_mesh["dpp_um"][v_ok, :m] = (s[:, :, S_DMAX] - s[:, :, S_DMIN]) * Lo / UM
    per_mesh["sep_frac"][v_ok, :m] = s[:, :, S_SEP] / nr
    per_mesh["back_frac"][v_ok, :m] = s[:, :, S_BACKF] / nr
    hc = harm[c_ok].reshape(len(c_ok), LH, QH, m, 2)
    cplx = (hc[..., 0] + 1j * hc[..., 1]).transpose(0, 3, 1, 2) / nr[:, :, None, None]
    harm_out[v_ok, :m, :LH, :QH] = 2.0 * np.abs(cplx) * Lo[:, :, None, None] / UM
    for P in np.unique(P_v[c_ok]):
        sel = c_ok[P_v[c_ok] == P]
        vs = iv[sel]
        pdefl[vs, :P, :m] = poinc[sel, :P, :, 0] * L[sel, None, None] / UM
        prate[vs, :P, :m] = poinc[sel, :P, :, 1] * L[sel, None, None] * w[sel, None, None] / 1e-3
    if shape.lyapunov:
        lyap[v_ok] = ly[c_ok] / (P_v[c_ok] * T_m[c_ok])
    if shape.translational and extra is not None:
        tl = {k: v for k, v in shape.tout_layout.items() if k != "_size"}
        tout = raw["tout"]

        def part(c, name):
            o, ln = tl[name]
            return tout[c, o:o + ln]

        for c in c_ok:
            v = idx[c]
            F_scale = L[c] * w[c] * w[c]                   # scaled force -> N
            extra[v] = translational_columns(
                models[v], group_max_kv=part(c, "group"), kv_mean=per_mesh["kv_mean"][v, :m],
                support_max_n=part(c, "sup") * F_scale, bearing_max_n=np.sqrt(part(c, "bear")) * F_scale,
                orbit_max_m=float(np.sqrt(part(c, "orbit")[0]) * L[c]) if tl["orbit"][1] else math.nan,
                axial_max_m=part(c, "ax_max") * L[c], axial_min_m=part(c, "ax_min") * L[c])
    for c in c_ok:
        v = idx[c]
        if v not in slots:
            continue
        mdl, run = models[v], runs[v]
        Lc = mdl.length_scale_m
        ns = (int(nrec[c]) - 1) // dec + 1
        t0 = run.transient_periods * mdl.T_m
        data = ser[slots[v], :ns]
        kv = data[:, :m, 1]
        series[v] = {"t_s": t0 + np.arange(ns) * dec * run.step_s(mdl.T_m),
                     "delta_um": data[:, :m, 0] * Lc / UM, "kv": kv, "force_n": kv * mdl.F0}
        if shape.translational:
            # the kernel's state columns m + i (dimensionless x, x') in SI, then the bodies' series
            q_s = data[:, m:m + n, 0] * Lc
            qd_s = data[:, m:m + n, 1] * Lc * mdl.omega_ref
            series[v].update(translational_series(mdl, q_s, qd_s))
    timings["results"] = timings.get("results", 0.0) + time.perf_counter() - t_post


def convergence_check(items: Sequence[GearSet | Model],
                      settings: RunSettings | Sequence[RunSettings] | None = None, *, factor: int = 2):
    """Halve the step (``factor`` x the resolved steps per period) and compare the peak Kv (docs/model.md section 5).

    settings: one RunSettings for all, or one per variant (each variant is refined from its own
    resolved steps per period).

    Returns a pandas DataFrame, one row per variant: steps_per_period, steps_refined, kv_max (worst
    mesh) at both, and rel_change = max over meshes |kv_max_fine - kv_max| / |kv_max_fine|.
    """
    coarse = run_batch(items, settings)
    base = [settings or RunSettings()] * len(coarse) if isinstance(settings, RunSettings) or settings is None \
        else list(settings)
    fine_steps = [r.steps_per_period * factor for r in coarse.runs]
    fine = run_batch(coarse.models, [replace(st, steps_per_period=s) for st, s in zip(base, fine_steps)])
    rows = []
    for v in range(len(coarse)):
        a = coarse.per_mesh["kv_max"][v]
        b = fine.per_mesh["kv_max"][v]
        rel = float(np.nanmax(np.abs(b - a) / np.abs(b))) if coarse.status[v] == "ok" == fine.status[v] else np.nan
        rows.append({"steps_per_period": coarse.runs[v].steps_per_period, "steps_refined": fine_steps[v],
                     "kv_max": float(np.nanmax(a)), "kv_max_refined": float(np.nanmax(b)), "rel_change": rel,
                     "status": coarse.status[v] if coarse.status[v] != "ok" else fine.status[v]})
    return pd.DataFrame(rows)
