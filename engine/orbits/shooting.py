"""Periodic orbits by batched shooting, with Floquet multipliers (docs/model.md sections 3 and 5).

For many variants at once: Newton iterations on P^q(u) - u = 0, u the reduced state (y, y') at a
section t = n T_m (t = 0 the start of a tooth-pair cycle of mesh sp1L, as the ensemble's Poincare
section), P the discrete period map of the same fixed-step RK4 (same steps per period, same stage
times) as :func:`herringbone.integrate.ensemble.run_batch`, and its derivative (the monodromy) from the variational
equations integrated in the same Taichi kernel (:mod:`herringbone.integrate.kernels.shooting`). The rigid-body
modes are removed by the basis q = Phi y (Phi^T M Phi = I, Phi^T M R = 0): the rotational model's one
(the train's free rotation), the translational model's r of docs/model.md (8.12) (the rotation, and the
axial shift when no body is held axially), so there are 2(n - r) states and no multiplier at +1 from a
free motion (checked: ``trivial_multiplier_gap``).

Units inside: the dimensionless form of (P12) (x = q / b_hat, tau = omega_0 t), and
u = [Phi^T M x, Phi^T M x']. Linear solves on the host: ``numpy.linalg.solve`` on the stacked
(V, 2(n-r), 2(n-r)) Jacobians.

The translational model (docs/model.md section 8) runs with its own right-hand side (8.11) in the same
kernel; its rows also carry the translational columns of (8.14), (8.19)-(8.22) over the orbit's samples
(``k_gamma_dyn_sp``, ``bearing_force_max_n_<body>``, ...: :func:`orbit_columns`). It needs M diagonal,
as the ensemble does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from herringbone.errors import InputError
from herringbone.integrate.ensemble import ensure_taichi, kernel_shape_of, n_terms_for, resolve_for
from herringbone.integrate.packing import pack_variant
from herringbone.integrate.preparation import is_translational, shape_key
from herringbone.model.assembly import Model, assemble
from herringbone.model.translational import translational_column_names, translational_columns
from herringbone.parameters.gearset import GearSet
from herringbone.parameters.run_settings import RunSettings

UM = 1e-6
DEFAULT_TOL = 1e-10            # Newton: |P^q(u) - u|_inf <= tol (1 + |u|_inf)
DEFAULT_MAX_ITER = 25
DEFAULT_WARMUP_PERIODS = 100
TRIVIAL_TOL = 1e-6             # no multiplier this close to +1 on a hyperbolic orbit (rigid mode gone)
STABLE_MARGIN = 1e-9           # |mu| < 1 - margin: stable


class ShootingBatch:
    """The packed, dimensionless problem of a batch of variants of one topology shape.

    ``settings``: one RunSettings for all, or one per variant; steps per period as resolved by the
    ensemble (None: from the highest natural frequency), a variant's own by ``dataclasses.replace``. The
    parameter rows can be rebuilt for other speeds with :meth:`repack` (same basis, same steps: the section
    state u means the same along a speed branch).
    """

    def __init__(self, items: Sequence[GearSet | Model], settings: RunSettings | Sequence[RunSettings] | None = None):
        ensure_taichi()
        self.models = [it if isinstance(it, Model) or getattr(it, "model_kind", "") == "translational"
                       else assemble(it) for it in items]
        if not self.models:
            raise ValueError("no variants")
        for mdl in self.models:
            if is_translational(mdl) and not mdl.mass_is_diagonal:
                # docs/model.md section 8, "Time integration": the kernel's M^-1 is a diagonal
                raise InputError("shooting needs a diagonal mass matrix; rigid pins on a floating carrier with "
                                 "unequally spaced planets couple it", key="model")
        keys = {shape_key(m) for m in self.models}
        if len(keys) != 1:
            raise ValueError("a shooting batch needs variants of one topology shape (topology, planets, halves)")
        V = len(self.models)
        if isinstance(settings, RunSettings) or settings is None:
            self.settings = [settings or RunSettings()] * V
        else:
            self.settings = list(settings)
        if len(self.settings) != V:
            raise ValueError(f"{len(self.settings)} run settings for {V} variants")
        self.runs = [resolve_for(mdl, st) for mdl, st in zip(self.models, self.settings)]
        self.n_terms = n_terms_for(self.models)
        self.shape = kernel_shape_of(self.models[0], n_terms=max(self.n_terms, 4), harmonics=1, subharmonics=1,
                                     precision="f64", lyapunov=False)
        m0 = self.models[0]
        self.n = m0.n_coords
        self.translational = is_translational(m0)
        self.n_rigid = int(m0.n_rigid) if self.translational else 1
        self.k = self.n - self.n_rigid                       # reduced coordinates
        self.nr = 2 * self.k
        # The basis is per variant: it depends on the masses and on the rigid modes (so on the helix
        # angle); one topology shape fixes only its size.
        self.Phi = np.array([m.basis for m in self.models])                    # (V, n, n-r)
        self.R = np.array([m.basis.T * m.mass[None, :] for m in self.models])  # (V, n-r, n): Phi^T M
        from herringbone.integrate.kernels.shooting import N_SSTATS

        # Kernel reductions per variant: (V, m, stats_width), the per-mesh SS_* columns, then (the
        # translational model) the rows of KernelShape.tout_layout flattened into the remaining columns.
        self.n_tout = self.shape.tout_layout["_size"][0] if self.translational else 0
        self.stats_width = N_SSTATS + -(-self.n_tout // self.shape.m)
        self.pr, self.z_static = self._pack(self.models)
        self.S = np.array([r.steps_per_period for r in self.runs], dtype=np.int32)

    def _pack(self, models, runs=None):
        rows, z0 = [], []
        for mdl, run in zip(models, runs or self.runs):
            pr, z = pack_variant(mdl, replace(run, initial_state="static"), self.shape)
            rows.append(pr)
            z0.append(z)
        return np.ascontiguousarray(np.array(rows)), np.array(z0)

    def repack(self, speeds_rpm: Sequence[float],
               members: Sequence[int] | None = None) -> tuple[list[Model], np.ndarray]:
        """(models, parameter rows) of variants ``members`` (default: all) at other speeds, with the
        same steps per period (the discrete map then varies smoothly with speed)."""
        members = range(len(self.models)) if members is None else members
        models = [assemble(self.models[v].gearset.replace(speed_rpm=float(s))) for v, s in zip(members, speeds_rpm)]
        pr, _ = self._pack(models, [self.runs[v] for v in members])
        return models, pr

    # ------------------------------------------------------------------ state maps
    def _members(self, lead: int, members) -> np.ndarray:
        """Batch indices of ``lead`` leading rows (default: the whole batch, in order)."""
        if members is None:
            if lead != len(self.models):
                raise ValueError(f"{lead} states for a batch of {len(self.models)}: say which members they are")
            return np.arange(lead)
        mem = np.asarray(members, dtype=int).reshape(-1)
        if mem.size != lead:
            raise ValueError(f"{lead} states but {mem.size} members")
        return mem

    def to_reduced(self, z: np.ndarray, members=None) -> np.ndarray:
        """Reduced states u = [Phi^T M x, Phi^T M x'] of full scaled states z (V, 2n), each with the basis
        of its own variant (``members``: the batch index of each row, default the whole batch)."""
        n = self.n
        z = np.asarray(z, dtype=float)
        if z.ndim == 1:
            R = self.R[0 if members is None else int(members)]
            return np.concatenate([R @ z[:n], R @ z[n:]])
        R = self.R[self._members(z.shape[0], members)]
        return np.concatenate([np.einsum("vkn,vn->vk", R, z[:, :n]), np.einsum("vkn,vn->vk", R, z[:, n:])], axis=-1)

    def to_full(self, u: np.ndarray, members=None) -> np.ndarray:
        """Full scaled states z = [Phi y, Phi y'] of reduced states u (see :meth:`to_reduced`)."""
        k = self.k
        u = np.asarray(u, dtype=float)
        if u.ndim == 1:
            P = self.Phi[0 if members is None else int(members)]
            return np.concatenate([P @ u[:k], P @ u[k:]])
        P = self.Phi[self._members(u.shape[0], members)]
        return np.concatenate([np.einsum("vnk,vk->vn", P, u[:, :k]), np.einsum("vnk,vk->vn", P, u[:, k:])], axis=-1)

    def u_from_physical(self, q_m: np.ndarray, qd_m_s: np.ndarray, v: int = 0) -> np.ndarray:
        mdl = self.models[v]
        L, w = mdl.length_scale_m, mdl.omega_ref
        return self.to_reduced(np.concatenate([q_m / L, qd_m_s / (L * w)]), v)

    def physical_from_u(self, u: np.ndarray, v: int = 0) -> tuple[np.ndarray, np.ndarray]:
        mdl = self.models[v]
        L, w = mdl.length_scale_m, mdl.omega_ref
        z = self.to_full(u, v)
        return z[: self.n] * L, z[self.n:] * L * w

    # ------------------------------------------------------------------ integration
    def integrate(self, u: np.ndarray, periods: int | Sequence[int], *, tangents: bool = True,
                  pr: np.ndarray | None = None, full_state: bool = False, idx: np.ndarray | None = None,
                  steps: np.ndarray | None = None, members: np.ndarray | None = None):
        """Integrate every variant over ``periods`` mesh periods from reduced states u (V, nr).

        Returns (u_end, monodromy (V, nr, nr) or None, stats (V, m, ``stats_width``), status (V,)). With
        ``full_state`` the start is a full scaled physical state (V, 2n) instead. ``idx`` selects rows of
        the batch (of ``pr`` and of the bases); ``members`` names the batch variant of each row when
        ``pr`` holds rows of other parameters (a speed branch: same variant, same basis).
        """
        from herringbone.integrate.kernels.shooting import (
            N_SPINT,
            N_SSTATS,
            SP_PERIODS,
            SP_STEPS,
            SP_TANGENTS,
            get_shooting_kernel,
        )

        pr = self.pr if pr is None else pr
        S = self.S
        if idx is not None:
            pr, S = np.ascontiguousarray(pr[idx]), S[idx]
            members = np.asarray(idx, dtype=int) if members is None else members
        if steps is not None:
            S = np.asarray(steps, dtype=np.int32)
        V = pr.shape[0]
        mem = self._members(V, members)
        Phi, R = self.Phi[mem], self.R[mem]
        z0 = np.ascontiguousarray(u if full_state else self.to_full(u, mem), dtype=float)
        pint = np.zeros((V, N_SPINT), dtype=np.int32)
        pint[:, SP_STEPS] = S
        pint[:, SP_PERIODS] = periods
        nt = self.nr if tangents else 0
        pint[:, SP_TANGENTS] = nt
        tan = np.zeros((V, max(nt, 1), 2 * self.n))
        if tangents:
            k = self.k
            tan[:, :k, : self.n] = np.swapaxes(Phi, 1, 2)
            tan[:, k:, self.n:] = np.swapaxes(Phi, 1, 2)
        final = np.zeros((V, 2 * self.n))
        ss = np.zeros((V, self.shape.m, N_SSTATS))
        status = np.zeros(V, dtype=np.int32)
        tout = np.zeros((V, max(self.n_tout, 1)))
        get_shooting_kernel(self.shape)(pr, pint, z0, tan, final, ss, status, tout)
        stats = np.zeros((V, self.shape.m, self.stats_width))
        stats[:, :, :N_SSTATS] = ss
        if self.n_tout:
            flat = np.zeros((V, self.shape.m * (self.stats_width - N_SSTATS)))
            flat[:, : self.n_tout] = tout[:, : self.n_tout]
            stats[:, :, N_SSTATS:] = flat.reshape(V, self.shape.m, -1)
        u_end = self.to_reduced(final, mem)
        mono = None
        if tangents:
            # Mono[:, i, j] = reduced component i of tangent j
            Rt = np.swapaxes(R, 1, 2)
            mono = np.concatenate([tan[:, :, : self.n] @ Rt, tan[:, :, self.n:] @ Rt], axis=-1)
            mono = np.swapaxes(mono, 1, 2)
        return u_end, mono, stats, status


# ---------------------------------------------------------------------------------------- results
@dataclass
class Floquet:
    multipliers: np.ndarray          # (V, nr) complex, sorted by decreasing modulus
    max_abs: np.ndarray              # (V,)
    max_arg_deg: np.ndarray          # (V,) argument of the largest multiplier, (-180, 180]
    stable: np.ndarray               # (V,) bool
    n_unstable: np.ndarray           # (V,) int: multipliers with |mu| > 1
    trivial_gap: np.ndarray          # (V,) min |mu - 1|


def floquet(mono: np.ndarray) -> Floquet:
    """Floquet multipliers (eigenvalues of the monodromy) and the stability summary."""
    mu = np.linalg.eigvals(mono)
    order = np.argsort(-np.abs(mu), axis=-1, kind="stable")
    mu = np.take_along_axis(mu, order, axis=-1)
    a = np.abs(mu)
    top = mu[:, 0]
    return Floquet(multipliers=mu, max_abs=a[:, 0], max_arg_deg=np.degrees(np.angle(top)),
                   stable=a[:, 0] < 1.0 - STABLE_MARGIN, n_unstable=(a > 1.0 + STABLE_MARGIN).sum(axis=1),
                   trivial_gap=np.abs(mu - 1.0).min(axis=1))


@dataclass
class ShootingResult:
    """Per-variant periodic orbits of period q (in mesh periods) and their multipliers."""

    batch: ShootingBatch
    period: int
    u: np.ndarray                    # (V, nr) reduced section state, dimensionless
    converged: np.ndarray            # (V,) bool
    iterations: np.ndarray           # (V,) int
    residual: np.ndarray             # (V,) relative |P^q(u) - u|
    status_detail: list
    monodromy: np.ndarray            # (V, nr, nr)
    floquet: Floquet
    kv_max: np.ndarray               # (V, m) per mesh, over the orbit (step starts and the points of (5.22))
    kv_min: np.ndarray
    dpp_um: np.ndarray               # (V, m) deflection peak-to-peak
    stats: np.ndarray | None = None  # (V, m, batch.stats_width): the kernel's reductions over the orbit

    def __len__(self):
        return len(self.u)

    def rows(self) -> list[dict]:
        """Result columns per variant (docs/model.md section 7): orbit_converged, floquet_max_abs, ... per kind."""
        out = []
        for v in range(len(self)):
            mdl = self.batch.models[v]
            ok = bool(self.converged[v])
            if self.stats is not None:
                row = orbit_columns(mdl, self.stats[v], self.period * int(self.batch.S[v]), ok)
            else:
                row = orbit_row(mdl, self.kv_max[v], self.kv_min[v], self.dpp_um[v])
            row.update({"orbit_converged": ok, "orbit_period": self.period,
                        "orbit_iterations": int(self.iterations[v]), "orbit_residual": float(self.residual[v]),
                        "floquet_max_abs": float(self.floquet.max_abs[v]) if ok else math.nan,
                        "floquet_max_arg_deg": float(self.floquet.max_arg_deg[v]) if ok else math.nan,
                        "stable": bool(self.floquet.stable[v]) if ok else False,
                        "n_unstable": int(self.floquet.n_unstable[v]) if ok else -1,
                        "trivial_multiplier_gap": float(self.floquet.trivial_gap[v]) if ok else math.nan,
                        "orbit_status_detail": self.status_detail[v]})
            out.append(row)
        return out

    def physical_state(self, v: int) -> tuple[np.ndarray, np.ndarray]:
        """(q_m, qd_m_s) of variant v at the section: a start for brute-force integration."""
        return self.batch.physical_from_u(self.u[v], v)


def orbit_row(model: Model, kv_max: np.ndarray, kv_min: np.ndarray, dpp_um: np.ndarray) -> dict:
    """Orbit amplitude and peak Kv per kind (``kv_max_sp``, ``dpp_um_sp``, ..., ``orbit_amplitude_um``)."""
    row = {}
    for k, kind in enumerate(model.kinds):
        sel = model.kind_index == k
        sfx = f"_{kind}" if kind else ""
        row[f"kv_max{sfx}"] = float(np.max(kv_max[sel]))
        row[f"kv_peak_mean{sfx}"] = float(np.mean(kv_max[sel]))
        row[f"kv_min{sfx}"] = float(np.min(kv_min[sel]))
        row[f"dpp_um{sfx}"] = float(np.max(dpp_um[sel]))
    row["orbit_amplitude_um"] = float(np.max(dpp_um))
    return row


def orbit_columns(model, stats: np.ndarray, samples: int, ok: bool = True) -> dict:
    """The result columns of one orbit from its kernel reductions ``stats`` (m, stats_width) over
    ``samples`` step starts (q periods of S steps): :func:`orbit_row`, and for the translational model
    the columns of docs/model.md (8.14), (8.19)-(8.22) over the orbit (NaN where not ``ok``), computed
    as the ensemble computes them over its record window."""
    from herringbone.integrate.kernels.shooting import N_SSTATS, SS_KV_SUM

    kvmax, kvmin, dpp = orbit_metrics(stats[None], [model])
    row = orbit_row(model, kvmax[0], kvmin[0], dpp[0])
    if not is_translational(model):
        return row

    if not ok:
        row.update(dict.fromkeys(translational_column_names(model), math.nan))
        return row
    lay = kernel_shape_of(model, n_terms=4, harmonics=1, subharmonics=1, precision="f64",
                          lyapunov=False).tout_layout
    tout = stats[:, N_SSTATS:].reshape(-1)

    def part(name):
        o, ln = lay[name]
        return tout[o:o + ln]

    L, w = model.length_scale_m, model.omega_ref
    F_scale = L * w * w                                   # scaled force -> N
    row.update(translational_columns(
        model, group_max_kv=part("group"), kv_mean=stats[:, SS_KV_SUM] / samples,
        support_max_n=part("sup") * F_scale, bearing_max_n=np.sqrt(part("bear")) * F_scale,
        orbit_max_m=float(np.sqrt(part("orbit")[0]) * L) if lay["orbit"][1] else math.nan,
        axial_max_m=part("ax_max") * L, axial_min_m=part("ax_min") * L))
    return row


def orbit_metrics(stats: np.ndarray, models: Sequence[Model]):
    """(kv_max, kv_min, dpp_um) per mesh from the shooting kernel's per-mesh reductions ``stats``."""
    from herringbone.integrate.kernels.shooting import SS_D_MAX, SS_D_MIN, SS_KV_MAX, SS_KV_MIN

    L = np.array([m.length_scale_m for m in models])[:, None]
    return stats[:, :, SS_KV_MAX], stats[:, :, SS_KV_MIN], (stats[:, :, SS_D_MAX] - stats[:, :, SS_D_MIN]) * L / UM


def newton(batch: ShootingBatch, u0: np.ndarray, period: int, *, pr: np.ndarray | None = None,
           tol: float = DEFAULT_TOL, max_iter: int = DEFAULT_MAX_ITER, max_step: float = 1.0,
           active: np.ndarray | None = None):
    """Newton on P^q(u) - u = 0 for every variant at once; returns (u, converged, iterations, residual,
    mono, stats, detail). ``max_step`` bounds |du|_inf / (1 + |u|_inf) per iteration (a damped start far
    from the orbit)."""
    u = np.array(u0, dtype=float, copy=True)
    V = u.shape[0]
    conv = np.zeros(V, dtype=bool)
    failed = np.zeros(V, dtype=bool) if active is None else ~np.asarray(active, dtype=bool)
    iters = np.zeros(V, dtype=int)
    res = np.full(V, np.inf)
    detail = [""] * V
    mono = np.full((V, batch.nr, batch.nr), np.nan)
    stats = np.full((V, batch.shape.m, batch.stats_width), np.nan)
    eye = np.eye(batch.nr)
    prr = batch.pr if pr is None else pr
    for it in range(max_iter + 1):
        todo = np.flatnonzero(~conv & ~failed)
        if todo.size == 0:
            break
        uE, M, st, status = batch.integrate(u[todo], period, pr=prr, idx=todo)
        for c, v in enumerate(todo):
            mono[v], stats[v] = M[c], st[c]
            F = uE[c] - u[v]
            scale = 1.0 + np.abs(u[v]).max()
            res[v] = np.abs(F).max() / scale if np.all(np.isfinite(F)) else np.inf
            if status[c] != 0 or not np.isfinite(res[v]):
                failed[v] = True
                detail[v] = f"orbit diverged (Newton iteration {it})"
                continue
            if res[v] <= tol:
                conv[v] = True
                iters[v] = it
                continue
            if it == max_iter:
                failed[v] = True
                detail[v] = f"Newton did not converge in {max_iter} iterations (residual {res[v]:.2e})"
                iters[v] = it
                continue
            try:
                du = np.linalg.solve(M[c] - eye, -F)
            except np.linalg.LinAlgError:
                failed[v] = True
                detail[v] = "singular Newton matrix (a multiplier at +1)"
                continue
            lim = max_step * scale
            big = np.abs(du).max()
            if big > lim:
                du *= lim / big
            u[v] = u[v] + du
            iters[v] = it + 1
    return u, conv, iters, res, mono, stats, detail


def shoot(items: Sequence[GearSet | Model] | ShootingBatch, period: int = 1, *, u0: np.ndarray | None = None,
          initial_states: Sequence | None = None, settings: RunSettings | Sequence[RunSettings] | None = None,
          warmup_periods: int = DEFAULT_WARMUP_PERIODS, tol: float = DEFAULT_TOL,
          max_iter: int = DEFAULT_MAX_ITER) -> ShootingResult:
    """Period-``period`` orbits (q = 1..4) of a batch of variants by Newton shooting.

    Start: ``u0`` (reduced, dimensionless) if given; else the physical ``initial_states`` (q_m, qd_m_s)
    per variant, or the static equilibrium, each integrated ``warmup_periods`` mesh periods first.
    """
    if not 1 <= int(period) <= 4:
        raise ValueError("period must be 1..4 mesh periods")
    batch = items if isinstance(items, ShootingBatch) else ShootingBatch(items, settings)
    if u0 is None:
        z = batch.z_static.copy()
        if initial_states is not None:
            for v, st in enumerate(initial_states):
                if st is not None:
                    if any(np.shape(a) != (batch.n,) for a in st):
                        raise ValueError(f"initial state of variant {v}: shapes {[np.shape(a) for a in st]}, "
                                         f"the model has {batch.n} coordinates")
                    P = batch.models[v].projector
                    L, w = batch.models[v].length_scale_m, batch.models[v].omega_ref
                    z[v] = np.concatenate([P @ st[0] / L, P @ st[1] / (L * w)])
        if warmup_periods > 0:
            u0, _, _, _ = batch.integrate(z, warmup_periods, tangents=False, full_state=True)
        else:
            u0 = batch.to_reduced(z)
    u, conv, iters, res, mono, stats, detail = newton(batch, u0, int(period), tol=tol, max_iter=max_iter)
    for v, mdl in enumerate(batch.models):
        if not mdl.damping_always and conv[v]:
            detail[v] = ("mesh_damping contact: the monodromy has no saltation terms (the force jumps at "
                         "|delta| = b), multipliers are approximate")
    fl = floquet(np.where(np.isfinite(mono), mono, 0.0))
    kvmax, kvmin, dpp = orbit_metrics(stats, batch.models)
    return ShootingResult(batch=batch, period=int(period), u=u, converged=conv, iterations=iters, residual=res,
                          status_detail=detail, monodromy=mono, floquet=fl, kv_max=kvmax, kv_min=kvmin,
                          dpp_um=dpp, stats=stats)


def linear_multipliers(model: Model, periods: int = 1) -> np.ndarray:
    """exp(lambda q T_m) from the eigenvalues lambda of the reduced mean-stiffness state matrix (the
    linear time-invariant check), sorted by decreasing modulus."""
    K, C = model.reduced_matrices()
    k = K.shape[0]
    A = np.block([[np.zeros((k, k)), np.eye(k)], [-K, -C]])
    lam = np.linalg.eigvals(A)
    mu = np.exp(lam * periods * model.T_m)
    return mu[np.argsort(-np.abs(mu), kind="stable")]
