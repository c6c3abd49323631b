"""Command line: ``herringbone inspect | stiffness | modes`` (and the study commands).

Bad input prints one line naming the source, the key path and the problem, and exits with status 2.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import importlib
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from herringbone.errors import InputError, RunFailure
from herringbone.integrate.reference import resolve_for
from herringbone.model.assembly import assemble
from herringbone.model.derived import derived_quantities
from herringbone.model.modes import campbell, modal_analysis, mode_groups
from herringbone.model.translational import static_load_sharing
from herringbone.parameters.loading import load_gearset, parse_override
from herringbone.parameters.run_settings import RunSettings
from herringbone.sinks.figures import sinusoid_twin, stiffness_figure

EXIT_INPUT = 2
EXIT_RUN_FAILED = 1              # a run stopped by something other than its input (finished chunks kept)


def _gearset(args):
    overrides = dict(parse_override(s) for s in (args.set or []))
    speed = getattr(args, "speed_rpm", None)
    if speed is not None:
        overrides["speed_rpm"] = speed
    return load_gearset(args.gearset, overrides)


def _print_table(rows: list[tuple], headers: tuple[str, ...]) -> None:
    cells = [[str(h) for h in headers]] + [[_fmt(v) for v in r] for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(headers))]
    for n, c in enumerate(cells):
        print("  ".join(s.rjust(w) if n and _numeric(s) else s.ljust(w) for s, w in zip(c, widths)).rstrip())
        if n == 0:
            print("  ".join("-" * w for w in widths))


def _numeric(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if v == 0.0 or (1e-3 <= abs(v) < 1e6):
            return f"{v:.6g}"
        return f"{v:.4e}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


# ------------------------------------------------------------------------------------------ inspect
def cmd_inspect(args) -> int:
    gs = _gearset(args)
    d = derived_quantities(gs)
    if gs.is_translational:
        d.update(_translational_quantities(gs))
    if args.json:
        out = dict(d)
        # The full resolved parameter set: every gear-set name and the run settings of docs/model.md section 7, the
        # latter with their defaults resolved for this set at its speed (transient, steps per period).
        run = resolve_for(assemble(gs), RunSettings())
        out["parameters"] = {**gs.to_dict(), "initial_state": run.initial_state,
                             "transient_periods": run.transient_periods, "record_periods": run.record_periods,
                             "steps_per_period": run.steps_per_period, "period_tol": run.period_tol}
        print(json.dumps(_jsonable(out), indent=2))
        return 0
    print(f"gear set: {args.gearset} ({gs.topology}, {'double' if gs.halves == 2 else 'single'}-helical"
          f"{', spur' if gs.helix_angle_deg == 0 else ''})")
    print()
    print("parameters")
    _print_table([(k, v) for k, v in gs.to_dict().items() if v is not None], ("name", "value"))
    print()
    print("derived")
    skip = {"mesh_delays", "equivalent_mass_kg", "dof_note"}
    _print_table([(k, v) for k, v in d.items() if k not in skip], ("name", "value"))
    print()
    print("mesh delays (mesh periods)")
    _print_table(list(d["mesh_delays"].items()), ("mesh", "delay"))
    print()
    print("equivalent translational masses (I / r_b^2)")
    _print_table(list(d["equivalent_mass_kg"].items()), ("coordinate", "mass_kg"))
    print()
    print(d["dof_note"])
    return 0


def _translational_quantities(gs) -> dict:
    """What ``inspect`` adds for ``model: translational`` (docs/model.md, "Translational model")."""

    model = assemble(gs)
    rigid = ", ".join(model.rigid_mode_names)
    note = (f"{model.n_coords} coordinates (translational model) less {model.n_rigid} rigid-body "
            f"mode(s) ({rigid}): {model.n_dof} vibratory DOF")
    if not gs.is_planetary:
        return {"model": "translational", "rigid_modes": list(model.rigid_mode_names), "dof_note": note}
    lp = model.lumped
    kg = static_load_sharing(model)
    return {
        "model": "translational",
        "lumped_base_radius_mm_sun": lp.r_bs * 1e3, "lumped_base_radius_mm_planet": lp.r_bp * 1e3,
        "lumped_base_radius_mm_ring": lp.r_br * 1e3, "lumped_carrier_radius_mm": lp.r_c * 1e3,
        "operating_pressure_angle_deg": math.degrees(lp.alpha),
        "rigid_modes": list(model.rigid_mode_names),
        "k_gamma_sp": kg["sp"], "k_gamma_rp": kg["rp"], "dof_note": note,
    }


# ---------------------------------------------------------------------------------------- stiffness
def cmd_stiffness(args) -> int:
    gs = _gearset(args)
    model = assemble(gs)
    periods = args.periods
    t = np.linspace(0.0, periods * model.T_m, periods * args.samples + 1)
    tw = model.stiffness(t) if gs.waveform == "trapezoid" else \
        dataclasses.replace(model, waveforms=tuple(
            __import__("herringbone.model.stiffness", fromlist=["make_waveform"]).make_waveform(
                "trapezoid", model.geometry.meshes[k].eps_alpha, model.geometry.meshes[k].eps_beta, None,
                "aligned") for k in model.kinds)).stiffness(t)
    sw = dataclasses.replace(model, waveforms=sinusoid_twin(model)).stiffness(t)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / "stiffness.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s", "t_mesh_periods"] + [f"tw_{n}_gn_m" for n in model.mesh_names]
                   + [f"sw_{n}_gn_m" for n in model.mesh_names])
        for i in range(t.size):
            w.writerow([f"{t[i]:.9e}", f"{t[i] / model.T_m:.6f}"] + [f"{v / 1e9:.6f}" for v in tw[i]]
                       + [f"{v / 1e9:.6f}" for v in sw[i]])
    png = out / "stiffness.png"
    stiffness_figure(model, t, tw, sw, png)
    if args.json:
        print(json.dumps({"csv": str(csv_path), "png": str(png), "mesh_period_s": model.T_m,
                          "meshes": list(model.mesh_names)}))
    else:
        print(f"wrote {csv_path} ({t.size} rows, {len(model.mesh_names)} meshes, TW and SW) and {png}")
        print(f"mesh period {model.T_m * 1e3:.4f} ms at {gs.speed_rpm:g} r/min")
    return 0


# -------------------------------------------------------------------------------------------- modes
def cmd_modes(args) -> int:
    gs = _gearset(args)
    model = assemble(gs)
    modes = modal_analysis(model)
    camp = campbell(model, modes, harmonics=args.harmonics)
    groups = mode_groups(modes)
    translational = getattr(model, "model_kind", "rotational") == "translational"
    if args.json:
        out = {"dof": model.n_dof, "modes": [g[0].to_dict() for g in groups],
               "campbell": [c.to_dict() for c in camp]}
        if translational:
            out = {"model": "translational", "n_coords": model.n_coords,
                   "rigid_modes": list(model.rigid_mode_names), **out}
        print(json.dumps(_jsonable(out), indent=2))
        return 0
    if translational:
        print(f"{model.n_dof} vibratory DOF ({model.n_coords} coordinates of the translational model less "
              f"the rigid-body mode(s): {', '.join(model.rigid_mode_names)})")
    else:
        print(f"{model.n_dof} vibratory DOF ({model.n_coords} coordinates less the rigid-body rotation)")
    print()
    _print_table([(m[0].frequency_hz, m[0].kind, m[0].family, m[0].multiplicity, m[0].damping_ratio)
                  for m in groups], ("frequency_hz", "kind", "family", "multiplicity", "damping_ratio"))
    print()
    print("Campbell: input speed (r/min) at which mesh harmonic l meets each natural frequency; "
          "'excited' says whether planet phasing lets harmonic l drive that mode")
    _print_table([(c.frequency_hz, c.kind, c.family, c.harmonic, c.speed_rpm, c.excited) for c in camp],
                 ("frequency_hz", "kind", "family", "harmonic", "speed_rpm", "excited"))
    return 0


# ---------------------------------------------------------------------------------------- the parser
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="herringbone", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    def gearset_args(sp):
        sp.add_argument("gearset", metavar="GEARSET", help="a preset name (e.g. paper2016) or a YAML file")
        sp.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="override a parameter (docs/model.md section 7 names); repeatable")
        sp.add_argument("--json", action="store_true", help="machine-readable output")

    sp = sub.add_parser("inspect", help="derived geometry, cases, phases, stiffness, DOF")
    gearset_args(sp)
    sp.set_defaults(func=cmd_inspect)

    sp = sub.add_parser("stiffness", help="TW and SW mesh stiffness as CSV and PNG (the paper's Figs. 5-7)")
    gearset_args(sp)
    sp.add_argument("--speed-rpm", type=float, default=None, help="input (sun) speed, r/min")
    sp.add_argument("--out", default="stiffness-out", help="output directory")
    sp.add_argument("--periods", type=int, default=4, help="mesh periods to write")
    sp.add_argument("--samples", type=int, default=400, help="samples per mesh period")
    sp.set_defaults(func=cmd_stiffness)

    sp = sub.add_parser("modes", help="natural frequencies, mode labels and the Campbell table")
    gearset_args(sp)
    sp.add_argument("--harmonics", type=int, default=4, help="mesh harmonics in the Campbell table")
    sp.set_defaults(func=cmd_modes)

    _add_optional_commands(sub)
    return p


# Command groups that live beside the modules they drive: studies, recordings, the browser viewer.
_COMMAND_MODULES = ("herringbone.study.cli", "herringbone.sinks.rerun_cli", "herringbone.viewer.cli")


def _add_optional_commands(sub) -> None:
    for name in _COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and name.startswith(exc.name):
                continue        # that part is not installed in this checkout
            raise
        mod.add_commands(sub)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"herringbone: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except RunFailure as exc:
        print(f"herringbone: error: {exc}", file=sys.stderr)
        return EXIT_RUN_FAILED
    except KeyboardInterrupt:
        print("herringbone: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # Output piped into a reader that stopped early (head, less): not an error of ours.

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
