"""The study file, schema 1: loading, validation with file:line key-path messages, resolved defaults.

A study names a base gear set (preset, file or inline mapping), overrides (``set``), factors, a design,
solver settings, an optional speed sweep, outputs and recording. Everything is checked here, before
anything is computed or written; :class:`Study` is the validated, immutable result.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from herringbone.errors import InputError, brief, nearest
from herringbone.integrate.metrics import PER_KIND_METRICS
from herringbone.parameters.gearset import PARAMETER_NAMES, PIN_ERROR_NAMES
from herringbone.parameters.loading import gearset_from_mapping, gearset_mapping
from herringbone.parameters.run_settings import (
    RunSettings,
    check_methods,
    coerce_setting,
    setting_names,
)
from herringbone.parameters.yamlio import load_yaml_file
from herringbone.results.store import translational_columns
from herringbone.sinks.common import parse_rerun_mode
from herringbone.study.factors import (
    Ctx,
    Factor,
    check_levels,
    parse_factor,
    type_name,
)
from herringbone.study.optimize_spec import parse_optimize

SCHEMA_VERSION = 1
TOP_KEYS = ("schema", "name", "description", "gearset", "base_parameters", "set", "factors", "design", "solver",
            "sweep", "outputs", "record", "confirm_large", "optimize")
SOLVER_KEYS = setting_names(section="solver")
OUTPUT_KEYS = ("poincare_points", *setting_names(section="outputs"), "time_series")
TIME_SERIES_KEYS = ("rows", "decimate", "periods")
RECORD_KEYS = ("rerun",)
DESIGNS = ("full_factorial", "zip", "lhs", "sobol", "sensitivity")
LARGE_DESIGN = 1_000_000                    # variants beyond this need confirm_large: true


@dataclass(frozen=True)
class Design:
    kind: str                                   # one of DESIGNS
    n: int | None = None
    seed: int | None = None
    outputs: tuple[str, ...] = ()               # sensitivity: outputs to analyse
    bootstrap: int = 200

    def to_json(self) -> Any:
        if self.kind in ("full_factorial", "zip"):
            return self.kind
        body: dict = {"n": self.n, "seed": self.seed}
        if self.kind == "sensitivity":
            body["outputs"] = list(self.outputs)
            body["bootstrap"] = self.bootstrap
        return {self.kind: body}


@dataclass(frozen=True)
class Sweep:
    factor: str
    direction: str                              # up | down | both


@dataclass(frozen=True)
class TimeSeries:
    rows: tuple[int, ...] = ()
    decimate: int = 4
    periods: int | None = None                  # None: the whole record window


@dataclass(frozen=True)
class Outputs:
    """What is kept beyond the summary; the harmonic orders L, Q are run settings (``solver``)."""

    poincare_points: int | None = None          # None: one per record period
    time_series: TimeSeries = field(default_factory=TimeSeries)


@dataclass(frozen=True)
class Study:
    path: str
    name: str
    description: str
    gearset_spec: Any                           # as written (preset name, resolved path, or mapping)
    base: dict                                  # resolved base parameters (with ``set`` applied)
    overrides: dict
    factors: tuple[Factor, ...]
    design: Design
    solver: RunSettings                         # the solver block and outputs.harmonics / subharmonics
    sweep: Sweep | None
    outputs: Outputs
    record: dict
    confirm_large: bool
    optimize: Any = None                        # herringbone.study.optimize_spec.OptimizeSpec of an optimize study
    lines: dict = field(default_factory=dict, compare=False, hash=False, repr=False)   # key path -> line

    def resolved(self) -> dict:
        """The study as run, every default filled in (written as study.yaml in the results)."""
        s = self.solver
        out = {
            "schema": SCHEMA_VERSION, "name": self.name, "description": self.description,
            "gearset": self.gearset_spec if not isinstance(self.gearset_spec, dict) else dict(self.gearset_spec),
            "base_parameters": {k: v for k, v in self.base.items() if v is not None},
            "set": dict(self.overrides),
            "factors": {f.name: f.to_json() for f in self.factors},
            "design": self.design.to_json(),
            "solver": s.to_study("solver"),
            "sweep": ({"factor": self.sweep.factor, "direction": self.sweep.direction} if self.sweep else None),
            "outputs": {"poincare_points": self.outputs.poincare_points or "record_periods",
                        **s.to_study("outputs"),
                        "time_series": {"rows": list(self.outputs.time_series.rows),
                                        "decimate": self.outputs.time_series.decimate,
                                        "periods": self.outputs.time_series.periods or "record_periods"}},
            "record": dict(self.record),
            "confirm_large": self.confirm_large,
        }
        if self.optimize is not None:
            for k in ("factors", "design", "sweep"):
                del out[k]
            out["optimize"] = self.optimize.to_json()
        return out

    def fingerprint(self) -> str:
        """Hash of everything that changes results: a changed study refuses to resume into old results."""
        r = self.resolved()
        r.pop("description", None)
        r.pop("record", None)
        blob = json.dumps(r, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def count_variants(study: Study) -> int:
    """Number of runs: design rows, twice over for a sweep in both directions."""
    d = study.design
    f = study.factors
    if d.kind == "full_factorial":
        n = math.prod(len(x.levels) for x in f) if f else 1
        return 2 * n if (study.sweep is not None and study.sweep.direction == "both") else n
    if d.kind == "zip":
        return len(f[0].levels) if f else 1
    if d.kind == "sensitivity":
        return d.n * (len(f) + 2)
    return d.n


def _design(ctx: Ctx, spec: Any, factors: tuple[Factor, ...]) -> Design:
    if spec is None:
        spec = "full_factorial"
    if isinstance(spec, str):
        if spec not in ("full_factorial", "zip"):
            if spec in DESIGNS:
                raise ctx.error("design", f"'{spec}' needs settings, e.g. {{{spec}: {{n: 256, seed: 1}}}}")
            ctx.choice(spec, "design", DESIGNS)
        d = Design(kind=spec)
    else:
        m = ctx.mapping(spec, "design", DESIGNS)
        if len(m) != 1:
            raise ctx.error("design", "expected exactly one design")
        (kind, body), = m.items()
        if kind in ("full_factorial", "zip"):
            d = Design(kind=kind)
        else:
            key = f"design.{kind}"
            allowed = ("n", "seed", "outputs", "bootstrap") if kind == "sensitivity" else ("n", "seed")
            body = ctx.mapping(body, key, allowed)
            if "n" not in body:
                raise ctx.error(key, "missing n (number of samples)")
            n = ctx.integer(body["n"], f"{key}.n", lo=1)
            seed = ctx.integer(body.get("seed", 0), f"{key}.seed", lo=0)
            outputs: tuple[str, ...] = ()
            boot = 200
            if kind == "sensitivity":
                outs = body.get("outputs", ["kv_max_sp", "kv_max_rp"])
                if not isinstance(outs, list) or not outs or not all(isinstance(o, str) for o in outs):
                    raise ctx.error(f"{key}.outputs", "expected a non-empty list of result column names")
                outputs = tuple(outs)
                boot = ctx.integer(body.get("bootstrap", 200), f"{key}.bootstrap", lo=10, hi=100000)
            d = Design(kind=kind, n=n, seed=seed, outputs=outputs, bootstrap=boot)
    if d.kind == "zip":
        lens = {len(f.levels) for f in factors if f.levels is not None}
        if any(f.continuous for f in factors):
            raise ctx.error("design", "zip needs explicit levels for every factor")
        if len(lens) > 1:
            detail = ", ".join(f"{f.name}: {len(f.levels)}" for f in factors)
            raise ctx.error("design", f"zip needs lists of equal length ({detail})")
    if d.kind == "full_factorial":
        for f in factors:
            if f.continuous:
                raise ctx.error(f"factors.{f.name}", "a continuous range needs a sampling design "
                                "(lhs, sobol or sensitivity), or give levels (list, linspace, range)")
    if d.kind in ("lhs", "sobol", "sensitivity"):
        if not factors:
            raise ctx.error("design", f"{d.kind} needs at least one factor")
        for f in factors:
            if f.levels is not None and f.low is None and not all(isinstance(v, (int, float)) for v in f.levels) \
                    and f.name == "helix_angle_deg":
                raise ctx.error(f"factors.{f.name}", "named helix angles are levels: use them with "
                                "full_factorial or zip")
    return d


def load_study(path: str | Path) -> Study:
    """Read and validate a study file; raise InputError (file:line: key: problem) on any fault."""
    data, lines = load_yaml_file(path)
    return study_from_mapping(data, source=str(path), lines=lines, base_dir=Path(path).parent)


def study_from_mapping(data: Any, *, source: str = "<study>", lines: dict | None = None,
                       base_dir: Path | None = None) -> Study:
    ctx = Ctx(source, lines or {})
    if data is None:
        raise ctx.error(None, "the study file is empty")
    top = ctx.mapping(data, "study", None)
    for k in top:
        if k not in TOP_KEYS:
            hint = nearest(str(k), TOP_KEYS)
            raise ctx.error(str(k), "unknown key" + (f" (did you mean '{hint}'?)" if hint else "")
                            + f"; valid keys: {', '.join(TOP_KEYS)}")
    if "schema" not in top:
        raise ctx.error("schema", f"missing; write 'schema: {SCHEMA_VERSION}' at the top")
    if top["schema"] != SCHEMA_VERSION:
        raise ctx.error("schema", f"unsupported schema version {brief(top['schema'])}; this herringbone reads "
                        f"schema {SCHEMA_VERSION}")
    name = top.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ctx.error("name", "missing or empty: give the study a name")
    description = top.get("description", "") or ""
    if not isinstance(description, str):
        raise ctx.error("description", "expected text")

    # --- gear set
    spec = top.get("gearset")
    if spec is None:
        raise ctx.error("gearset", "missing: a preset name, a YAML file or an inline mapping of parameters")
    if isinstance(spec, str):
        cand = (base_dir / spec) if base_dir is not None else Path(spec)
        if spec.endswith((".yaml", ".yml")):
            if not cand.exists():
                raise ctx.error("gearset", f"gear-set file not found: {cand}")
            spec_used: Any = str(cand)
        else:
            spec_used = spec
        try:
            raw, gsrc, glines = gearset_mapping(spec_used)
            gearset_from_mapping(raw, source=gsrc, lines=glines)
        except InputError as exc:
            if exc.source in (None, "GEARSET"):
                raise ctx.error("gearset", exc.problem) from None
            raise
    elif isinstance(spec, dict):
        raw = dict(spec)
        spec_used = dict(spec)
        try:
            gearset_from_mapping(raw)
        except InputError as exc:
            raise exc.located(source=source, key_prefix="gearset", lines=ctx.lines) from None
    else:
        raise ctx.error("gearset", f"expected a preset name, a file or a mapping, got {type_name(spec)}")

    # A results directory's study.yaml carries the base gear set's full parameter list: it is the record
    # of what ran (a preset may have changed since), so it takes the place of the preset's values.
    if top.get("base_parameters") is not None:
        bp = ctx.mapping(top["base_parameters"], "base_parameters", None)
        try:
            gearset_from_mapping(bp)
        except InputError as exc:
            raise exc.located(source=source, key_prefix="base_parameters", lines=ctx.lines) from None
        raw = dict(bp)
    overrides = top.get("set") or {}
    ctx.mapping(overrides, "set", None)
    base = dict(raw)
    for k, v in overrides.items():
        if k not in PARAMETER_NAMES:
            hint = nearest(str(k), PARAMETER_NAMES)
            raise ctx.error(f"set.{k}", "unknown parameter" + (f" (did you mean '{hint}'?)" if hint else ""))
        base[k] = v
    try:
        base_gs = gearset_from_mapping(base)
    except InputError as exc:
        raise exc.located(source=source, key_prefix="set", lines=ctx.lines) from None
    base = base_gs.to_dict()

    if "optimize" in top:
        # The design variables of an optimisation are optimize.variables, its inner batch optimize.evaluate.
        for k in ("factors", "design", "sweep"):
            if top.get(k) is not None:
                raise ctx.error(k, "an optimize study has no factors, design or sweep: its design variables "
                                "are optimize.variables and the batch of every trial optimize.evaluate")

    # --- factors
    fspec = top.get("factors") or {}
    ctx.mapping(fspec, "factors", None)
    factors = tuple(parse_factor(ctx, str(n), s) for n, s in fspec.items())
    for f in factors:
        if f.name in overrides:
            raise ctx.error(f"factors.{f.name}", "also fixed under 'set': a parameter is either set or varied")
        check_levels(ctx, f, fspec[f.name])

    design = _design(ctx, top.get("design"), factors)
    check_pin_error_lengths(ctx, base_gs, factors, fspec)

    # --- solver
    # The solver block and outputs.harmonics / subharmonics: checked by the RunSettings declarations.
    sv = ctx.mapping(top.get("solver") or {}, "solver", SOLVER_KEYS)
    om = ctx.mapping(top.get("outputs") or {}, "outputs", OUTPUT_KEYS)
    kw: dict = {}
    for block, section in ((sv, "solver"), (om, "outputs")):
        for k in setting_names(section=section):
            if k in block:
                try:
                    kw[k] = coerce_setting(k, block[k])
                except InputError as exc:
                    raise ctx.error(f"{section}.{k}", exc.problem) from None
    if kw.get("initial_state") == "previous":
        raise ctx.error("solver.initial_state", "'previous' is what a sweep does point by point; "
                        "use static or zero, and 'sweep:' to start each point from its neighbour")
    solver = RunSettings(**kw)
    try:
        check_methods(solver, kw)
    except InputError as exc:
        raise ctx.error(f"solver.{exc.key}", exc.problem) from None

    # --- sweep
    sweep = None
    sw = top.get("sweep")
    if sw is not None:
        if isinstance(sw, str):
            sw = {"factor": "speed_rpm", "direction": sw}
        m = ctx.mapping(sw, "sweep", ("factor", "direction"))
        fac = m.get("factor", "speed_rpm")
        names = [f.name for f in factors]
        if fac not in names:
            raise ctx.error("sweep.factor", f"'{fac}' is not one of the factors ({', '.join(names) or 'none'})")
        if design.kind != "full_factorial":
            raise ctx.error("sweep", "a sweep continues along one factor of a full_factorial design")
        f = factors[names.index(fac)]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in f.levels):
            raise ctx.error("sweep.factor", "the swept factor needs numeric levels")
        direction = ctx.choice(m.get("direction", "up"), "sweep.direction", ("up", "down", "both"))
        sweep = Sweep(factor=fac, direction=direction)
    if solver.method == "continuation" and (sweep is None or sweep.factor != "speed_rpm"):
        raise ctx.error("solver.method", "continuation follows branches in speed: it needs a sweep over "
                        "speed_rpm ('sweep: {factor: speed_rpm}')")

    # --- outputs
    okw: dict = {}
    if om.get("poincare_points") == "record_periods":
        om = {k: v for k, v in om.items() if k != "poincare_points"}
    if "poincare_points" in om:
        okw["poincare_points"] = ctx.integer(om["poincare_points"], "outputs.poincare_points", lo=1, hi=100000)
    if "time_series" in om:
        ts = ctx.mapping(om["time_series"], "outputs.time_series", TIME_SERIES_KEYS)
        rows = ts.get("rows", [])
        if not isinstance(rows, list):
            raise ctx.error("outputs.time_series.rows", "expected a list of row indices")
        rows_t = tuple(ctx.integer(r, f"outputs.time_series.rows[{i}]", lo=0) for i, r in enumerate(rows))
        if len(rows_t) > 64:
            raise ctx.error("outputs.time_series.rows", f"{len(rows_t)} rows: at most 64 variants keep time series")
        dec = ctx.integer(ts.get("decimate", 4), "outputs.time_series.decimate", lo=1, hi=10000)
        per = ts.get("periods")
        per = None if per == "record_periods" else per
        per = None if per is None else ctx.integer(per, "outputs.time_series.periods", lo=1)
        okw["time_series"] = TimeSeries(rows=rows_t, decimate=dec, periods=per)
    outputs = Outputs(**okw)
    rec_spec = top.get("record") or {}
    rec = ctx.mapping(rec_spec, "record", RECORD_KEYS)
    record = {}
    if "rerun" in rec:
        try:
            mode = parse_rerun_mode(rec["rerun"])
            record["rerun"] = "off" if mode.kind == "off" else rec["rerun"]      # as written
        except InputError as exc:
            raise ctx.error("record.rerun", exc.problem) from None
    confirm = top.get("confirm_large", False)
    if not isinstance(confirm, bool):
        raise ctx.error("confirm_large", f"expected true or false, got {brief(confirm)}")
    opt = None
    if "optimize" in top:

        if solver.method != "integrate":
            raise ctx.error("solver.method", "an optimize study integrates (method: integrate)")
        if outputs.time_series.rows:
            raise ctx.error("outputs.time_series.rows", "an optimize study keeps no time series")
        if record.get("rerun", "off") != "off":
            raise ctx.error("record.rerun", "an optimize study writes no rerun recording (open a best design "
                            "with the herringbone view command its run prints)")
        opt = parse_optimize(ctx, top["optimize"], base_gs, overrides)
    study = Study(path=source, name=name.strip(), description=description, gearset_spec=spec_used, base=base,
                  overrides=dict(overrides), factors=factors, design=design, solver=solver, sweep=sweep,
                  outputs=outputs, record=record, confirm_large=confirm, optimize=opt, lines=dict(ctx.lines))
    n = count_variants(study)
    if n == 0:
        raise ctx.error("factors", "the design has no variants")
    if n > LARGE_DESIGN and not confirm:
        raise ctx.error("design", f"{n:,} variants; a design beyond {LARGE_DESIGN:,} needs 'confirm_large: true'")
    for i, r in enumerate(outputs.time_series.rows):
        if r >= n:
            raise ctx.error(f"outputs.time_series.rows[{i}]", f"row {r} does not exist (the design has {n} variants)")
    if design.kind == "sensitivity":
        for i, o in enumerate(design.outputs):
            translational = base_gs.is_translational or any(
                f.name == "model" and "translational" in (f.levels or ()) for f in factors)
            if not _known_output(o, base_gs.is_planetary, translational):
                raise ctx.error(f"design.sensitivity.outputs[{i}]", f"unknown result column {brief(o)}")
    return study


# Shooting and continuation (engine/orbits) do not solve the translational model yet: studies whose
# solver.method is one of these refuse it here, and only here, so that lifting it is one deletion.
def check_pin_error_lengths(ctx: Ctx, base_gs, factors: tuple[Factor, ...], fspec: dict) -> None:
    """Per-planet pin-error levels written as lists need one value per planet: checked here, at the
    level's own line, when the number of planets is fixed (a factor n_planets is checked per variant)."""
    if any(f.name == "n_planets" for f in factors) or not base_gs.is_planetary:
        return
    n = base_gs.n_planets
    for f in factors:
        if f.name not in PIN_ERROR_NAMES or f.planet is not None or f.levels is None:
            continue
        for i, lev in enumerate(f.levels):
            if isinstance(lev, tuple) and len(lev) != n:
                key = f"factors.{f.name}" + (f"[{i}]" if isinstance(fspec.get(f.name), list) else "")
                raise ctx.error(key, f"expected {n} values (one per planet, n_planets = {n}), got {len(lev)}")
    for f in factors:
        if f.planet is not None and f.planet > n:
            raise ctx.error(f"factors.{f.name}.planet", f"planet {f.planet} does not exist (n_planets = {n})")


def _known_output(name: str, planetary: bool, translational: bool = False) -> bool:
    kinds = ("sp", "rp") if planetary else ("",)
    names = {f"{m}_{k}" if k else m for m in PER_KIND_METRICS for k in kinds}
    if translational and translational_columns([name]):
        return True                      # load sharing, bearing forces, orbit, axial motion (docs/results.md)
    return name in names or name.startswith(tuple(f"{m}_" for m in PER_KIND_METRICS))


