"""Figures with matplotlib, written to PNG without a display: the stiffness figures (the paper's Figs. 5-7)
and the bifurcation diagram of continuation branches."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from herringbone.model.assembly import Model
from herringbone.model.stiffness import make_waveform, n_pair_terms, single_pair_ratio


def stiffness_figure(model: Model, t_s: np.ndarray, tw: np.ndarray, sw: np.ndarray, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = model.kinds
    fig, axes = plt.subplots(len(kinds), 2, figsize=(12, 3.6 * len(kinds)), squeeze=False)
    geo = model.geometry
    for k, kind in enumerate(kinds):
        mg = geo.meshes[kind]
        km = float(model.k_mean[model.kind_index == k][0])
        label = {"sp": "S-P", "rp": "R-P", "": "pair"}[kind]
        # Fig. 5: single tooth pairs and their sum over one cycle, in mesh periods.
        ax = axes[k, 0]
        u = np.linspace(0.0, 3.0, 1500)
        total = np.zeros_like(u)
        for n in range(-n_pair_terms(mg.eps_alpha, mg.eps_beta), 4):
            one = single_pair_ratio(u - n, mg.eps_alpha, mg.eps_beta) * km / 1e9
            total += one
            if one.max() > 0:
                ax.plot(u, one, "--", lw=0.9, color="0.5")
        ax.plot(u, total, "k-", lw=1.6, label="total (TW)")
        ax.set_title(f"{label}: single tooth pairs and total TW stiffness (case {mg.case}, "
                     f"eps_alpha={mg.eps_alpha:.3f}, eps_beta={mg.eps_beta:.3f})", fontsize=9)
        ax.set_xlabel("time / mesh period")
        ax.set_ylabel("stiffness (GN/m)")
        ax.legend(fontsize=8)
        # Fig. 7: TW against SW of planet 1 (L half) over the time window, at the set's speed.
        ax = axes[k, 1]
        j = int(np.flatnonzero(model.kind_index == k)[0])
        ax.plot(t_s * 1e3, tw[:, j] / 1e9, "k-", lw=1.4, label=f"TW {model.mesh_names[j]}")
        ax.plot(t_s * 1e3, sw[:, j] / 1e9, "C3-", lw=1.2, label=f"SW {model.mesh_names[j]}")
        for jj in np.flatnonzero(model.kind_index == k)[1:]:
            if model.phasing.sides[jj] == "L":
                ax.plot(t_s * 1e3, tw[:, jj] / 1e9, lw=0.7, alpha=0.6, label=f"TW {model.mesh_names[jj]}")
        ax.set_title(f"{label}: TW against SW at {model.gearset.speed_rpm:g} r/min", fontsize=9)
        ax.set_xlabel("time (ms)")
        ax.set_ylabel("stiffness (GN/m)")
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def sinusoid_twin(model: Model):
    """The same model's stiffness with the sinusoidal waveform (aligned, default ratio) per kind."""
    gs = model.gearset
    out = []
    for kind in model.kinds:
        mg = model.geometry.meshes[kind]
        ratio = {"sp": gs.sinusoid_ratio_sp, "rp": gs.sinusoid_ratio_rp, "": gs.sinusoid_ratio}[kind]
        out.append(make_waveform("sinusoid", mg.eps_alpha, mg.eps_beta, ratio, gs.sinusoid_phase))
    return tuple(out)


MARKERS = {"fold": ("o", "tab:red"), "period_doubling": ("s", "tab:purple"), "neimark_sacker": ("^", "tab:green")}


def bifurcation_diagram(tables, path, *, y: str = "kv_max_rp", labels=None, brute=None, title: str = "") -> None:
    """Bifurcation diagram (PNG): each branch table (``ContinuationResult.table()`` or branches.parquet
    rows of one branch) against speed, stable parts solid and unstable parts dashed, special points
    marked by type; ``brute`` optional {label: (speeds, values)} of brute-force sweeps as dots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 5))
    colors = ["tab:blue", "tab:orange", "tab:brown", "tab:gray"]
    for i, tb in enumerate(tables):
        tb = tb[~tb["special"]] if "special" in tb else tb
        x, v, st = tb["speed_rpm"].to_numpy(), tb[y].to_numpy(), tb["stable"].to_numpy(bool)
        c = colors[i % len(colors)]
        lab = labels[i] if labels else f"branch {i}"
        for j in range(len(x) - 1):
            ax.plot(x[j:j + 2], v[j:j + 2], "-" if (st[j] and st[j + 1]) else "--", color=c, lw=1.8 if st[j] else 1.0,
                    label=lab if j == 0 else None)
    for i, tb in enumerate(tables):
        if "special" not in tb:
            continue
        for kind, (mk, col) in MARKERS.items():
            s = tb[tb["special"] & (tb["bifurcation"] == kind)]
            if len(s):
                first = i == 0 or kind not in ax.get_legend_handles_labels()[1]
                ax.plot(s["speed_rpm"], s[y], mk, color=col, ms=7, mfc="none", mew=1.5,
                        label=kind.replace("_", " ") if first else None)
    for lab, (xs, ys) in (brute or {}).items():
        ax.plot(xs, ys, "." if "up" in lab else "x", ms=6, label=lab)
    ax.set_xlabel("speed_rpm (sun, r/min)")
    ax.set_ylabel(y)
    ax.set_title(title or "stable: solid, unstable: dashed")
    handles, names = ax.get_legend_handles_labels()
    seen = {}
    for h, n in zip(handles, names):
        seen.setdefault(n, h)
    ax.legend(seen.values(), seen.keys(), fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _agg_plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def optimization_history(trials, objectives: list[tuple[str, str]], path) -> None:
    """Objective value of every trial against its number (feasible filled, infeasible open, failed
    trials as ticks at the bottom) and the best feasible value so far; ``objectives`` [(name, direction)]."""
    plt = _agg_plt()
    fig, axes = plt.subplots(len(objectives), 1, figsize=(8.5, 3.4 * len(objectives)), squeeze=False)
    done = trials["state"] == "COMPLETE"
    feas = done & trials["feasible"].astype(bool)
    for a, (name, direction) in zip(axes[:, 0], objectives):
        y = trials[name].to_numpy(dtype=float)
        a.plot(trials.loc[feas, "trial"], y[feas.to_numpy()], "o", ms=4, color="C0", label="feasible")
        a.plot(trials.loc[done & ~feas, "trial"], y[(done & ~feas).to_numpy()], "o", ms=4, mfc="none",
               color="C3", label="infeasible")
        if (~done).any():
            lo = np.nanmin(y) if np.isfinite(y).any() else 0.0
            a.plot(trials.loc[~done, "trial"], np.full(int((~done).sum()), lo), "|", ms=10, color="0.4",
                   label="failed")
        best = np.where(feas.to_numpy(), y if direction == "minimize" else -y, np.inf)
        run = np.minimum.accumulate(best)
        run = run if direction == "minimize" else -run
        a.step(trials["trial"], np.where(np.isfinite(run), run, np.nan), where="post", color="k", lw=1.2,
               label="best feasible so far")
        if "round" in trials:
            for r0 in trials.groupby("round")["trial"].min().to_numpy()[1:]:
                a.axvline(r0 - 0.5, color="0.85", lw=0.7, zorder=0)
        a.set_xlabel("trial (grey lines: rounds)")
        a.set_ylabel(f"{name} ({direction})")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle("Optimisation history")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def pareto_front(trials, names: tuple[str, str], front_trials: list[int], path) -> None:
    """Two objectives of every complete trial, the Pareto front of the feasible ones joined."""
    plt = _agg_plt()
    fig, ax = plt.subplots(figsize=(6.5, 5))
    done = trials[trials["state"] == "COMPLETE"]
    feas = done[done["feasible"].astype(bool)]
    ax.plot(feas[names[0]], feas[names[1]], "o", ms=4, color="C0", alpha=0.6, label="feasible")
    bad = done[~done["feasible"].astype(bool)]
    if len(bad):
        ax.plot(bad[names[0]], bad[names[1]], "o", ms=4, mfc="none", color="C3", label="infeasible")
    front = done[done["trial"].isin(front_trials)].sort_values(names[0])
    ax.plot(front[names[0]], front[names[1]], "-s", ms=6, color="k", mfc="gold", label="Pareto front")
    for _, r in front.iterrows():
        ax.annotate(str(int(r["trial"])), (r[names[0]], r[names[1]]), fontsize=7, xytext=(3, 3),
                    textcoords="offset points")
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Pareto front (labels: trial numbers)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def param_importances(importances: dict, path) -> None:
    """PED-ANOVA importance of each design variable, one group of bars per objective."""
    plt = _agg_plt()
    objs = [o for o, v in importances.items() if "_note" not in v]
    params = sorted({p for o in objs for p in importances[o]})
    fig, ax = plt.subplots(figsize=(max(5.5, 1.6 * len(params) + 2), 3.8))
    width = 0.8 / max(len(objs), 1)
    x = np.arange(len(params))
    for k, o in enumerate(objs):
        ax.bar(x + (k - (len(objs) - 1) / 2) * width, [importances[o].get(p, 0.0) for p in params], width, label=o)
    ax.set_xticks(x, params, fontsize=8)
    ax.set_ylabel("importance (normalised)")
    ax.set_title("Parameter importances (PED-ANOVA, Optuna)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
