"""Regenerate every figure and number of docs/validation.md from the committed studies.

    python docs/make_figures.py [--results results/validation] [--out docs/figures] [--reuse]

Runs the studies in studies/ (paper2016_tw_vs_sw, helix_cases, hysteresis_sweep, pair_backlash_sweep,
convergence) through the same runner as `herringbone run`, then draws the figures from their results
directories and writes docs/figures/numbers.md (the table of the paper's numbers beside ours) and
numbers.json. ``--reuse`` keeps complete results directories instead of re-running them.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from herringbone import results as results_mod  # noqa: E402
from herringbone.model.assembly import assemble  # noqa: E402
from herringbone.model.modes import campbell, modal_analysis, mode_groups  # noqa: E402
from herringbone.parameters.loading import load_gearset  # noqa: E402
from herringbone.study.runner import run_study  # noqa: E402
from herringbone.study.schema import load_study  # noqa: E402

STUDIES = ("paper2016_tw_vs_sw", "helix_cases", "hysteresis_sweep", "hysteresis_continuation", "pair_backlash_sweep",
           "convergence")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "axes.grid": True, "grid.alpha": 0.3})
    return plt


def run_all(results_root: Path, reuse: bool) -> dict:
    out = {}
    for name in STUDIES:
        path = ROOT / "studies" / f"{name}.yaml"
        study = load_study(path)
        d = results_root / name
        if reuse and (d / "manifest.json").exists() and results_mod.open(d).complete:
            print(f"{name}: reusing {d}", file=sys.stderr)
        else:
            print(f"{name}: running {study.name} ...", file=sys.stderr)
            code = run_study(study, d, restart=True, study_text=path.read_text())
            if code != 0:
                raise SystemExit(f"{name} did not finish (exit {code})")
        out[name] = results_mod.open(d)
    return out


# ------------------------------------------------------------------------------------------ figures
def fig_stiffness(out: Path, numbers: dict) -> None:
    import dataclasses

    from herringbone.sinks.figures import sinusoid_twin, stiffness_figure

    model = assemble(load_gearset("paper2016"))
    t = np.linspace(0.0, 4 * model.T_m, 1601)
    tw = model.stiffness(t)
    sw = dataclasses.replace(model, waveforms=sinusoid_twin(model)).stiffness(t)
    stiffness_figure(model, t, tw, sw, out / "fig05_07_stiffness.png")
    numbers["tw_peak_sp_gn_m"] = float(tw[:, 0].max() / 1e9)
    numbers["tw_peak_rp_gn_m"] = float(tw[:, model.kind_index.tolist().index(1)].max() / 1e9)
    numbers["mesh_period_ms_6000"] = model.T_m * 1e3
    geo = model.geometry
    numbers["beta0_paper_deg_sp"] = geo.meshes["sp"].beta0_paper_deg
    numbers["beta0_paper_deg_rp"] = geo.meshes["rp"].beta0_paper_deg
    numbers["beta0_deg_sp"] = geo.meshes["sp"].beta0_deg
    numbers["beta0_deg_rp"] = geo.meshes["rp"].beta0_deg


def _kind_cols(mesh_names, kind):
    return [j for j, n in enumerate(mesh_names) if n.startswith(kind)]


def fig_paper(res, out: Path, numbers: dict) -> None:
    plt = _plt()
    s = res.summary
    meshes = res.mesh_names()
    # Fig. 8: Kv time histories at 6000 r/min, TW against SW (planet 1, L half)
    rows = {wf: int(s[(s.speed_rpm == 6000.0) & (s.waveform == wf)]["variant"].iloc[0])
            for wf in ("trapezoid", "sinusoid")}
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for ax, kind in zip(axes, ("sp", "rp")):
        j = meshes.index(f"{kind}1L")
        for wf, style in (("trapezoid", "k-"), ("sinusoid", "C3-")):
            ts = res.time_series(rows[wf])
            t = (ts["t_s"] - ts["t_s"][0]) * 1e3
            n = int(np.searchsorted(t, 4 * numbers["mesh_period_ms_6000"]))
            ax.plot(t[:n], ts["kv"][:n, j], style, label=f"{'TW' if wf == 'trapezoid' else 'SW'} {kind}1L")
        ax.set_ylabel("Kv")
        ax.legend(fontsize=8)
    axes[1].set_xlabel("time in the record window (ms)")
    fig.suptitle("Fig. 8: dynamic factor at 6000 r/min, trapezoid (TW) against sinusoidal (SW) stiffness")
    fig.tight_layout()
    fig.savefig(out / "fig08_kv_time.png", dpi=120)
    plt.close(fig)
    for wf in ("trapezoid", "sinusoid"):
        r = s[s.variant == rows[wf]].iloc[0]
        tag = "tw" if wf == "trapezoid" else "sw"
        numbers[f"kv_max_sp_6000_{tag}"] = float(r["kv_max_sp"])
        numbers[f"kv_max_rp_6000_{tag}"] = float(r["kv_max_rp"])
        numbers[f"regime_6000_{tag}"] = str(r["regime"])
    # Fig. 9: peak and mean-of-peaks dynamic factor against speed
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, kind in zip(axes, ("sp", "rp")):
        for wf, style in (("trapezoid", "k"), ("sinusoid", "C3")):
            sub = s[(s.waveform == wf) & (s.status == "ok")].sort_values("speed_rpm")
            ax.plot(sub.speed_rpm, sub[f"kv_max_{kind}"], style + "-", label=f"{wf}: peak Kv")
            ax.plot(sub.speed_rpm, sub[f"kv_peak_mean_{kind}"], style + "--", lw=0.9,
                    label=f"{wf}: mean over meshes of the peak")
        ax.axvline(11600, color="0.5", ls=":", lw=1)
        ax.set_title(f"{kind.upper()} meshes")
        ax.set_xlabel("input speed (r/min)")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("dynamic factor")
    fig.suptitle("Fig. 9: dynamic factor against speed (dotted: the paper's resonance, 11 600 r/min)")
    fig.tight_layout()
    fig.savefig(out / "fig09_kv_speed.png", dpi=120)
    plt.close(fig)
    for wf in ("trapezoid", "sinusoid"):
        tag = "tw" if wf == "trapezoid" else "sw"
        sub = s[(s.waveform == wf) & (s.status == "ok")]
        numbers[f"mean_dynamic_factor_{tag}"] = float(
            0.5 * (sub["kv_peak_mean_sp"].mean() + sub["kv_peak_mean_rp"].mean()))
        both = sub[["kv_max_sp", "kv_max_rp"]].max(axis=1)
        numbers[f"resonance_rpm_{tag}"] = float(sub.loc[both.idxmax(), "speed_rpm"])
        numbers[f"kv_max_sp_range_{tag}"] = float(sub["kv_max_sp"].max())
        numbers[f"kv_max_rp_range_{tag}"] = float(sub["kv_max_rp"].max())
        below = sub[sub.speed_rpm < 10000]
        numbers[f"rp_more_perturbed_below_10000_{tag}"] = bool(
            (below["kv_max_rp"] > below["kv_max_sp"]).mean() > 0.5)
    # Fig. 10: spectrum of the relative deflection at 6000 r/min (harmonics l f_m, q = 1)
    H = res.arrays["harmonics_um"]
    pos = {int(v): k for k, v in enumerate(res.arrays["variant"])}
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    L = H.shape[2]
    for ax, kind in zip(axes, ("sp", "rp")):
        j = meshes.index(f"{kind}1L")
        for off, (wf, color) in zip((-0.2, 0.2), (("trapezoid", "k"), ("sinusoid", "C3"))):
            amp = H[pos[rows[wf]], j, :, 0]
            ax.bar(np.arange(1, L + 1) + off, amp, 0.38, color=color, label=wf)
            numbers[f"deflection_harmonic1_um_{kind}_{'tw' if wf == 'trapezoid' else 'sw'}"] = float(amp[0])
        ax.set_xlabel("harmonic of the mesh frequency")
        ax.set_title(f"{kind}1L at 6000 r/min")
        ax.legend(fontsize=8)
    axes[0].set_ylabel("deflection amplitude (um)")
    fig.suptitle("Fig. 10: spectrum of the relative mesh deflection")
    fig.tight_layout()
    fig.savefig(out / "fig10_spectrum.png", dpi=120)
    plt.close(fig)
    # Fig. 4: phase plane and Poincare section at 6000 r/min (TW)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    P_d, P_r = res.arrays["poincare_defl_um"], res.arrays["poincare_rate_mm_s"]
    for ax, kind in zip(axes, ("sp", "rp")):
        j = meshes.index(f"{kind}1L")
        ts = res.time_series(rows["trapezoid"])
        d = ts["delta_um"][:, j]
        rate = np.gradient(d, ts["t_s"]) * 1e-3      # um/s -> mm/s
        ax.plot(d, rate, "k-", lw=0.6, label="phase portrait (record window)")
        ax.plot(P_d[pos[rows["trapezoid"]], :, j], P_r[pos[rows["trapezoid"]], :, j], "o", color="C3", ms=5,
                label="Poincare section (t = n T_m)")
        ax.set_xlabel("deflection (um)")
        ax.set_ylabel("deflection rate (mm/s)")
        ax.set_title(f"{kind}1L, TW, 6000 r/min")
        ax.legend(fontsize=7)
    fig.suptitle("Fig. 4: phase plane and Poincare section")
    fig.tight_layout()
    fig.savefig(out / "fig04_phase.png", dpi=120)
    plt.close(fig)
    fig_campbell(res, out, numbers)


def fig_campbell(res, out: Path, numbers: dict) -> None:
    plt = _plt()
    model = assemble(load_gearset("paper2016"))
    modes = modal_analysis(model)
    camp = campbell(model, modes, harmonics=3)
    s = res.summary[(res.summary.waveform == "trapezoid") & (res.summary.status == "ok")].sort_values("speed_rpm")
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.plot(s.speed_rpm, s.kv_max_sp, "C0-o", ms=3, label="peak Kv S-P (TW)")
    ax.plot(s.speed_rpm, s.kv_max_rp, "C1-o", ms=3, label="peak Kv R-P (TW)")
    lo, hi = s.speed_rpm.min(), s.speed_rpm.max()
    shown = []
    for c in camp:
        if lo <= c.speed_rpm <= hi:
            ax.axvline(c.speed_rpm, color="C3" if c.excited else "0.6", ls="-" if c.excited else ":", lw=1)
            ax.text(c.speed_rpm, ax.get_ylim()[1], f"{c.kind[0]}{c.family[0]} l={c.harmonic}",
                    rotation=90, va="top", ha="right", fontsize=7)
            shown.append(c.to_dict())
    ax.set_xlabel("input speed (r/min)")
    ax.set_ylabel("peak Kv")
    ax.set_title("Campbell resonances over the measured response (red: excited by the phasing, grey: not)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "campbell.png", dpi=120)
    plt.close(fig)
    numbers["modes"] = [g[0].to_dict() for g in mode_groups(modes)]
    numbers["campbell_in_range"] = shown


def fig_helix(res, out: Path, numbers: dict) -> None:
    plt = _plt()
    s = res.summary[res.summary.status == "ok"]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    speeds = [4000.0, 6000.0, 8000.0, 10000.0]
    for ax, kind in zip(axes, ("sp", "rp")):
        for sp in speeds:
            sub = s[np.isclose(s.speed_rpm, sp)].sort_values("helix_angle_deg")
            ax.plot(sub.helix_angle_deg, sub[f"kv_max_{kind}"], "-o", ms=3, label=f"{sp:g} r/min")
        for k2, ls in (("sp", "--"), ("rp", ":")):
            b0 = float(s[f"beta0_deg_{k2}"].median())
            ax.axvline(b0, color="k", ls=ls, lw=1)
            ax.text(b0, ax.get_ylim()[0], f" beta0_{k2} = {b0:.2f}", rotation=90, va="bottom", fontsize=7)
        ax.set_xlabel("helix angle (deg)")
        ax.set_title(f"peak Kv {kind.upper()}: case 1 left of beta0, case 3 right")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("peak Kv")
    fig.tight_layout()
    fig.savefig(out / "helix_cases.png", dpi=120)
    plt.close(fig)
    at = s[s.helix_angle_level.isin(["beta0_sp", "beta0_rp"])]
    numbers["case2_rows"] = int(len(at))
    numbers["case2_sp_exact"] = bool((at[at.helix_angle_level == "beta0_sp"]["case_sp"] == 2).all())
    numbers["case2_rp_exact"] = bool((at[at.helix_angle_level == "beta0_rp"]["case_rp"] == 2).all())


def _sweep_plot(res, ax, kind_cols, x_of, y_of, label_y):
    s = res.summary[res.summary.status == "ok"]
    for d, style in (("up", "C0-^"), ("down", "C3-v")):
        sub = s[s.sweep_direction == d].sort_values("speed_rpm")
        ax.plot(x_of(sub), y_of(sub), style, ms=3.5, lw=1, label=f"sweep {d}")
    ax.set_ylabel(label_y)
    ax.legend(fontsize=8)


def _jumps(res, col: str) -> dict:
    s = res.summary[res.summary.status == "ok"]
    out = {}
    for d in ("up", "down"):
        sub = s[s.sweep_direction == d].sort_values("speed_rpm", ascending=(d == "up"))
        y = sub[col].to_numpy()
        k = int(np.argmax(np.abs(np.diff(y))))
        out[d] = {"from_rpm": float(sub.speed_rpm.iloc[k]), "to_rpm": float(sub.speed_rpm.iloc[k + 1]),
                  "from": float(y[k]), "to": float(y[k + 1])}
    return out


def fig_hysteresis(res, out: Path, numbers: dict) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, kind in zip(axes, ("sp", "rp")):
        _sweep_plot(res, ax, None, lambda d: d.speed_rpm, lambda d, kind=kind: d[f"kv_max_{kind}"],
                    f"peak Kv {kind.upper()}")
        ax.set_xlabel("input speed (r/min)")
    fig.suptitle("paper2016 at 400 N m: speed swept up and down with the state continued (hysteresis)")
    fig.tight_layout()
    fig.savefig(out / "hysteresis.png", dpi=120)
    plt.close(fig)
    numbers["paper_jumps"] = _jumps(res, "kv_max_rp")


def fig_continuation(res, sweep, out: Path, numbers: dict) -> None:
    """Branches of periodic orbits by continuation, with the switch to the period-doubled branch, over
    the brute-force sweeps of the same set (the base set and speed range of the continuation study)."""
    import pandas as pd

    from herringbone.orbits.continuation import ContinuationOptions, continue_branches, switch_period_doubling
    from herringbone.orbits.shooting import ShootingBatch
    from herringbone.parameters.loading import gearset_from_mapping
    from herringbone.parameters.run_settings import RunSettings
    from herringbone.sinks.figures import bifurcation_diagram

    study = load_study(ROOT / "studies" / "hysteresis_continuation.yaml")
    levels = [f for f in study.factors if f.name == "speed_rpm"][0].levels
    lo, hi = float(min(levels)), float(max(levels))
    gs = gearset_from_mapping(study.base).replace(speed_rpm=lo)
    batch = ShootingBatch([gs])
    r1 = continue_branches(batch, ContinuationOptions(step_rpm=study.solver.continuation_step_rpm,
                                                      speed_min_rpm=lo - 100.0, speed_max_rpm=hi, max_points=150))
    tables = [r1.table()]
    labels = ["period 1"]
    specials = [(p.bifurcation, p.speed_rpm, 1) for p in r1.specials]
    pds = [p for p in r1.specials if p.bifurcation == "period_doubling"]
    if pds:
        top = max(pds, key=lambda p: p.speed_rpm)
        sw = switch_period_doubling(batch, top, member=0)
        if sw is not None:
            u2, s2 = sw
            b2 = ShootingBatch([gs.replace(speed_rpm=s2)], RunSettings(steps_per_period=int(batch.S[0])))
            r2 = continue_branches(b2, ContinuationOptions(period=2, step_rpm=60.0, direction=-1,
                                                           speed_min_rpm=lo, speed_max_rpm=hi, max_points=60),
                                   u0=u2[None])
            tables.append(r2.table())
            labels.append("period 2 (switched at the period doubling)")
            specials += [(p.bifurcation, p.speed_rpm, 2) for p in r2.specials]
    s = sweep.summary[sweep.summary.status == "ok"]
    brute = {f"brute-force sweep {d}": (s[s.sweep_direction == d].speed_rpm.to_numpy(),
                                        s[s.sweep_direction == d].kv_max_rp.to_numpy()) for d in ("up", "down")}
    bifurcation_diagram(tables, out / "continuation.png", y="kv_max_rp", labels=labels, brute=brute,
                        title="paper2016, 400 N m: continuation (stable solid, unstable dashed) and sweeps")
    unique = {(t, round(float(v), 1), q) for t, v, q in specials}     # a point found from both sides once
    numbers["special_points"] = [{"type": t, "speed_rpm": v, "period": q} for t, v, q in
                                 sorted(unique, key=lambda x: x[1])]
    study_specials = Path(res.path) / "special_points.parquet"
    if study_specials.exists():
        numbers["study_special_points"] = pd.read_parquet(study_specials)[["type", "speed_rpm"]].to_dict("records")


def fig_pair(res, out: Path, numbers: dict) -> None:
    plt = _plt()
    model = assemble(load_gearset("pair_spur"))
    f_n = modal_analysis(model)[0].frequency_hz
    per_rpm = model.omega_m / (2 * math.pi) / model.gearset.speed_rpm
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))

    def omega(d):
        return d.speed_rpm * per_rpm / f_n

    def alt_rms(d):
        return np.sqrt(np.maximum(d.kv_rms ** 2 - d.kv_mean ** 2, 0.0))

    _sweep_plot(res, axes[0], None, omega, alt_rms, "rms of the alternating Kv")
    _sweep_plot(res, axes[1], None, omega, lambda d: d.sep_frac, "time fraction with teeth apart")
    for ax in axes:
        ax.set_xlabel("Omega = f_m / f_n")
    fig.suptitle("Single-mesh backlash oscillator (spur pair, SW stiffness): softening jump and hysteresis")
    fig.tight_layout()
    fig.savefig(out / "pair_backlash.png", dpi=120)
    plt.close(fig)
    numbers["pair_f_n_hz"] = f_n
    j = _jumps(res, "kv_max")
    for d in j.values():
        d["from_omega"] = d["from_rpm"] * per_rpm / f_n
        d["to_omega"] = d["to_rpm"] * per_rpm / f_n
    numbers["pair_jumps"] = j


def fig_convergence(res, out: Path, numbers: dict) -> None:
    plt = _plt()
    s = res.summary[res.summary.status == "ok"]
    ref_steps = s.steps_per_period.max()
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    worst = {}
    for (sp, wf), sub in s.groupby(["speed_rpm", "waveform"]):
        sub = sub.sort_values("steps_per_period")
        ref = float(sub[sub.steps_per_period == ref_steps]["kv_max_rp"].iloc[0])
        x = sub.steps_per_period[sub.steps_per_period < ref_steps]
        y = np.abs(sub.kv_max_rp[sub.steps_per_period < ref_steps] / ref - 1.0)
        ax.loglog(x, np.maximum(y, 1e-12), "-o", ms=3, label=f"{sp:g} r/min {wf}")
        for st, v in zip(x, y):
            worst[int(st)] = max(worst.get(int(st), 0.0), float(v))
    ax.set_xlabel("RK4 steps per mesh period")
    ax.set_ylabel(f"|peak Kv R-P / peak Kv at {ref_steps} steps - 1|")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("Convergence of peak Kv with the step")
    fig.tight_layout()
    fig.savefig(out / "convergence.png", dpi=120)
    plt.close(fig)
    numbers["convergence_worst_rel"] = worst


def scipy_agreement(numbers: dict) -> None:
    """Peak Kv of the Taichi ensemble at its default steps against scipy DOP853 at rtol 1e-10."""
    from herringbone.integrate.ensemble import run_batch
    from herringbone.integrate.reference import simulate_reference
    from herringbone.parameters.run_settings import RunSettings

    rows = []
    for wf in ("trapezoid", "sinusoid"):
        gs = load_gearset("paper2016", {"waveform": wf})
        st = RunSettings(transient_periods=200, record_periods=12)
        ens = run_batch([gs], st).rows()[0]
        ref = simulate_reference(gs, st, method="dop853", rtol=1e-10, atol=1e-12).row
        for kind in ("sp", "rp"):
            rows.append({"waveform": wf, "kind": kind, "taichi": ens[f"kv_max_{kind}"], "dop853": ref[f"kv_max_{kind}"],
                         "rel": abs(ens[f"kv_max_{kind}"] / ref[f"kv_max_{kind}"] - 1.0),
                         "steps_per_period": ens["steps_per_period"]})
    numbers["scipy_agreement"] = rows


def write_numbers(numbers: dict, out: Path) -> None:
    (out / "numbers.json").write_text(json.dumps(numbers, indent=1, default=str) + "\n")
    n = numbers
    lines = [
        "| quantity | paper | herringbone | remark |",
        "|---|---|---|---|",
        (f"| TW stiffness peak S-P / R-P (GN/m) | 0.41 / 0.49 | {n['tw_peak_sp_gn_m']:.3f} / "
         f"{n['tw_peak_rp_gn_m']:.3f} "
         "| 2 k_m / eps_alpha on S-P; the paper rounds R-P down |"),
        (f"| beta0 by the paper's formula (P17), S-P (deg) | 48.5 | {n['beta0_paper_deg_sp']:.2f} "
         "| with m_n = 4.70 mm (assumed, Table 1 missing) |"),
        (f"| beta0 self-consistent S-P / R-P (deg) | - | {n['beta0_deg_sp']:.2f} / {n['beta0_deg_rp']:.2f} "
         "| root of B tan(beta_b) = g, both sides at the same beta |"),
        (f"| mesh period at 6000 r/min (ms) | 2.7 (S-P), 1.6 (R-P) | {n['mesh_period_ms_6000']:.3f} (both) "
         "| fixed ring: both meshes share one mesh frequency |"),
        (f"| peak Kv at 6000 r/min, TW | 1.93 / 1.87 | {n['kv_max_sp_6000_tw']:.2f} (S-P) / "
         f"{n['kv_max_rp_6000_tw']:.2f} (R-P) | {n['regime_6000_tw']} |"),
        (f"| peak Kv at 6000 r/min, SW | 1.26 / 1.23 | {n['kv_max_sp_6000_sw']:.2f} (S-P) / "
         f"{n['kv_max_rp_6000_sw']:.2f} (R-P) | {n['regime_6000_sw']} |"),
        (f"| mean dynamic factor TW / SW | 1.51 / 1.28 | {n['mean_dynamic_factor_tw']:.2f} / "
         f"{n['mean_dynamic_factor_sw']:.2f} "
         "| kv_peak_mean averaged over 2000-16 000 r/min and both kinds (undefined in the paper) |"),
        (f"| global resonance (r/min) | ~11 600 | {n['resonance_rpm_tw']:.0f} (TW), "
         f"{n['resonance_rpm_sw']:.0f} (SW) "
         "| speed of the largest peak Kv on the 250 r/min grid |"),
        (f"| largest peak Kv over the range S-P / R-P, TW | - | {n['kv_max_sp_range_tw']:.2f} / "
         f"{n['kv_max_rp_range_tw']:.2f} | |"),
        (f"| R-P more perturbed than S-P below 10 000 r/min | yes "
         f"| {'yes' if n['rp_more_perturbed_below_10000_tw'] else 'no'} (TW), "
         f"{'yes' if n['rp_more_perturbed_below_10000_sw'] else 'no'} (SW) | |"),
        (f"| deflection amplitude at f_m, 6000 r/min, S-P / R-P (um) | 133.8 / 128.0 / 126.4 (TW) "
         f"| {n['deflection_harmonic1_um_sp_tw']:.2f} / {n['deflection_harmonic1_um_rp_tw']:.2f} "
         "| the paper's values need ~40 kN per half-mesh |"),
    ]
    lines += ["", "| mode group | frequency (Hz) | kind | family | multiplicity | damping ratio |",
              "|---|---|---|---|---|---|"]
    for i, m in enumerate(n["modes"]):
        lines.append(f"| {i + 1} | {m['frequency_hz']:.1f} | {m['kind']} | {m['family']} | {m['multiplicity']} | "
                     f"{m['damping_ratio']:.4f} |")
    lines += ["", "| brute-force jump | from (r/min) | to (r/min) | peak Kv R-P before | after |",
              "|---|---|---|---|---|"]
    for d, j in n["paper_jumps"].items():
        lines.append(f"| sweep {d} | {j['from_rpm']:.0f} | {j['to_rpm']:.0f} | {j['from']:.2f} | {j['to']:.2f} |")
    lines += ["", "| special point (continuation) | branch period | speed (r/min) |", "|---|---|---|"]
    for p in n.get("special_points", []):
        lines.append(f"| {p['type']} | {p['period']} | {p['speed_rpm']:.1f} |")
    lines += ["", "| scipy agreement | kind | peak Kv (ensemble, default steps) | peak Kv (DOP853, rtol 1e-10) "
              "| relative difference |",
              "|---|---|---|---|---|"]
    for r in n["scipy_agreement"]:
        lines.append(f"| {r['waveform']} | {r['kind']} | {r['taichi']:.7f} | {r['dop853']:.7f} | {r['rel']:.1e} |")
    (out / "numbers.md").write_text("\n".join(lines) + "\n")
    page = ROOT / "docs" / "validation.md"
    if page.exists() and out.resolve() == (ROOT / "docs" / "figures").resolve():
        text = page.read_text()
        a, b = "<!-- numbers:begin -->", "<!-- numbers:end -->"
        if a in text and b in text:
            head, rest = text.split(a, 1)
            _, tail = rest.split(b, 1)
            page.write_text(head + a + "\n" + "\n".join(lines) + "\n" + b + tail)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default=str(ROOT / "results" / "validation"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    ap.add_argument("--reuse", action="store_true", help="reuse complete results directories")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res = run_all(Path(args.results), args.reuse)
    numbers: dict = {}
    fig_stiffness(out, numbers)
    fig_paper(res["paper2016_tw_vs_sw"], out, numbers)
    fig_helix(res["helix_cases"], out, numbers)
    fig_hysteresis(res["hysteresis_sweep"], out, numbers)
    fig_continuation(res["hysteresis_continuation"], res["hysteresis_sweep"], out, numbers)
    fig_pair(res["pair_backlash_sweep"], out, numbers)
    fig_convergence(res["convergence"], out, numbers)
    scipy_agreement(numbers)
    write_numbers(numbers, out)
    print(f"figures and numbers in {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
