"""Continuation of periodic orbits in speed, for a batch of branches in lock step (docs/model.md section 5).

Each branch is one variant (a gear set; its ``speed_rpm`` is the parameter) and one orbit period q;
the rotational and the translational model (docs/model.md section 8) alike, each branch reduced with
its own basis of its rigid-body modes (:class:`herringbone.orbits.shooting.ShootingBatch`).
Every continuation step predicts and corrects all active branches at once: one batched shooting
integration (orbit + monodromy, :mod:`herringbone.integrate.kernels.shooting`) per Newton iteration for all branches,
plus one batched integration without tangents at speed + eps for d(P^q)/d(speed).

Methods (``ContinuationOptions.method``):

- ``natural``: natural-parameter continuation (the paper's, P26-P27): the speed advances by the step,
  the orbit is predicted by the secant through the last two points, Newton corrects at fixed speed.
  It stops at a fold (Newton fails as the step shrinks to ``min_step``).
- ``arclength`` (default): pseudo-arclength. Unknowns w = (u / u_scale, speed / speed_scale); the
  predictor steps ds along the secant tangent t, the corrector solves P^q(u) - u = 0 together with
  t . (w - w_pred) = 0 (the bordered (nr+1) x (nr+1) Jacobian [[M - I, dG/ds], [t_u, t_s]]), so the
  branch passes folds (the speed turns back: the jump and hysteresis of backlash).

Step control per branch: the step grows x1.4 after a corrector converging in <= 3 iterations, halves
after a failure (retried from the same point), down to ``min_step`` where the branch ends.

Bifurcations between consecutive points A and B, from their Floquet multipliers (real ones are those
with |Im mu| <= 1e-7):
- fold: a real multiplier through +1, i.e. sign change of det(M - I) = prod(mu - 1);
- period doubling: a real multiplier through -1, sign change of det(M + I) = prod(mu + 1);
- Neimark-Sacker: the number of complex multipliers with |mu| > 1 changes.

Each is located by bisection on the arclength between A and B (predict along the secant A->B, correct
with the arclength condition, ``bisection_steps`` halvings), and recorded as a special point (speed,
orbit, multipliers, the critical eigenvector). :func:`switch_period_doubling` starts the period-2q
Newton from u* +- eps v (v the eigenvector of mu = -1) just past the period-doubling point.

Results (:class:`ContinuationResult`): ``table()`` one row per point (branch, point, period, speed_rpm,
orbit_amplitude_um, kv_max / kv_peak_mean / dpp_um per kind, floquet_max_abs, floquet_max_arg_deg,
stable, n_unstable, bifurcation) and ``special_points()`` (BifurcationKit-like: one row per special point).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from herringbone.model.assembly import Model
from herringbone.orbits.shooting import DEFAULT_TOL, ShootingBatch, floquet, orbit_columns, shoot
from herringbone.parameters.gearset import GearSet
from herringbone.parameters.run_settings import RunSettings

REAL_TOL = 1e-7
BIFURCATIONS = ("none", "fold", "period_doubling", "neimark_sacker")


@dataclass(frozen=True)
class ContinuationOptions:
    method: str = "arclength"          # arclength | natural
    period: int = 1                    # q: orbits of q mesh periods
    step_rpm: float = 100.0            # first step (natural: the step in speed; arclength: ds = step / speed_scale)
    min_step_rpm: float = 2.0
    max_step_rpm: float = 200.0
    speed_scale_rpm: float = 1000.0    # w = (u / u_scale, speed / speed_scale)
    u_scale_factor: float = 0.1        # u_scale = factor (1 + |u_start|_inf)
    speed_min_rpm: float | None = None
    speed_max_rpm: float | None = None
    max_points: int = 200
    direction: int = 1                 # +1: first step up in speed, -1: down
    tol: float = DEFAULT_TOL
    max_iter: int = 12
    eps_rpm: float = 1e-2              # finite difference of P^q in speed
    locate: bool = True
    bisection_steps: int = 10
    warmup_periods: int = 100

    def __post_init__(self):
        if self.method not in ("arclength", "natural"):
            raise ValueError("method must be 'arclength' or 'natural'")
        if not 1 <= self.period <= 4:
            raise ValueError("period must be 1..4")


@dataclass
class Point:
    branch: int
    index: int
    period: int
    speed_rpm: float
    u: np.ndarray
    multipliers: np.ndarray
    row: dict
    bifurcation: str = "none"
    special: bool = False              # a located special point (not a regular step)
    eigvec: np.ndarray | None = None


@dataclass
class ContinuationResult:
    points: list                       # of Point, in order per branch
    specials: list                     # of Point (located special points)
    ended: dict = field(default_factory=dict)     # branch -> why it ended

    def table(self):
        """One row per continuation point (and per located special point, ``special`` True)."""
        rows = []
        for p in sorted(self.points + self.specials, key=lambda p: (p.branch, p.index, p.special)):
            rows.append({"branch": p.branch, "point": p.index, "period": p.period, "speed_rpm": p.speed_rpm,
                         **p.row, "bifurcation": p.bifurcation, "special": p.special})
        return pd.DataFrame(rows)

    def special_points(self):
        return pd.DataFrame([{"branch": p.branch, "point": p.index, "period": p.period, "type": p.bifurcation,
                              "speed_rpm": p.speed_rpm, **p.row,
                              "multiplier_re": float(_critical(p.multipliers, p.bifurcation).real),
                              "multiplier_im": float(_critical(p.multipliers, p.bifurcation).imag)}
                             for p in self.specials])

    def branch(self, b: int) -> list:
        return [p for p in self.points if p.branch == b]

    def folds(self, b: int | None = None) -> list:
        return [p for p in self.specials if p.bifurcation == "fold" and (b is None or p.branch == b)]


def _critical(mu: np.ndarray, kind: str) -> complex:
    if kind == "fold":
        return complex(mu[np.argmin(np.abs(mu - 1.0))])
    if kind == "period_doubling":
        return complex(mu[np.argmin(np.abs(mu + 1.0))])
    if kind == "neimark_sacker":
        cx = mu[np.abs(mu.imag) > REAL_TOL]
        return complex(cx[np.argmin(np.abs(np.abs(cx) - 1.0))]) if cx.size else complex(np.nan)
    return complex(mu[0])


def test_functions(mu: np.ndarray) -> tuple[float, float, int]:
    """(sign det(M - I), sign det(M + I), #complex multipliers outside the unit circle)."""
    f = float(np.sign(np.prod(mu - 1.0).real))
    p = float(np.sign(np.prod(mu + 1.0).real))
    ns = int(np.sum((np.abs(mu.imag) > REAL_TOL) & (np.abs(mu) > 1.0)))
    return f, p, ns


def detect(mu_a: np.ndarray, mu_b: np.ndarray) -> list[str]:
    fa, pa, na = test_functions(mu_a)
    fb, pb, nb = test_functions(mu_b)
    out = []
    if fa * fb < 0:
        out.append("fold")
    if pa * pb < 0:
        out.append("period_doubling")
    if na != nb:
        out.append("neimark_sacker")
    return out


# ------------------------------------------------------------------------------------------- core
class _Stepper:
    """Batched correctors at given speeds (one model per branch, the batch's basis and steps)."""

    def __init__(self, batch: ShootingBatch, members: Sequence[int], opts: ContinuationOptions):
        self.batch = batch
        self.members = np.asarray(members, dtype=int)
        self.opts = opts

    def _pr(self, branches: np.ndarray, speeds: np.ndarray):
        models, pr = self.batch.repack(speeds, [int(self.members[b]) for b in branches])
        return models, pr

    def evaluate(self, branches, u, speeds, tangents=True):
        models, pr = self._pr(branches, speeds)
        steps = self.batch.S[self.members[branches]]
        uE, M, st, status = self.batch.integrate(u, self.opts.period, tangents=tangents, pr=pr, steps=steps,
                                                 members=self.members[branches])
        return models, uE, M, st, status

    def correct(self, branches, u_pred, s_pred, tw=None, u_scale=None):
        """Newton for each branch: fixed speed (tw None) or with the arclength condition along tw.

        Returns (u, s, converged, iterations, mono, stats, models)."""
        o = self.opts
        B = len(branches)
        u = np.array(u_pred, dtype=float, copy=True)
        s = np.array(s_pred, dtype=float, copy=True)
        conv = np.zeros(B, dtype=bool)
        dead = np.zeros(B, dtype=bool)
        iters = np.zeros(B, dtype=int)
        nr = self.batch.nr
        mono = np.full((B, nr, nr), np.nan)
        stats = np.full((B, self.batch.shape.m, self.batch.stats_width), np.nan)
        models = [None] * B
        eye = np.eye(nr)
        ss = o.speed_scale_rpm
        for it in range(o.max_iter + 1):
            act = np.flatnonzero(~conv & ~dead)
            if act.size == 0:
                break
            mdl, uE, M, st, status = self.evaluate(branches[act], u[act], s[act], tangents=True)
            dGds = None
            if tw is not None:
                _, uE2, _, _, st2 = self.evaluate(branches[act], u[act], s[act] + o.eps_rpm, tangents=False)
                dGds = (uE2 - uE) / o.eps_rpm
            for c, k in enumerate(act):
                mono[k], stats[k], models[k] = M[c], st[c], mdl[c]
                G = uE[c] - u[k]
                scale = 1.0 + np.abs(u[k]).max()
                res = np.abs(G).max() / scale
                if status[c] != 0 or not np.isfinite(res):
                    dead[k] = True
                    continue
                N = 0.0
                if tw is not None:
                    N = float(tw[k, :nr] @ (u[k] - u_pred[k]) / u_scale[k] + tw[k, nr] * (s[k] - s_pred[k]) / ss)
                if res <= o.tol and abs(N) <= 1e-9:
                    conv[k] = True
                    iters[k] = it
                    continue
                if it == o.max_iter:
                    dead[k] = True
                    continue
                try:
                    if tw is None:
                        du = np.linalg.solve(M[c] - eye, -G)
                        ds = 0.0
                    else:
                        J = np.zeros((nr + 1, nr + 1))
                        J[:nr, :nr] = M[c] - eye
                        J[:nr, nr] = dGds[c]
                        J[nr, :nr] = tw[k, :nr] / u_scale[k]
                        J[nr, nr] = tw[k, nr] / ss
                        d = np.linalg.solve(J, -np.concatenate([G, [N]]))
                        du, ds = d[:nr], d[nr]
                except np.linalg.LinAlgError:
                    dead[k] = True
                    continue
                if np.abs(du).max() > 2.0 * scale or abs(ds) > 5.0 * o.max_step_rpm:
                    dead[k] = True          # the corrector is running away: retry with a smaller step
                    continue
                u[k] = u[k] + du
                s[k] = s[k] + ds
                iters[k] = it + 1
        return u, s, conv, iters, mono, stats, models


def _point(stepper, b, idx, speed, u, mono, stats, model, period, member) -> Point:
    fl = floquet(mono[None])
    row = orbit_columns(model, stats, period * int(stepper.batch.S[stepper.members[member]]))
    row.update({"orbit_converged": True, "floquet_max_abs": float(fl.max_abs[0]),
                "floquet_max_arg_deg": float(fl.max_arg_deg[0]), "stable": bool(fl.stable[0]),
                "n_unstable": int(fl.n_unstable[0]), "trivial_multiplier_gap": float(fl.trivial_gap[0])})
    return Point(branch=b, index=idx, period=period, speed_rpm=float(speed), u=u.copy(),
                 multipliers=fl.multipliers[0], row=row)


def continue_branches(items: Sequence[GearSet | Model] | ShootingBatch, options: ContinuationOptions | None = None, *,
                      u0: np.ndarray | None = None, initial_states: Sequence | None = None,
                      settings: RunSettings | Sequence[RunSettings] | None = None,
                      branch_ids: Sequence[int] | None = None) -> ContinuationResult:
    """Continue one branch per variant in speed, all in lock step; detect, locate and classify bifurcations.

    Each variant starts at its own ``speed_rpm`` from ``u0`` (reduced section states, e.g. a shooting
    result's ``u``) or from ``initial_states`` / the static state after a warm-up, and the first point is
    found by Newton at fixed speed. Steps per period are fixed per branch (default: resolved at the
    start speed; pass the largest of the range's for accuracy at the low-speed end: fewer steps at high
    speed is what the ensemble does too).
    """
    o = options or ContinuationOptions()
    batch = items if isinstance(items, ShootingBatch) else ShootingBatch(items, settings)
    V = len(batch.models)
    bids = list(branch_ids) if branch_ids is not None else list(range(V))
    stepper = _Stepper(batch, range(V), o)
    if u0 is None:
        first = shoot(batch, o.period, initial_states=initial_states, warmup_periods=o.warmup_periods, tol=o.tol,
                      max_iter=2 * o.max_iter)
        u0 = first.u
    branches = np.arange(V)
    speeds0 = np.array([m.gearset.speed_rpm for m in batch.models], dtype=float)
    u, s, conv, it, mono, stats, models = stepper.correct(branches, np.asarray(u0, float), speeds0)
    res = ContinuationResult(points=[], specials=[])
    last: list = [None] * V
    prev: list = [None] * V
    active = conv.copy()
    for b in range(V):
        if conv[b]:
            last[b] = _point(stepper, bids[b], 0, s[b], u[b], mono[b], stats[b], models[b], o.period, b)
            res.points.append(last[b])
        else:
            res.ended[bids[b]] = "no orbit at the start speed"
    u_scale = np.array([o.u_scale_factor * (1.0 + np.abs(x).max()) for x in u])
    ss = o.speed_scale_rpm
    step = np.full(V, o.step_rpm / ss)      # ds in w units (arclength) or in speed / ss (natural)
    count = np.ones(V, dtype=int)
    lo = o.speed_min_rpm if o.speed_min_rpm is not None else -math.inf
    hi = o.speed_max_rpm if o.speed_max_rpm is not None else math.inf
    while active.any():
        act = np.flatnonzero(active)
        u_pred = np.empty((act.size, batch.nr))
        s_pred = np.empty(act.size)
        tw = np.empty((act.size, batch.nr + 1))
        for c, b in enumerate(act):
            A = last[b]
            if prev[b] is None:
                t = np.zeros(batch.nr + 1)
                t[batch.nr] = float(o.direction)
            else:
                P0 = prev[b]
                t = np.concatenate([(A.u - P0.u) / u_scale[b], [(A.speed_rpm - P0.speed_rpm) / ss]])
                t /= np.linalg.norm(t)
            tw[c] = t
            if o.method == "natural" or prev[b] is None:
                ds_sp = math.copysign(step[b] * ss, t[batch.nr] if t[batch.nr] != 0 else o.direction)
                frac = ds_sp / (t[batch.nr] * ss) if t[batch.nr] != 0 else 0.0
                u_pred[c] = A.u + frac * t[:batch.nr] * u_scale[b]
                s_pred[c] = A.speed_rpm + ds_sp
            else:
                u_pred[c] = A.u + step[b] * t[:batch.nr] * u_scale[b]
                s_pred[c] = A.speed_rpm + step[b] * t[batch.nr] * ss
        first_step = all(prev[b] is None for b in act)
        if o.method == "natural" or first_step:
            # natural-parameter corrector (also the first step of pseudo-arclength: no secant yet)
            un, sn, cv, its, mn, stn, mdl = stepper.correct(act, u_pred, s_pred)
        else:
            us = u_scale[act]
            un, sn, cv, its, mn, stn, mdl = stepper.correct(act, u_pred, s_pred, tw=tw, u_scale=np.asarray(us))
        new_pts = {}
        for c, b in enumerate(act):
            if cv[c] and o.method == "arclength" and not first_step:
                # reject a corrector that left the predicted neighbourhood (branch jumping)
                A = last[b]
                dist = math.hypot(np.linalg.norm(un[c] - A.u) / u_scale[b], (sn[c] - A.speed_rpm) / ss)
                if dist > 1.5 * step[b]:
                    cv[c] = False
            if not cv[c]:
                step[b] *= 0.5
                if step[b] * ss < o.min_step_rpm:
                    active[b] = False
                    res.ended[bids[b]] = ("corrector failed at the minimum step (a fold, for natural-parameter "
                                          "continuation)" if o.method == "natural"
                                          else "corrector failed at the minimum step")
                continue
            pt = _point(stepper, bids[b], int(count[b]), sn[c], un[c], mn[c], stn[c], mdl[c], o.period, b)
            count[b] += 1
            new_pts[b] = pt
            step[b] = min(step[b] * (1.3 if its[c] <= 3 else 1.0), o.max_step_rpm / ss)
        # bifurcations between last[b] and the new point, located by bisection (batched over tasks)
        tasks = []
        for b, pt in new_pts.items():
            for kind in detect(last[b].multipliers, pt.multipliers):
                tasks.append((b, kind, last[b], pt))
        if tasks and o.locate:
            for (_b, kind, _A, Bp), sp in zip(tasks, _locate(stepper, tasks, u_scale, o)):
                if sp is not None:
                    res.specials.append(sp)
                    Bp.bifurcation = kind if Bp.bifurcation == "none" else Bp.bifurcation
        elif tasks:
            for _b, kind, _A, Bp in tasks:
                Bp.bifurcation = kind
        for b, pt in new_pts.items():
            res.points.append(pt)
            prev[b], last[b] = last[b], pt
            if not (lo <= pt.speed_rpm <= hi):
                active[b] = False
                res.ended[bids[b]] = "left the speed range"
            elif count[b] >= o.max_points:
                active[b] = False
                res.ended[bids[b]] = "max_points reached"
    return res


def _locate(stepper: _Stepper, tasks, u_scale, o: ContinuationOptions) -> list:
    """Bisection on the arclength between the two points of each task, all tasks in one batch."""
    ss = o.speed_scale_rpm
    nr = stepper.batch.nr
    T = len(tasks)
    branches = np.array([b for b, _, _, _ in tasks])
    tw = np.empty((T, nr + 1))
    base = np.empty((T, nr + 1))
    length = np.empty(T)
    us = u_scale[branches]
    for k, (_b, _kind, A, B) in enumerate(tasks):
        wa = np.concatenate([A.u / us[k], [A.speed_rpm / ss]])
        wb = np.concatenate([B.u / us[k], [B.speed_rpm / ss]])
        d = wb - wa
        length[k] = np.linalg.norm(d)
        tw[k] = d / length[k]
        base[k] = wa
    lo = np.zeros(T)
    hi = length.copy()
    ref = [test_functions(A.multipliers) for _, _, A, _ in tasks]
    kinds = [kind for _, kind, _, _ in tasks]
    best = [None] * T
    for _ in range(o.bisection_steps):
        mid = 0.5 * (lo + hi)
        w = base + mid[:, None] * tw
        u_pred = w[:, :nr] * us[:, None]
        s_pred = w[:, nr] * ss
        u, s, cv, its, mono, stats, mdl = stepper.correct(branches, u_pred, s_pred, tw=tw, u_scale=us)
        for k in range(T):
            if not cv[k]:
                hi[k] = mid[k]          # cannot resolve further: keep the bracket's lower half
                continue
            mu = floquet(mono[k][None]).multipliers[0]
            f = test_functions(mu)
            slot = {"fold": 0, "period_doubling": 1, "neimark_sacker": 2}[kinds[k]]
            same = (f[slot] == ref[k][slot])
            if same:
                lo[k] = mid[k]
            else:
                hi[k] = mid[k]
            pt = _point(stepper, int(tasks[k][2].branch), tasks[k][2].index, s[k], u[k], mono[k], stats[k], mdl[k],
                        o.period, int(branches[k]))
            pt.bifurcation, pt.special = kinds[k], True
            if kinds[k] == "period_doubling":
                w_, V_ = np.linalg.eig(mono[k])
                j = int(np.argmin(np.abs(w_ + 1.0)))
                vec = np.real(V_[:, j])
                pt.eigvec = vec / np.linalg.norm(vec)
            best[k] = pt
    return best


def switch_period_doubling(batch: ShootingBatch, point: Point, *, member: int = 0,
                           amplitudes: Sequence[float] = (0.02, 0.05, 0.1, 0.2), tol: float = DEFAULT_TOL,
                           max_iter: int = 20):
    """Start the period-2q branch at a located period-doubling point.

    The period-2q orbits leave the point (u*, s*) along v, the eigenvector of the multiplier -1, with the
    speed stationary (a pitchfork of P^(2q)). So the Newton on P^(2q)(u) - u = 0 starts from
    u* +- eps v at s*, with the speed free and the component along v held (the arclength condition with
    the tangent (v, 0)): that keeps it off the period-q orbit, which plain Newton falls back to.
    eps = amplitude (1 + |u*|_inf); the first genuinely period-2q orbit (|P^q(u) - u| > 1e-6 relative) is
    returned as (u, speed_rpm), or None.
    """
    if point.eigvec is None:
        raise ValueError("not a located period-doubling point")
    q2 = 2 * point.period
    opts = ContinuationOptions(period=q2, tol=tol, max_iter=max_iter)
    st = _Stepper(batch, [member], opts)
    scale = 1.0 + np.abs(point.u).max()
    for amp in amplitudes:
        for sign in (1.0, -1.0):
            eps = sign * amp * scale
            tw = np.concatenate([point.eigvec, [0.0]])[None]
            u_pred = (point.u + eps * point.eigvec)[None]
            u, s, cv, its, mono, stats, mdl = st.correct(np.array([0]), u_pred, np.array([point.speed_rpm]), tw=tw,
                                                         u_scale=np.array([1.0]))
            if not cv[0]:
                continue
            _, u1, _, _, _ = _Stepper(batch, [member], ContinuationOptions(period=point.period)).evaluate(
                np.array([0]), u[:1], s[:1], tangents=False)
            gap = np.abs(u1[0] - u[0]).max() / (1.0 + np.abs(u[0]).max())
            if gap > 1e-6:
                return u[0], float(s[0])
    return None


class SubBatch:
    """A view of a ShootingBatch for one member at given parameter rows (for newton())."""

    def __init__(self, batch: ShootingBatch, member: int, pr: np.ndarray):
        self._b, self.pr, self.member = batch, pr, member
        self.nr, self.shape, self.stats_width = batch.nr, batch.shape, batch.stats_width
        self.S = np.full(pr.shape[0], batch.S[member], dtype=np.int32)

    def integrate(self, u, periods, *, tangents=True, pr=None, idx=None):
        pr = self.pr if pr is None else pr
        S = self.S
        if idx is not None:
            pr, S = pr[idx], S[idx]
        return self._b.integrate(u, periods, tangents=tangents, pr=np.ascontiguousarray(pr), steps=S,
                                 members=np.full(pr.shape[0], self.member))
