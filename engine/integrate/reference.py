"""Reference integrator: one variant, numpy right-hand side, fixed-step RK4 or scipy DOP853.

This is the oracle the Taichi ensemble is tested against, so it favours clarity over speed. It
integrates docs/model.md (3.6) in physical coordinates in the dimensionless form of (P12): lengths over b_hat
(the backlash b, or 1 um without backlash) and time over 1/omega_0 (omega_0 = sqrt(k_m / m_e) of the
first mesh kind), starting with no momentum along the rigid mode, and reduces the record window
exactly as :mod:`herringbone.integrate.metrics` defines.

The translational model (docs/model.md section 8) runs through the same steps: its equations (8.11)
(both flanks, pin-error offsets delta0, supports, a full M if rigid pins make it one), a start without
content along any of its rigid-body modes (the projector P), and besides the section 5 reductions the
outputs of (8.14), (8.18)-(8.22) (:func:`herringbone.model.translational.translational_columns`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from herringbone.integrate.jumps import has_jumps, jump_bases, step_cuts, steps_touching_jumps
from herringbone.integrate.metrics import (
    detect_period,
    interpolated_force_points,
    interval_fractions,
    kind_columns,
    mesh_columns,
    regime_of,
    two_flank_interval_fractions,
)
from herringbone.integrate.translational_series import translational_series
from herringbone.model.assembly import Model, assemble, static_solution
from herringbone.model.mesh_force import mesh_force
from herringbone.model.modes import modal_analysis, slowest_decay_rate
from herringbone.model.translational import record_reductions, translational_column_names, translational_columns
from herringbone.parameters.gearset import GearSet
from herringbone.parameters.run_settings import ResolvedRun, RunSettings, resolve_run

DIVERGENCE_FACTOR = 1e4   # |delta| beyond this many static deflections (plus b) is divergence


@dataclass
class ReferenceResult:
    row: dict                          # scalar result columns (docs/model.md section 7)
    per_mesh: dict                     # metric -> (meshes,) array
    poincare_defl_um: np.ndarray       # (P, meshes) deflection at t = n T_m
    poincare_rate_mm_s: np.ndarray     # (P, meshes) deflection rate at t = n T_m
    harmonics_um: np.ndarray           # (meshes, L, Q) amplitude at l f_m / q
    final_state: tuple[np.ndarray, np.ndarray]
    run: ResolvedRun
    series: dict = field(default_factory=dict)


def resolve_for(model: Model, settings: RunSettings) -> ResolvedRun:
    modes = modal_analysis(model)
    return resolve_run(settings, model.T_m, max(m.frequency_hz for m in modes), slowest_decay_rate(modes),
                       has_jumps(model))


def initial_state(model: Model, how: str, previous: tuple[np.ndarray, np.ndarray] | None = None):
    if how == "static":
        q, qd = static_solution(model), np.zeros(model.n_coords)
    elif how == "zero":
        q, qd = np.zeros(model.n_coords), np.zeros(model.n_coords)
    else:
        if previous is None:
            raise ValueError("initial_state 'previous' needs a previous state")
        q, qd = previous
    P = model.projector
    return P @ q, P @ qd


class _Scaled:
    """docs/model.md (3.6) as a first-order system in the dimensionless variables of (P12)."""

    def __init__(self, model: Model):
        self.m = model
        self.L = model.length_scale_m
        self.w = model.omega_ref
        self.n = model.n_coords

    def to_state(self, q, qd):
        return np.concatenate([q / self.L, qd / (self.L * self.w)])

    def from_state(self, z):
        return z[: self.n] * self.L, z[self.n:] * self.L * self.w

    def rhs(self, tau, z):
        """dz/dtau at tau (the adaptive solver's clock, dimensionless time)."""
        return self.rhs_at_phase(tau / self.w / self.m.T_m, z)

    def rhs_at_phase(self, base, z, stiffness_base=None):
        """dz/dtau at ``base`` mesh periods after a period start (the fixed-step clock); the stiffness read
        at ``stiffness_base`` if given (a sub-step's plateau, docs/model.md (5.21))."""
        q, qd = self.from_state(z)
        acc = self.m.acceleration_at_phase(q, qd, base, stiffness_base)
        return np.concatenate([z[self.n:], acc / (self.L * self.w * self.w)])


def grid_phase(t_index, steps_per_period: int):
    """Position in the mesh period of RK4 stage-grid point ``t_index`` (index 2 r + 2 c for stage time
    c in {0, 1/2, 1} of step r of a period), exactly as the kernels form it: the clock is an integer
    count plus a fraction, never t / T_m, so a point on a period start is exactly on it."""
    return (np.asarray(t_index, dtype=float) * 0.5) * (1.0 / float(steps_per_period))


def _rk4_step(f, k, S, z, h, splits=None, at_jumps=None):
    """RK4 step k (global step count) of S per mesh period; f(base, z, stiffness_base) at the exact grid
    positions. ``splits[r]``: the split points of step r at spur jumps (docs/model.md (5.21)); such a step
    is integrated as RK4 sub-steps between them, the kernels' exact arithmetic; ``at_jumps`` (a list)
    receives (state, position, left plateau, right plateau) at every split point."""
    r = k % S
    t1 = 2 * r
    cuts, end_jump, needs = splits[r] if splits is not None else ((), False, False)
    if not needs:
        k1 = f(grid_phase(t1, S), z)
        half = grid_phase(t1 + 1, S)
        k2 = f(half, z + 0.5 * h * k1)
        k3 = f(half, z + 0.5 * h * k2)
        k4 = f(grid_phase(t1 + 2, S), z + h * k3)
        return z + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    inv_s = 1.0 / float(S)
    bounds = [0.0, *cuts, 1.0]
    for j in range(len(bounds) - 1):
        a, b = bounds[j], bounds[j + 1]
        hs = h * (b - a)
        mid = (float(r) + 0.5 * (a + b)) * inv_s
        k1 = f((float(r) + a) * inv_s, z, mid)
        k2 = f(mid, z + 0.5 * hs * k1, mid)
        k3 = f(mid, z + 0.5 * hs * k2, mid)
        k4 = f((float(r) + b) * inv_s, z + hs * k3, mid)
        z = z + (hs / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if at_jumps is not None and j < len(bounds) - 2:
            c = bounds[j + 2]
            at_jumps.append((z, (float(r) + b) * inv_s, mid, (float(r) + 0.5 * (b + c)) * inv_s))
    if at_jumps is not None and end_jump:
        # The step ends on a jump: its left-hand force (the right-hand one is the next sample).
        at_jumps.append((z, (float(r) + 1.0) * inv_s, mid, mid))
    return z


def split_table(model, S: int) -> list[tuple[list[float], bool, bool]] | None:
    """:func:`herringbone.integrate.jumps.step_cuts` of every step of one mesh period (None without spur
    jumps)."""
    if not has_jumps(model):
        return None
    bases = jump_bases(model)
    return [step_cuts(bases, r, S) for r in range(S)]


def simulate_reference(gs: GearSet | Model, settings: RunSettings | None = None, *, method: str = "rk4",
                       rtol: float = 1e-10, atol: float = 1e-12, previous=None,
                       keep_series: bool = False) -> ReferenceResult:
    """Integrate one variant through its transient and reduce its record window (docs/model.md section 5).

    ``method``: ``rk4`` (fixed steps, the same steps as the Taichi kernels) or ``dop853`` (scipy,
    adaptive, sampled at the same instants through its dense output).
    """
    model = gs if isinstance(gs, Model) or _is_translational(gs) else assemble(gs)
    tr = _is_translational(model)
    settings = settings or RunSettings()
    run = resolve_for(model, settings)
    sys_ = _Scaled(model)
    S, T, P = run.steps_per_period, run.transient_periods, run.record_periods
    h_t = model.T_m / S
    h = h_t * sys_.w
    q0, qd0 = initial_state(model, run.initial_state, previous)
    z = sys_.to_state(q0, qd0)
    n_rec = P * S
    samples = np.empty((n_rec + 1, 2 * model.n_coords))
    status, detail = "ok", ""
    q_static = static_solution(model)
    d_static = model.G @ q_static
    if tr:
        d_static = d_static + model.delta0        # the drive deflection of docs/model.md (8.6)
    bound = DIVERGENCE_FACTOR * (np.abs(d_static).max() + model.backlash_m) / sys_.L

    at_jumps: list = []                      # (state, position, left, right plateau) at record-step jumps
    if method == "rk4":
        splits = split_table(model, S)
        for k in range(T * S):
            z = _rk4_step(sys_.rhs_at_phase, k, S, z, h, splits)
            if not np.all(np.isfinite(z)) or np.abs(z[: sys_.n]).max() > bound * 10:
                status, detail = "diverged", f"diverged at t = {(k + 1) * h_t:.6g} s"
                break
        if status == "ok":
            for k in range(n_rec + 1):
                samples[k] = z
                if k < n_rec:
                    z = _rk4_step(sys_.rhs_at_phase, T * S + k, S, z, h, splits, at_jumps)
    elif method == "dop853":
        tau_rec0 = T * S * h
        if T > 0:
            sol = solve_ivp(sys_.rhs, (0.0, tau_rec0), z, method="DOP853", rtol=rtol, atol=atol)
            if not sol.success:
                status, detail = "failed", sol.message
            z = sol.y[:, -1]
        if status == "ok":
            t_eval = tau_rec0 + h * np.arange(n_rec + 1)
            t_eval[-1] = min(t_eval[-1], tau_rec0 + n_rec * h)
            sol = solve_ivp(sys_.rhs, (tau_rec0, t_eval[-1]), z, method="DOP853", rtol=rtol, atol=atol,
                            t_eval=t_eval)
            if not sol.success:
                status, detail = "failed", sol.message
            else:
                samples[:] = sol.y.T
    else:
        raise ValueError(f"unknown method {method!r}")

    if status != "ok" or not np.all(np.isfinite(samples)):
        if status == "ok":
            status, detail = "diverged", "non-finite state in the record window"
        return _failed(model, run, status, detail)

    q = samples[:, : sys_.n] * sys_.L
    qd = samples[:, sys_.n:] * sys_.L * sys_.w
    k_glob = T * S + np.arange(n_rec + 1)
    t = k_glob * h_t
    base = grid_phase(2 * (k_glob % S), S)          # the samples' exact positions in their mesh periods
    e, ed = model.transmission_error_at_phase(base)
    rate = qd @ model.G.T - ed
    b = model.backlash_m
    k_t = model.stiffness_at_phase(base)
    if tr:
        # Both flanks, each along its own line (docs/model.md (8.10)); Kv of the signed sum.
        delta, coast, f_drive, f_coast = model.flank_forces_at_phase(q, qd, base)
        force = f_drive + f_coast
    else:
        delta = q @ model.G.T - e
        coast = delta
        force = mesh_force(delta, rate, k_t, b, model.c_mesh, model.damping_always)
    if np.abs(delta).max() > bound * sys_.L:
        return _failed(model, run, "diverged", "deflection grew beyond the divergence bound")
    kv = force[:-1] / model.F0
    d = delta[:-1]
    if tr:
        sep_i, back_i = two_flank_interval_fractions(delta[:-1], delta[1:], coast[:-1], coast[1:], b)
    else:
        sep_i, back_i = interval_fractions(delta[:-1], delta[1:], b)
    back_force = np.where(coast[:-1] < -b, force[:-1], np.inf)
    kv_peaks = kv
    # Between the samples: the force of delta's cubic Hermite interpolant at its stationary points
    # (docs/model.md (5.22)), except in a step where the mesh's own stiffness jumps (the one-sided forces
    # at the jump below are its peaks there); translational: the drive flank's, where the coast flank is
    # out of contact at both ends and the point is not in back-side contact.
    skip = np.zeros((n_rec, model.n_meshes), dtype=bool)
    if has_jumps(model):
        skip = steps_touching_jumps(model, S)[k_glob[:-1] % S]
    if tr:
        skip |= (coast[:-1] < -b) | (coast[1:] < -b)
    for fi, di in interpolated_force_points(delta[:-1], rate[:-1], delta[1:], rate[1:], k_t[:-1], k_t[1:],
                                            h_t, b, model.c_mesh, model.damping_always):
        off = skip | (di <= -b) if tr else skip
        kv_peaks = np.concatenate([kv_peaks, np.where(off, kv, fi / model.F0)])
        back_force = np.concatenate([back_force, np.where(~off & (di < -b), fi, np.inf)])
    if at_jumps:
        # The one-sided forces at the spur jumps of the record steps join the peaks (docs/model.md (5.21)).
        zj = np.array([a[0] for a in at_jumps])
        pos = np.array([a[1] for a in at_jumps])
        qj, qdj = zj[:, : sys_.n] * sys_.L, zj[:, sys_.n:] * sys_.L * sys_.w
        if tr:
            # Both flanks (8.10) with each side's plateau; the back side where the coast deflection is below -b.
            sides, dj = [], None
            for i in (2, 3):
                _, dj, fd, fc = model.flank_forces_at_phase(qj, qdj, pos, np.array([a[i] for a in at_jumps]))
                sides.append(fd + fc)
        else:
            ej, edj = model.transmission_error_at_phase(pos)
            dj = qj @ model.G.T - ej
            rj = qdj @ model.G.T - edj
            sides = [mesh_force(dj, rj, model.stiffness_at_phase(np.array([a[i] for a in at_jumps])), b,
                                model.c_mesh, model.damping_always) for i in (2, 3)]
        kv_peaks = np.concatenate([kv_peaks, sides[0] / model.F0, sides[1] / model.F0])
        back_force = np.concatenate([back_force, np.where(dj < -b, sides[0], np.inf),
                                     np.where(dj < -b, sides[1], np.inf)])
    per_mesh = {
        "kv_max": kv_peaks.max(axis=0), "kv_min": kv_peaks.min(axis=0), "kv_mean": kv.mean(axis=0),
        "kv_rms": np.sqrt((kv ** 2).mean(axis=0)),
        "kv_back_max": np.maximum(0.0, -np.min(back_force, axis=0)) / model.F0,
        "dpp_um": (d.max(axis=0) - d.min(axis=0)) / 1e-6,
        "sep_frac": sep_i.mean(axis=0), "back_frac": back_i.mean(axis=0),
    }
    per_mesh["kv_back_max"] = np.where(np.isfinite(per_mesh["kv_back_max"]), per_mesh["kv_back_max"], 0.0)
    # Harmonics: a = 2 |c|, c = mean of (delta - delta_static) exp(-2 pi i l k / (q S)).
    L_, Q_ = run.harmonics, run.subharmonics
    k_idx = np.arange(n_rec)
    harm = np.empty((model.n_meshes, L_, Q_))
    dev = d - d_static
    for qq in range(1, Q_ + 1):
        for l in range(1, L_ + 1):
            ph = np.exp(-2j * np.pi * l * k_idx / (qq * S))
            harm[:, l - 1, qq - 1] = 2.0 * np.abs(ph @ dev) / n_rec / 1e-6
    idx = S * np.arange(1, P + 1)
    pdefl = delta[idx] / 1e-6
    prate = rate[idx] / 1e-3
    period = detect_period(pdefl, prate, run.period_tol, run.period_max, omega_m=model.omega_m)
    row = _row(model, run, per_mesh, period, "ok", "")
    if tr:
        row.update(translational_columns(model, **record_reductions(model, q[:-1], qd[:-1], kv)))
    series = {}
    if keep_series:
        series = {"t_s": t, "delta_um": delta / 1e-6, "force_n": force, "kv": force / model.F0,
                  "stiffness_n_m": k_t}
        if tr:
            series.update(translational_series(model, q, qd))
    return ReferenceResult(row=row, per_mesh=per_mesh, poincare_defl_um=pdefl, poincare_rate_mm_s=prate,
                           harmonics_um=harm, final_state=(q[-1], qd[-1]), run=run, series=series)


def _is_translational(model) -> bool:
    return getattr(model, "model_kind", "rotational") == "translational"


def _row(model: Model, run: ResolvedRun, per_mesh: dict, period: int, status: str, detail: str) -> dict:
    pm = {k: np.asarray(v, dtype=float)[None, :] for k, v in per_mesh.items()}
    row = {}
    for k, v in kind_columns(pm, model.kind_index, model.kinds).items():
        row[k] = float(v[0])
    for k, v in mesh_columns(pm, model.mesh_names).items():
        row[k] = float(v[0])
    row["regime"] = str(regime_of(pm["sep_frac"], pm["back_frac"])[0]) if status == "ok" else ""
    row["period"] = int(period)
    row["dynamics"] = ("periodic" if period > 0 else "aperiodic") if status == "ok" else ""
    row["status"] = status
    row["status_detail"] = detail or "; ".join(run.notes)
    row["steps_per_period"] = run.steps_per_period
    row["transient_periods"] = run.transient_periods
    row["record_periods"] = run.record_periods
    row["mesh_frequency_hz"] = model.omega_m / (2.0 * math.pi)
    return row


def _failed(model: Model, run: ResolvedRun, status: str, detail: str) -> ReferenceResult:
    nan = np.full(model.n_meshes, np.nan)
    per_mesh = {k: nan.copy() for k in ("kv_max", "kv_min", "kv_mean", "kv_rms", "kv_back_max", "dpp_um",
                                         "sep_frac", "back_frac")}
    row = _row(model, run, per_mesh, 0, status, detail)
    if _is_translational(model):
        row.update(dict.fromkeys(translational_column_names(model), math.nan))
    P = run.record_periods
    return ReferenceResult(row=row, per_mesh=per_mesh, poincare_defl_um=np.full((P, model.n_meshes), np.nan),
                           poincare_rate_mm_s=np.full((P, model.n_meshes), np.nan),
                           harmonics_um=np.full((model.n_meshes, run.harmonics, run.subharmonics), np.nan),
                           final_state=(nan, nan), run=run)
