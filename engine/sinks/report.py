"""``herringbone report DIR``: PNG figures and one HTML page from a results directory.

Figures: peak Kv against speed per factor level; TW against SW; the bifurcation diagram (Poincare
deflections against speed); a map of peak Kv over (helix angle, speed) with the three helix cases
marked; the Campbell diagram (predicted resonances over the measured response); Sobol indices for a
sensitivity design. A figure whose factors are absent from the study is skipped with a note. An
optimisation study (``optimize:``) has its own figures instead: the history of its trials, the Pareto
front of two objectives and the parameter importances, and the best designs with their viewer command.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import numpy as np
import pandas as pd

import herringbone.results.reader as results_mod
from herringbone.model.assembly import assemble
from herringbone.model.modes import campbell, modal_analysis
from herringbone.parameters.loading import gearset_from_mapping
from herringbone.sinks.common import factor_names, fmt_value
from herringbone.sinks.figures import bifurcation_diagram, optimization_history, param_importances, pareto_front
from herringbone.study.execute import variant
from herringbone.study.optimize import best_lines
from herringbone.study.schema import load_study

MAX_LINES = 12
PIN_ERROR_COLUMNS = ("planet_pin_error_radial_um", "planet_pin_error_tangential_um")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _kinds(summary) -> list[str]:
    return [k for k in ("sp", "rp") if f"kv_max_{k}" in summary] or [""]


def _col(metric: str, kind: str) -> str:
    return f"{metric}_{kind}" if kind else metric


def _groups(summary, others: list[str]):
    if not others:
        yield "all variants", summary
        return
    for key, sub in summary.groupby(others, sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        yield ", ".join(f"{k}={fmt_value(v, '.4g')}" for k, v in zip(others, key)), sub


def fig_kv_speed(res, out: Path, notes: list[str]) -> Path | None:
    s = res.summary[res.summary["status"] == "ok"]
    if "speed_rpm" not in factor_names(res) or s.empty:
        notes.append("peak Kv against speed: speed_rpm is not a factor of this study")
        return None
    plt = _plt()
    kinds = _kinds(s)
    others = [f for f in factor_names(res) if f not in ("speed_rpm", "helix_angle_deg")]
    if "helix_angle_deg" in factor_names(res):
        others = ["helix_angle_level"] + others if "helix_angle_level" in s else ["helix_angle_deg"] + others
    if "sweep_direction" in s:
        others.append("sweep_direction")
    # a one-planet pin error by its numeric level (the list column differs with N), and no single levels
    others = [f"{f}_level" if f in PIN_ERROR_COLUMNS and f"{f}_level" in s else f for f in others]
    others = [f for f in others if s[f].nunique(dropna=False) > 1] or others[:1]
    many = len(list(_groups(s, others))) > 6
    fig, axes = plt.subplots(1, len(kinds), figsize=(6.5 * len(kinds), 4.2), squeeze=False)
    for a, kind in zip(axes[0], kinds):
        for n, (label, sub) in enumerate(_tr_groups(s, others) if many else _groups(s, others)):
            if n >= MAX_LINES:
                notes.append(f"peak Kv against speed: only the first {MAX_LINES} factor levels are drawn")
                break
            sub = sub.sort_values("speed_rpm")
            a.plot(sub["speed_rpm"], sub[_col("kv_max", kind)], "-o", ms=2.5, lw=1.1, label=label)
        a.set_xlabel("input speed (r/min)")
        a.set_ylabel(f"peak Kv {kind.upper() or 'pair'}")
        a.grid(alpha=0.3)
        if not many:
            a.legend(fontsize=7)
    fig.suptitle("Peak dynamic factor against speed")
    fig.tight_layout()
    if many:
        _legend_below(fig, axes[0][0])
    path = out / "kv_vs_speed.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_tw_sw(res, out: Path, notes: list[str]) -> Path | None:
    s = res.summary[res.summary["status"] == "ok"]
    if "waveform" not in factor_names(res) or "speed_rpm" not in factor_names(res):
        notes.append("TW against SW: the study varies neither waveform and speed together")
        return None
    plt = _plt()
    kinds = _kinds(s)
    fig, axes = plt.subplots(1, len(kinds), figsize=(6.5 * len(kinds), 4.2), squeeze=False)
    for a, kind in zip(axes[0], kinds):
        for wf, style in (("trapezoid", "k-"), ("sinusoid", "C3--"), ("constant", "C2:")):
            sub = s[s["waveform"] == wf]
            if sub.empty:
                continue
            g = sub.groupby("speed_rpm")
            a.plot(g[_col("kv_max", kind)].mean().index, g[_col("kv_max", kind)].mean().values, style,
                   label=f"{wf}: peak Kv")
            a.plot(g[_col("kv_peak_mean", kind)].mean().index, g[_col("kv_peak_mean", kind)].mean().values,
                   style, alpha=0.45, lw=0.9, label=f"{wf}: mean over meshes of the peak")
        a.set_xlabel("input speed (r/min)")
        a.set_ylabel(f"Kv {kind.upper() or 'pair'}")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle("Trapezoid (TW) against sinusoidal (SW) stiffness")
    fig.tight_layout()
    path = out / "tw_vs_sw.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_bifurcation(res, out: Path, notes: list[str]) -> Path | None:
    s = res.summary
    if "speed_rpm" not in factor_names(res) or "poincare_defl_um" not in res.arrays:
        notes.append("bifurcation diagram: speed_rpm is not a factor of this study")
        return None
    plt = _plt()
    P = res.arrays["poincare_defl_um"]
    var_pos = {int(v): k for k, v in enumerate(res.arrays["variant"])}
    others = [f for f in factor_names(res) if f != "speed_rpm"]
    if "sweep_direction" in s:
        others.append("sweep_direction")
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for n, (label, sub) in enumerate(_groups(s[s["status"] == "ok"], others)):
        if n >= 6:
            notes.append("bifurcation diagram: only the first 6 factor levels are drawn")
            break
        xs, ys = [], []
        for _, r in sub.iterrows():
            pts = P[var_pos[int(r["variant"])], :, 0]
            xs.append(np.full(pts.shape, r["speed_rpm"]))
            ys.append(pts)
        if xs:
            ax.plot(np.concatenate(xs), np.concatenate(ys), ".", ms=1.5, label=label)
    ax.set_xlabel("input speed (r/min)")
    ax.set_ylabel("deflection of the first mesh at t = n T_m (um)")
    ax.set_title("Bifurcation diagram (Poincare section against speed)")
    ax.grid(alpha=0.3)
    if others:
        ax.legend(fontsize=7, markerscale=6)
    fig.tight_layout()
    path = out / "bifurcation.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_helix_map(res, out: Path, notes: list[str]) -> Path | None:
    s = res.summary[res.summary["status"] == "ok"]
    f = factor_names(res)
    if not ("helix_angle_deg" in f and "speed_rpm" in f):
        notes.append("helix-angle map: the study does not vary helix_angle_deg and speed_rpm together")
        return None
    plt = _plt()
    kinds = _kinds(s)
    fig, axes = plt.subplots(1, len(kinds), figsize=(6.5 * len(kinds), 4.5), squeeze=False)
    for a, kind in zip(axes[0], kinds):
        sub = s
        if "waveform" in f:
            sub = s[s["waveform"] == "trapezoid"] if (s["waveform"] == "trapezoid").any() else s
        sc = a.scatter(sub["speed_rpm"], sub["helix_angle_deg"], c=sub[_col("kv_max", kind)], cmap="viridis",
                       s=28, marker="s")
        fig.colorbar(sc, ax=a, label=f"peak Kv {kind.upper() or 'pair'}")
        for k2, ls in (("sp", "--"), ("rp", ":")) if kinds != [""] else (("", "--"),):
            col = _col("beta0_deg", k2)
            if col in sub:
                b0 = float(sub[col].median())
                a.axhline(b0, color="w", ls=ls, lw=1.2)
                a.text(sub["speed_rpm"].min(), b0, f" beta0 {k2.upper()} = {b0:.2f} deg (case 2)", color="w",
                       va="bottom", fontsize=7)
        case_col = _col("case", kind)
        if case_col in sub:
            for c, mk in ((1, "1"), (2, "2"), (3, "3")):
                hit = sub[sub[case_col] == c]
                if not hit.empty:
                    a.text(hit["speed_rpm"].max(), hit["helix_angle_deg"].median(), f" case {mk}", fontsize=8,
                           ha="left", va="center")
        a.set_xlabel("input speed (r/min)")
        a.set_ylabel("helix angle (deg)")
    fig.suptitle("Peak Kv over helix angle and speed (lines: critical angles beta0)")
    fig.tight_layout()
    path = out / "helix_map.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


KIND_COLOURS = {"rotational": "C0", "planet": "C1", "translational": "C2"}   # docs/model.md (8.15) labels


def _variant_gearset(res, v: int):
    return variant(load_study(Path(res.path) / "study.yaml"), v)[0]


def _varies_structure(res) -> bool:
    """Whether a factor other than the operating point changes the modes (then the first variant's are drawn)."""
    return any(f not in ("speed_rpm", "torque_nm", "te_amplitude_um", "te_phase_deg", "waveform")
               for f in factor_names(res))


def fig_campbell(res, out: Path, notes: list[str]) -> Path | None:
    s = res.summary[res.summary["status"] == "ok"]
    if "speed_rpm" not in factor_names(res) or s.empty:
        notes.append("Campbell diagram: speed_rpm is not a factor of this study")
        return None

    base = dict(res.study.get("base_parameters") or {})
    gs = gearset_from_mapping(base)
    which = "the base gear set"
    tr = res.translational_rows()
    if not tr.empty and not gs.is_translational:
        # a study of both models: the modes of its first translational variant (the richer spectrum)
        gs, which = _variant_gearset(res, int(tr["variant"].iloc[0])), f"variant {int(tr['variant'].iloc[0])}"
    elif gs.is_translational and tr["variant"].nunique() > 1 and _varies_structure(res):
        gs, which = _variant_gearset(res, int(tr["variant"].iloc[0])), f"variant {int(tr['variant'].iloc[0])}"
    if gs.is_translational:
        notes.append(f"Campbell diagram: modes of the translational model (docs/model.md (8.15)) of {which}")
    model = assemble(gs)
    modes = modal_analysis(model)
    camp = campbell(model, modes, harmonics=4)
    plt = _plt()
    lo, hi = float(s["speed_rpm"].min()), float(s["speed_rpm"].max())
    kinds = _kinds(s)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8.5, 7.5), sharex=True, gridspec_kw={"height_ratios": [1.2, 1]})
    per_rpm = model.omega_m / (2 * np.pi) / gs.speed_rpm
    n = np.linspace(0, hi * 1.05, 200)
    f_top = max(m.frequency_hz for m in modes)
    ymax = max(min(f_top * 1.08, 4 * per_rpm * hi * 1.1), min(m.frequency_hz for m in modes) * 1.3)
    for l in range(1, 5):
        a1.plot(n, l * per_rpm * n, color="0.6", lw=0.8)
        x_end = min(hi * 1.05, ymax / (l * per_rpm))
        a1.text(x_end, min(l * per_rpm * x_end, ymax), f" {l} f_m", fontsize=7, va="top", clip_on=True)
    for m in {(c.frequency_hz, c.kind, c.family) for c in camp}:
        a1.axhline(m[0], color=KIND_COLOURS.get(m[1], "C4"), lw=0.8, ls="-" if m[2] == "in_phase" else ":")
    for c in camp:
        if lo * 0.9 <= c.speed_rpm <= hi * 1.05:
            a1.plot(c.speed_rpm, c.frequency_hz, "o" if c.excited else "x", color="C3" if c.excited else "0.4", ms=5)
            a2.axvline(c.speed_rpm, color="C3" if c.excited else "0.7", lw=1.0 if c.excited else 0.7,
                       ls="-" if c.excited else ":")
    a1.set_ylabel("frequency (Hz)")
    a1.set_ylim(0, ymax)
    model_text = ("the translational model, " + which) if gs.is_translational else which
    a1.set_title("Campbell diagram of " + model_text + ": o excited by planet phasing, x not\n(blue rotational, "
                 "orange planet" + (", green translational" if gs.is_translational else "") + "; dotted twist)",
                 fontsize=9)
    for kind in kinds:
        g = s.groupby("speed_rpm")[_col("kv_max", kind)].max()
        a2.plot(g.index, g.values, "-o", ms=2.5, label=f"peak Kv {kind.upper() or 'pair'} (max over levels)")
    a2.set_xlabel("input speed (r/min)")
    a2.set_ylabel("peak Kv")
    a2.set_xlim(0, hi * 1.1)
    a2.legend(fontsize=8)
    a2.grid(alpha=0.3)
    fig.tight_layout()
    path = out / "campbell.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ------------------------------------------------------------------ translational rows (docs/model.md section 8)
_SHORT = {"planet_pin_error_tangential_um_level": "pin e_t (um)", "planet_pin_error_radial_um_level": "pin e_r (um)",
          "planet_pin_error_tangential_um": "pin e_t (um)", "planet_pin_error_radial_um": "pin e_r (um)",
          "bearing_stiffness_sun_n_m": "sun bearing", "bearing_stiffness_carrier_n_m": "carrier bearing",
          "bearing_stiffness_planet_n_m": "planet bearing", "bearing_stiffness_ring_n_m": "ring bearing",
          "n_planets": "N"}


def _level_text(name: str, v) -> str:
    if name.startswith(("bearing_stiffness_", "axial_stiffness_", "torsional_stiffness_")):
        if isinstance(v, str) or np.isinf(float(v)):
            return "rigid"
        return "floating" if float(v) == 0.0 else f"{float(v):.3g} N/m"
    return fmt_value(v, ".4g")


def _tr_groups(summary, others: list[str]):
    """(label, rows) per combination of the other factors, with short names a legend can hold."""
    if not others:
        yield "", summary
        return
    for key, sub in summary.groupby(others, sort=True, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        yield ", ".join(f"{_SHORT.get(k, k)} {_level_text(k, v)}" for k, v in zip(others, key)), sub


def _legend_below(fig, ax) -> None:
    """One legend for every panel, below them (the lines of a load-sharing study outnumber a panel's room)."""
    handles, labels = ax.get_legend_handles_labels()
    if not labels:
        return
    ncol = min(3, len(labels))
    legend_in = 0.17 * -(-len(labels) // ncol) + 0.15
    width, height = fig.get_size_inches()
    fig.set_size_inches(width, height + legend_in)
    fig.subplots_adjust(bottom=(legend_in + 0.55) / (height + legend_in), top=1.0 - 0.75 / (height + legend_in))
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=7, frameon=False)


def _tr_others(res, s) -> list[str]:
    """The factors other than speed and model, a one-planet pin error by its numeric level."""
    out = []
    for f in factor_names(res):
        if f in ("speed_rpm", "model"):
            continue
        out.append(f"{f}_level" if f"{f}_level" in s else f)
    if "sweep_direction" in s:
        out.append("sweep_direction")
    return [c for c in out if s[c].nunique(dropna=False) > 1]      # a single level labels nothing


def _tr_rows(res, notes: list[str], what: str):
    tr = res.translational_rows()
    if tr.empty:
        return None
    if "speed_rpm" not in factor_names(res):
        notes.append(f"{what}: speed_rpm is not a factor of this study")
        return None
    s = tr[tr["status"] == "ok"]
    if s.empty:
        notes.append(f"{what}: no translational variant ran ok")
        return None
    return s


def fig_load_sharing(res, out: Path, notes: list[str]) -> Path | None:
    """k_gamma_dyn against speed, one line per level of the other factors, the static k_gamma of the same
    variants dashed (docs/model.md (8.14)); one column per number of planets where that is a factor."""
    s = _tr_rows(res, notes, "load sharing")
    if s is None:
        return None
    plt = _plt()
    kinds = [k for k in ("sp", "rp") if f"k_gamma_dyn_{k}" in s]
    others = _tr_others(res, s)
    facet = "n_planets" if "n_planets" in others and s["n_planets"].nunique() > 1 else None
    if facet:
        others.remove(facet)
    facets = sorted(s[facet].unique()) if facet else [None]
    fig, axes = plt.subplots(len(kinds), len(facets), figsize=(5.6 * len(facets), 3.9 * len(kinds)),
                             squeeze=False, sharey="row")
    for c, fv in enumerate(facets):
        sf = s if facet is None else s[s[facet] == fv]
        for r, kind in enumerate(kinds):
            a = axes[r][c]
            for n, (label, sub) in enumerate(_tr_groups(sf, others)):
                if n >= MAX_LINES:
                    notes.append(f"load sharing: only the first {MAX_LINES} factor levels are drawn")
                    break
                sub = sub.sort_values("speed_rpm")
                col = f"C{n % 10}"
                a.plot(sub["speed_rpm"], sub[f"k_gamma_dyn_{kind}"], "-o", ms=2.5, lw=1.1, color=col,
                       label=label or "k_gamma_dyn")
                a.plot(sub["speed_rpm"], sub[f"k_gamma_{kind}"], "--", lw=0.9, color=col, alpha=0.8)
            a.axhline(1.0, color="0.5", lw=0.6)
            a.set_xlabel("input speed (r/min)")
            a.set_ylabel(f"k_gamma {kind.upper()} meshes")
            a.set_title(("" if facet is None else f"N = {fv}: ") + f"{kind.upper()} meshes, "
                        "dynamic (solid), static (dashed)", fontsize=9)
            a.grid(alpha=0.3)
            if not others:
                a.legend(fontsize=7)
    fig.suptitle("Load-sharing factor against speed (docs/model.md (8.14))")
    fig.tight_layout()
    if others:
        _legend_below(fig, axes[0][0])
    path = out / "load_sharing.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_bearing_forces(res, out: Path, notes: list[str]) -> Path | None:
    """Largest planet-bearing force (over the planets), the carrier's and the sun's bearing force, and the
    sun orbit against speed (docs/model.md (8.20), (8.21)), one line per level of the other factors."""
    s = _tr_rows(res, notes, "bearing forces")
    if s is None:
        return None
    plt = _plt()
    planet_cols = [c for c in s.columns if c.startswith("bearing_force_max_n_p") and c[21:].isdigit()]
    panels = []
    if planet_cols:
        panels.append(("largest planet-bearing force (N)", s[planet_cols].max(axis=1)))
    for body in ("sun", "carrier", "ring"):
        c = f"bearing_force_max_n_{body}"
        if c in s and s[c].notna().any():
            panels.append((f"{body} bearing force (N)", s[c]))
    if "sun_orbit_um" in s and s["sun_orbit_um"].notna().any():
        panels.append(("sun orbit radius (um)", s["sun_orbit_um"]))
    if not panels:
        notes.append("bearing forces: the translational rows have no elastic bearings")
        return None
    others = _tr_others(res, s)
    by_n = "n_planets" if "n_planets" in others else None
    colour_of = [c for c in others if c != by_n]
    colours = {k: f"C{i % 10}" for i, (k, _) in enumerate(_tr_groups(s, colour_of))}
    styles = {v: ls for v, ls in zip(sorted(s[by_n].unique()), ("-", "--", ":", "-."))} if by_n else {}
    cols = 2 if len(panels) > 1 else 1
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.2 * cols, 3.6 * rows + 0.9), squeeze=False)
    for a, (ylabel, values) in zip(axes.flat, panels):
        for n, (label, sub) in enumerate(_tr_groups(s, others)):
            if n >= 2 * MAX_LINES:
                notes.append(f"bearing forces: only the first {2 * MAX_LINES} factor levels are drawn")
                break
            sub = sub.sort_values("speed_rpm")
            ckey = next(k for k, g in _tr_groups(sub, colour_of))
            ls = styles.get(sub[by_n].iloc[0], "-") if by_n else "-"
            a.plot(sub["speed_rpm"], values.loc[sub.index], ls, marker="o", ms=2.5, lw=1.1,
                   color=colours.get(ckey, "k"), label=label or None)
        a.set_xlabel("input speed (r/min)")
        a.set_ylabel(ylabel)
        a.grid(alpha=0.3)
    for a in list(axes.flat)[len(panels):]:
        a.set_visible(False)
    fig.tight_layout()
    if others:
        _legend_below(fig, axes[0][0])
    fig.suptitle("Bearing forces and sun orbit against speed (largest over the record window)")
    path = out / "bearing_forces.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_sensitivity(res, out: Path, notes: list[str]) -> Path | None:
    sens = res.manifest.get("sensitivity")
    if not sens:
        return None
    plt = _plt()
    outs = list(sens)
    fig, axes = plt.subplots(1, len(outs), figsize=(5.5 * len(outs), 4), squeeze=False)
    for a, name in zip(axes[0], outs):
        facs = [k for k in sens[name] if not k.startswith("_")]
        x = np.arange(len(facs))
        for off, key, lab in ((-0.18, "S1", "first order"), (0.18, "ST", "total")):
            v = np.array([sens[name][f][key] for f in facs])
            lo = v - np.array([sens[name][f][f"{key}_lo"] for f in facs])
            hi = np.array([sens[name][f][f"{key}_hi"] for f in facs]) - v
            a.bar(x + off, v, 0.34, yerr=[np.maximum(lo, 0), np.maximum(hi, 0)], capsize=3, label=lab)
        a.set_xticks(x, facs, rotation=20, fontsize=8)
        a.set_title(f"Sobol indices of {name} (95 % bootstrap)", fontsize=9)
        a.legend(fontsize=8)
        a.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    path = out / "sensitivity.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_branches(res, out: Path, notes: list[str]) -> Path | None:
    """Continuation branches (stable solid, unstable dashed, special points marked), if the study has them."""
    p = Path(res.path) / "branches.parquet"
    if not p.exists():
        return None

    tb = pd.read_parquet(p)
    sp = Path(res.path) / "special_points.parquet"
    specials = pd.read_parquet(sp) if sp.exists() else pd.DataFrame()
    kinds = _kinds(res.summary)
    y = _col("kv_max", kinds[-1])
    tables, labels = [], []
    for b, sub in tb.groupby("branch", sort=True):
        sub = sub.assign(special=False)
        if not specials.empty and "branch" in specials:
            extra = specials[specials["branch"] == b].assign(special=True)
            if "bifurcation" not in extra and "type" in extra:
                extra = extra.assign(bifurcation=extra["type"])
            elif "type" in extra:
                extra = extra.assign(bifurcation=extra["type"].where(extra["type"].notna(), extra["bifurcation"]))
            sub = pd.concat([sub, extra], ignore_index=True)
        tables.append(sub)
        labels.append(f"branch {b}")
    path = out / "branches.png"
    bifurcation_diagram(tables, path, y=y if y in tb else tb.columns[0], labels=labels,
                        title="Continuation in speed: stable solid, unstable dashed")
    return path


def optimization_section(res, out: Path) -> tuple[list[Path], list[str]]:
    """An optimisation's figures (history, Pareto front, importances) and its HTML: the optimum with the
    command that opens each best design in the viewer, and the trial table."""

    trials = pd.read_parquet(Path(res.path) / "trials.parquet")
    study = load_study(Path(res.path) / "study.yaml")
    spec = study.optimize
    m = res.manifest
    objs = [(o.name, o.direction) for o in spec.objectives]
    figs = [out / "optimization_history.png"]
    optimization_history(trials, objs, figs[-1])
    best = m.get("optimum", {})
    if len(objs) >= 2:
        figs.append(out / "pareto_front.png")
        pareto_front(trials, (objs[0][0], objs[1][0]), [t["trial"] for t in best.get("trials", [])], figs[-1])
    if any("_note" not in v for v in (m.get("importances") or {}).values()):
        figs.append(out / "param_importances.png")
        param_importances(m["importances"], figs[-1])
    html_parts = [f"<h2>Optimum ({html.escape(best.get('kind', 'none'))})</h2><ul>"
                  + "".join(f"<li><code>{html.escape(line)}</code></li>" for line in best_lines(study, best))
                  + "</ul>"]
    ratio = m.get("cpu_wall_ratio")
    rounds = m.get("rounds") or []
    html_parts.append(f"<p>{m.get('n_trials')} trials in {len(rounds)} evaluated rounds of up to "
                      f"{spec.trials_per_round}, sampler {html.escape(spec.sampler.kind)}, seed {spec.sampler.seed}"
                      + (f"; process CPU time / wall time of the rounds' integration {ratio:.2f}" if ratio else "")
                      + ".</p>")
    html_parts.append("<h2>Trials</h2>" + trials.to_html(index=False, float_format=lambda v: f"{v:.5g}"))
    return figs, html_parts


def write_report(path: Path) -> Path:
    """Write DIR/report/index.html and its PNGs; return the page's path."""
    res = results_mod.open(path)
    out = Path(path) / "report"
    out.mkdir(exist_ok=True)
    notes: list[str] = []
    extra_html: list[str] = []
    if res.manifest.get("kind") == "optimize":
        figs, extra_html = optimization_section(res, out)
    else:
        figs = [f(res, out, notes) for f in (fig_kv_speed, fig_tw_sw, fig_bifurcation, fig_branches,
                                              fig_helix_map, fig_campbell, fig_load_sharing, fig_bearing_forces,
                                              fig_sensitivity)]
    figs = [f for f in figs if f is not None]
    s = res.summary
    m = res.manifest
    counts = m.get("counts", {})
    cols = [c for c in s.columns if not any(c.endswith(x) for x in ("L", "R")) or c in factor_names(res)]
    preview = s[cols].head(40)
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>herringbone report: {html.escape(m.get('study', ''))}</title>",
        "<style>body{font-family:sans-serif;margin:2em;max-width:1200px}img{max-width:100%;margin:1em 0}"
        "table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px}</style>",
        "</head><body>",
        f"<h1>{html.escape(m.get('study', ''))}</h1>",
        f"<p>{m.get('n_variants')} variants ({counts.get('ok', 0)} ok, {counts.get('diverged', 0)} diverged, "
        f"{counts.get('failed', 0)} failed); design {html.escape(str(m.get('design')))}, seed {m.get('seed')}; "
        f"{'complete' if m.get('complete') else 'incomplete'}; "
        f"compute {m.get('timings', {}).get('compute_s', 0):.1f} s."
        "</p>",
    ]
    for f in figs:
        parts.append(f"<h2>{html.escape(f.stem.replace('_', ' '))}</h2><img src='{f.name}' alt='{f.stem}'>")
    if notes:
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in dict.fromkeys(notes))
                     + "</ul>")
    if m.get("notes"):
        parts.append("<h2>Run notes</h2><ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in m["notes"]) + "</ul>")
    if m.get("convergence"):
        parts.append("<h2>Convergence check</h2><pre>" + html.escape(json.dumps(m["convergence"], indent=1)) + "</pre>")
    parts.extend(extra_html)
    parts.append("<h2>Summary (first rows, per-kind columns)</h2>")
    parts.append(preview.to_html(index=False, float_format=lambda v: f"{v:.5g}"))
    parts.append("</body></html>")
    page = out / "index.html"
    page.write_text("\n".join(parts), encoding="utf-8")
    return page


