"""The ``optimize`` block of a study (schema 1): design variables, the inner batch of every trial, objectives,
constraints, trials and the sampler; validated here with file:line key-path messages, before anything runs.

    optimize:
      variables:                        # gear-set parameters; ranges, steps or levels
        stagger: {uniform: [0, 1]}
        helix_angle_deg: {range: [10, 30, 0.5]}
        n_planets: [3, 4, 6]
      evaluate:                         # the inner batch of every trial
        grid: {speed_rpm: {linspace: [2000, 16000, 15]}}
        noise: {torque_nm: {uniform: [1200, 1800]}}
        noise_samples: 2
      objectives: [{column: kv_max_sp, reduce: max}]
      constraints: [{column: sep_frac_sp, reduce: max, le: 0.05}]
      trials: 48
      trials_per_round: 8
      sampler: {kind: tpe, seed: 1}

The runner is :mod:`herringbone.study.optimize`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from herringbone.errors import InputError, brief, nearest
from herringbone.integrate.metrics import PER_MESH_METRICS, kind_columns, mesh_columns
from herringbone.model.assembly import assemble
from herringbone.model.derived import summary_columns
from herringbone.model.translational import translational_column_names
from herringbone.parameters.gearset import INTEGER_PARAMETERS, PARAMETER_NAMES, PIN_ERROR_NAMES
from herringbone.study.factors import check_levels, parse_factor

OPTIMIZE_KEYS = ("variables", "evaluate", "objectives", "constraints", "trials", "trials_per_round", "sampler")
EVALUATE_KEYS = ("grid", "noise", "noise_samples")
OBJECTIVE_KEYS = ("name", "column", "reduce", "direction")
CONSTRAINT_KEYS = ("name", "column", "reduce", "le", "ge")
SAMPLER_KEYS = ("kind", "seed", "startup_trials")
SAMPLERS = ("tpe", "cmaes", "nsga2", "random")
REDUCTIONS = ("max", "min", "mean", "quantile")
MAX_INNER = 100_000                 # inner variants of one trial
MAX_TRIALS = 100_000
# Numeric result columns beyond the metrics of docs/model.md section 5 (the rows of the ensemble).
EXTRA_COLUMNS = ("period", "lyapunov_1_s", "mesh_frequency_hz", "diverged_at_s")


@dataclass(frozen=True)
class Variable:
    """One design variable in Optuna's terms: ``float`` / ``int`` between low and high (an optional step,
    log scale), or ``categorical`` levels."""

    name: str
    kind: str                                   # float | int | categorical
    low: float | None = None
    high: float | None = None
    step: float | None = None
    log: bool = False
    levels: tuple[Any, ...] = ()
    spec: Any = None                            # as written

    def distribution(self):
        from optuna.distributions import CategoricalDistribution, FloatDistribution, IntDistribution

        if self.kind == "categorical":
            return CategoricalDistribution(list(self.levels))
        if self.kind == "int":
            return IntDistribution(int(self.low), int(self.high), log=self.log, step=int(self.step or 1))
        return FloatDistribution(self.low, self.high, log=self.log, step=self.step)


@dataclass(frozen=True)
class Reduction:
    kind: str                                   # max | min | mean | quantile
    q: float | None = None

    @property
    def label(self) -> str:
        return f"q{self.q:g}" if self.kind == "quantile" else self.kind

    def to_json(self) -> Any:
        return {"quantile": self.q} if self.kind == "quantile" else self.kind


@dataclass(frozen=True)
class Objective:
    name: str
    column: str
    reduce: Reduction
    direction: str                              # minimize | maximize


@dataclass(frozen=True)
class Constraint:
    """Feasible where the reduced column is <= le (or >= ge); its value is reduced - le (ge - reduced),
    feasible iff <= 0 (Optuna's convention)."""

    name: str
    column: str
    reduce: Reduction
    bound: float
    sense: str                                  # le | ge


@dataclass(frozen=True)
class SamplerSpec:
    kind: str
    seed: int
    startup_trials: int | None = None


@dataclass(frozen=True)
class OptimizeSpec:
    variables: tuple[Variable, ...]
    grid: tuple                                 # schema Factors with levels: the full-factorial inner grid
    noise: tuple                                # schema Factors: drawn per trial
    noise_samples: int
    objectives: tuple[Objective, ...]
    constraints: tuple[Constraint, ...]
    trials: int
    trials_per_round: int
    sampler: SamplerSpec

    @property
    def directions(self) -> list[str]:
        return [o.direction for o in self.objectives]

    @property
    def n_rounds(self) -> int:
        return -(-self.trials // self.trials_per_round)

    def round_trials(self, r: int) -> range:
        """The trial numbers of round r (rounds are cut from the spec alone, never from the run)."""
        k = self.trials_per_round
        return range(r * k, min((r + 1) * k, self.trials))

    def grid_rows(self) -> list[dict]:
        names = [f.name for f in self.grid]
        return [dict(zip(names, c)) for c in itertools.product(*(f.levels for f in self.grid))] or [{}]

    def inner_size(self) -> int:
        return len(self.grid_rows()) * (self.noise_samples if self.noise else 1)

    def columns(self) -> tuple[str, ...]:
        """Result columns the objectives and constraints read."""
        return tuple(dict.fromkeys([o.column for o in self.objectives] + [c.column for c in self.constraints]))

    def to_json(self) -> dict:
        ev: dict = {"grid": {f.name: f.to_json() for f in self.grid}}
        if self.noise:
            ev["noise"] = {f.name: f.to_json() for f in self.noise}
            ev["noise_samples"] = self.noise_samples
        return {
            "variables": {v.name: v.spec for v in self.variables},
            "evaluate": ev,
            "objectives": [{"name": o.name, "column": o.column, "reduce": o.reduce.to_json(),
                            "direction": o.direction} for o in self.objectives],
            "constraints": [{"name": c.name, "column": c.column, "reduce": c.reduce.to_json(), c.sense: c.bound}
                            for c in self.constraints],
            "trials": self.trials,
            "trials_per_round": self.trials_per_round,
            "sampler": {"kind": self.sampler.kind, "seed": self.sampler.seed,
                        **({"startup_trials": self.sampler.startup_trials}
                           if self.sampler.startup_trials is not None else {})},
        }


def result_columns(gs) -> set[str]:
    """The numeric result columns of one variant of this gear set (the rows a study writes)."""

    model = assemble(gs)
    pm = {k: np.zeros((1, model.n_meshes)) for k in PER_MESH_METRICS}
    names = set(kind_columns(pm, model.kind_index, model.kinds)) | set(mesh_columns(pm, model.mesh_names))
    names |= {k for k, v in summary_columns(model).items() if isinstance(v, (int, float))}
    if gs.is_translational:
        # load sharing, bearing forces, sun orbit, axial motion (docs/model.md (8.14), (8.19)-(8.22))

        names |= set(translational_column_names(model))
    return names | set(EXTRA_COLUMNS)


def _variable(ctx, name: str, spec: Any, overrides: dict):
    key = f"optimize.variables.{name}"
    if name not in PARAMETER_NAMES:
        hint = nearest(name, PARAMETER_NAMES)
        raise ctx.error(key, "unknown design variable: not a gear-set parameter"
                        + (f" (did you mean '{hint}'?)" if hint else ""))
    if name == "topology":
        raise ctx.error(key, "the topology cannot be a design variable (run one study per topology)")
    if name in overrides:
        raise ctx.error(key, "also fixed under 'set': a parameter is either set or varied")
    f = parse_factor(ctx, name, spec, prefix="optimize.variables")
    check_levels(ctx, f, spec, prefix="optimize.variables")
    if name in PIN_ERROR_NAMES:
        raise ctx.error(key, "a pin error is a tolerance, not a design choice: give it under "
                        "optimize.evaluate.noise or optimize.evaluate.grid")
    integer = name in INTEGER_PARAMETERS
    op = next(iter(spec)) if isinstance(spec, dict) else None
    if op in ("uniform", "loguniform"):
        lo, hi = f.low, f.high
        if integer:
            if not (float(lo).is_integer() and float(hi).is_integer()):
                raise ctx.error(f"{key}.{op}", f"{name} is an integer: give integer bounds")
            return Variable(name, "int", int(lo), int(hi), 1, f.log, spec=spec)
        return Variable(name, "float", lo, hi, None, f.log, spec=spec)
    if op in ("linspace", "range") and len(f.levels) > 1:
        vals = sorted(float(v) for v in f.levels)
        step = (vals[-1] - vals[0]) / (len(vals) - 1)
        if integer:
            if not float(step).is_integer():
                raise ctx.error(f"{key}.{op}", f"{name} is an integer: the step must be a whole number")
            return Variable(name, "int", int(round(vals[0])), int(round(vals[-1])), int(round(step)), spec=spec)
        # Optuna keeps high on the step grid: the last level, not the written end, bounds the range.
        return Variable(name, "float", vals[0], vals[0] + step * (len(vals) - 1), step, spec=spec)
    levels = tuple(f.levels)
    if len(set(map(repr, levels))) != len(levels):
        raise ctx.error(key, "a level is given twice")
    return Variable(name, "categorical", levels=levels, spec=spec if not isinstance(spec, tuple) else list(spec))


def _reduction(ctx, value: Any, key: str) -> Reduction:
    if isinstance(value, dict):
        m = ctx.mapping(value, key, ("quantile",))
        if "quantile" not in m:
            raise ctx.error(key, "expected max, min, mean or {quantile: q}")
        q = ctx.number(m["quantile"], f"{key}.quantile", lo=0.0, hi=1.0)
        return Reduction("quantile", q)
    if value == "quantile":
        raise ctx.error(key, "a quantile needs its level: {quantile: 0.9}")
    return Reduction(ctx.choice(value, key, ("max", "min", "mean")))


def _column(ctx, value: Any, key: str, known: set[str]) -> str:
    if not isinstance(value, str) or not value:
        raise ctx.error(key, f"expected a result column name, got {brief(value)}")
    if value not in known:
        hint = nearest(value, sorted(known))
        raise ctx.error(key, f"unknown result column {value!r}" + (f" (did you mean '{hint}'?)" if hint else "")
                        + "; objectives and constraints read the columns of summary.parquet (docs/results.md)")
    return value


def _items(ctx, value: Any, key: str) -> list:
    if isinstance(value, dict):
        value = [value]
    if not isinstance(value, list):
        raise ctx.error(key, "expected a list of mappings")
    return value


def parse_optimize(ctx, spec: Any, base_gs, overrides: dict) -> OptimizeSpec:
    """Validate the ``optimize`` block (``ctx`` is the schema's located-error context)."""

    m = ctx.mapping(spec, "optimize", OPTIMIZE_KEYS)
    if "variables" not in m:
        raise ctx.error("optimize", "missing variables: the design variables and their bounds or levels")
    vm = ctx.mapping(m["variables"], "optimize.variables", None)
    if not vm:
        raise ctx.error("optimize.variables", "no design variables")
    variables = tuple(_variable(ctx, str(n), s, overrides) for n, s in vm.items())
    names = {v.name for v in variables}

    ev = ctx.mapping(m.get("evaluate") or {}, "optimize.evaluate", EVALUATE_KEYS)
    grid_m = ctx.mapping(ev.get("grid") or {}, "optimize.evaluate.grid", None)
    grid = []
    for n, s in grid_m.items():
        key = f"optimize.evaluate.grid.{n}"
        if n not in PARAMETER_NAMES:
            hint = nearest(str(n), PARAMETER_NAMES)
            raise ctx.error(key, "not a gear-set parameter" + (f" (did you mean '{hint}'?)" if hint else ""))
        if n in names or n in overrides:
            raise ctx.error(key, "also a design variable or under 'set'")
        f = parse_factor(ctx, str(n), s, prefix="optimize.evaluate.grid")
        if f.continuous:
            raise ctx.error(key, "a grid needs levels (a list, linspace or range)")
        check_levels(ctx, f, s, prefix="optimize.evaluate.grid")
        grid.append(f)
    noise_m = ctx.mapping(ev.get("noise") or {}, "optimize.evaluate.noise", None)
    noise = []
    for n, s in noise_m.items():
        key = f"optimize.evaluate.noise.{n}"
        if n not in PARAMETER_NAMES:
            hint = nearest(str(n), PARAMETER_NAMES)
            raise ctx.error(key, "not a gear-set parameter" + (f" (did you mean '{hint}'?)" if hint else ""))
        if n in names or n in overrides or n in grid_m:
            raise ctx.error(key, "also a design variable, a grid factor or under 'set'")
        f = parse_factor(ctx, str(n), s, prefix="optimize.evaluate.noise")
        check_levels(ctx, f, s, prefix="optimize.evaluate.noise")
        noise.append(f)
    if noise:
        n_noise = ctx.integer(ev.get("noise_samples", 4), "optimize.evaluate.noise_samples", lo=1, hi=MAX_INNER)
    elif "noise_samples" in ev:
        raise ctx.error("optimize.evaluate.noise_samples", "no noise factors to sample")
    else:
        n_noise = 1

    known = result_columns(base_gs)
    model_var = next((v for v in variables if v.name == "model"), None)
    if model_var is not None and "translational" in model_var.levels and not base_gs.is_translational:
        try:
            known |= result_columns(base_gs.replace(model="translational"))
        except InputError:
            pass                             # the translational levels are refused per trial, with the reason
    if "objectives" not in m:
        raise ctx.error("optimize", "missing objectives: e.g. [{column: kv_max_sp, reduce: max}]")
    objectives = []
    for i, o in enumerate(_items(ctx, m["objectives"], "optimize.objectives")):
        key = f"optimize.objectives[{i}]" if isinstance(m["objectives"], list) else "optimize.objectives"
        o = ctx.mapping(o, key, OBJECTIVE_KEYS)
        if "column" not in o:
            raise ctx.error(key, "missing column (a result column, e.g. kv_max_sp)")
        col = _column(ctx, o["column"], f"{key}.column", known)
        red = _reduction(ctx, o.get("reduce", "max"), f"{key}.reduce")
        direction = ctx.choice(o.get("direction", "minimize"), f"{key}.direction", ("minimize", "maximize"))
        objectives.append(Objective(o.get("name") or f"{red.label}_{col}", col, red, direction))
    if not objectives:
        raise ctx.error("optimize.objectives", "no objectives")
    constraints = []
    for i, c in enumerate(_items(ctx, m.get("constraints") or [], "optimize.constraints")):
        key = f"optimize.constraints[{i}]" if isinstance(m.get("constraints"), list) else "optimize.constraints"
        c = ctx.mapping(c, key, CONSTRAINT_KEYS)
        if "column" not in c:
            raise ctx.error(key, "missing column (a result column, e.g. sep_frac_sp)")
        col = _column(ctx, c["column"], f"{key}.column", known)
        red = _reduction(ctx, c.get("reduce", "max"), f"{key}.reduce")
        senses = [s for s in ("le", "ge") if s in c]
        if len(senses) != 1:
            raise ctx.error(key, "give exactly one bound: le (at most) or ge (at least)")
        bound = ctx.number(c[senses[0]], f"{key}.{senses[0]}")
        constraints.append(Constraint(c.get("name") or f"{red.label}_{col}_{senses[0]}", col, red, bound,
                                      senses[0]))
    all_names = [o.name for o in objectives] + [c.name for c in constraints]
    for nm in all_names:
        if not isinstance(nm, str) or all_names.count(nm) > 1 or nm in names:
            raise ctx.error("optimize", f"objective and constraint names must be distinct text: {brief(nm)}")

    trials = ctx.integer(m.get("trials", 32), "optimize.trials", lo=1, hi=MAX_TRIALS)
    per_round = ctx.integer(m.get("trials_per_round", 8), "optimize.trials_per_round", lo=1, hi=MAX_TRIALS)

    sp = m.get("sampler", "tpe")
    if isinstance(sp, str):
        sp = {"kind": sp}
    sm = ctx.mapping(sp, "optimize.sampler", SAMPLER_KEYS)
    skey = "optimize.sampler.kind" if "kind" in sm or not isinstance(m.get("sampler"), str) else "optimize.sampler"
    kind = ctx.choice(sm.get("kind", "tpe"), skey, SAMPLERS)
    seed = ctx.integer(sm.get("seed", 0), "optimize.sampler.seed", lo=0, hi=2**32 - 1)
    startup = None
    if "startup_trials" in sm:
        if kind not in ("tpe", "cmaes"):
            raise ctx.error("optimize.sampler.startup_trials", f"{kind} has no startup trials")
        startup = ctx.integer(sm["startup_trials"], "optimize.sampler.startup_trials", lo=0, hi=MAX_TRIALS)
    if kind == "cmaes":
        if len(objectives) > 1:
            raise ctx.error(skey, "cmaes optimises one objective; use nsga2 or tpe for several")
        if constraints:
            raise ctx.error(skey, "cmaes takes no constraints; use tpe or nsga2")
        if not any(v.kind != "categorical" for v in variables):
            raise ctx.error(skey, "cmaes needs at least one numeric variable")
    if kind == "nsga2" and per_round < 2:
        raise ctx.error("optimize.trials_per_round", "nsga2 breeds a population of trials_per_round: at least 2")
    out = OptimizeSpec(variables=variables, grid=tuple(grid), noise=tuple(noise), noise_samples=n_noise,
                       objectives=tuple(objectives), constraints=tuple(constraints), trials=trials,
                       trials_per_round=per_round, sampler=SamplerSpec(kind, seed, startup))
    if out.inner_size() > MAX_INNER:
        raise ctx.error("optimize.evaluate", f"{out.inner_size():,} inner variants per trial; at most {MAX_INNER:,}")
    return out
