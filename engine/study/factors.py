"""Factors of a study: one varied parameter or run setting, its levels or range, checked with the
file:line and key path of every message (the context :class:`Ctx`). Shared by the study schema
(``factors``) and the optimisation block (``optimize.variables``, its noise factors)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from herringbone.errors import InputError, brief, lookup_line, nearest
from herringbone.parameters.gearset import INTEGER_PARAMETERS, PARAMETER_NAMES, PIN_ERROR_NAMES, check_value
from herringbone.parameters.run_settings import FACTOR_SETTINGS, INTEGER_SETTINGS, coerce_setting

NAMED_HELIX = ("beta0_sp", "beta0_rp", "beta0")
FACTOR_EXTRA = FACTOR_SETTINGS             # run settings that may also be varied
MAX_LEVELS = 10_000_000                     # levels one generator may make (linspace, logspace, range)


@dataclass(frozen=True)
class Factor:
    """One factor: either discrete levels, or a continuous range for sampling designs."""

    name: str
    levels: tuple[Any, ...] | None = None       # discrete values (numbers, strings, named angles)
    low: float | None = None                    # continuous range, for lhs / sobol / sensitivity
    high: float | None = None
    log: bool = False
    spec: Any = None                            # the generator as written ({linspace: ...}), if any
    # Pin errors in the one-planet form {planet: n, values: [...]}: the levels are that planet's error
    # (um), every other planet's is zero (per-variant lists of n_planets values, see pin_error_list).
    planet: int | None = None

    @property
    def continuous(self) -> bool:
        return self.levels is None

    def to_json(self) -> Any:
        """The factor as written, so that a resolved study.yaml loads back to the same study."""
        if self.spec is not None:
            return self.spec
        if self.levels is not None:
            return [list(v) if isinstance(v, tuple) else v for v in self.levels]   # per-planet lists
        return {"loguniform" if self.log else "uniform": [self.low, self.high]}



class Ctx:
    def __init__(self, source: str, lines: dict):
        self.source = source
        self.lines = lines

    def error(self, key: str | None, problem: str) -> InputError:
        return InputError(problem, source=self.source, key=key,
                          line=lookup_line(self.lines, key) if key else None)

    def mapping(self, value: Any, key: str, allowed: tuple[str, ...] | None = None) -> dict:
        if not isinstance(value, dict):
            raise self.error(key, f"expected a mapping, got {type_name(value)}")
        if allowed is not None:
            for k in value:
                if k not in allowed:
                    hint = nearest(str(k), allowed)
                    raise self.error(f"{key}.{k}", "unknown key" + (f" (did you mean '{hint}'?)" if hint else "")
                                     + f"; valid keys: {', '.join(allowed)}")
        return value

    def integer(self, value: Any, key: str, lo: int | None = None, hi: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                isinstance(value, float) and not value.is_integer()):
            raise self.error(key, f"expected an integer, got {brief(value)}")
        v = int(value)
        if lo is not None and v < lo:
            raise self.error(key, f"must be >= {lo}, got {v}")
        if hi is not None and v > hi:
            raise self.error(key, f"must be <= {hi}, got {v}")
        return v

    def number(self, value: Any, key: str, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.error(key, f"expected a number, got {brief(value)}")
        v = float(value)
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise self.error(key, f"must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        if hi is not None and v > hi:
            raise self.error(key, f"must be <= {hi:g}, got {v:g}")
        return v

    def choice(self, value: Any, key: str, options: tuple[str, ...]) -> str:
        if not isinstance(value, str) or value not in options:
            hint = nearest(str(value), options) if isinstance(value, str) else None
            raise self.error(key, f"must be one of {', '.join(options)}, got {brief(value)}"
                             + (f" (did you mean '{hint}'?)" if hint else ""))
        return value


def type_name(v: Any) -> str:
    return {dict: "a mapping", list: "a list", str: "a string", int: "an integer", float: "a number",
            bool: "a boolean", type(None): "nothing"}.get(type(v), type(v).__name__)


def pin_error_list(planet: int, level: float, n_planets: int) -> tuple[float, ...]:
    """The per-planet pin-error list of a one-planet level: ``level`` on ``planet`` (1-based), 0 elsewhere."""
    return tuple(float(level) if j == planet - 1 else 0.0 for j in range(n_planets))


def _parse_pin_error(ctx: Ctx, name: str, spec: Any, prefix: str) -> Factor:
    """A pin-error factor: a list of per-planet lists, or {planet: n, <generator or values>: ...}."""
    key = f"{prefix}.{name}"
    if isinstance(spec, dict) and "planet" in spec:
        planet = ctx.integer(spec["planet"], f"{key}.planet", lo=1, hi=32)
        rest = {k: v for k, v in spec.items() if k != "planet"}
        if len(rest) != 1:
            raise ctx.error(key, "expected planet and one of values, linspace, range, uniform "
                            "(e.g. {planet: 1, values: [0, 10, 25]})")
        (kind, _), = rest.items()
        if kind == "logspace" or kind == "loguniform":
            raise ctx.error(f"{key}.{kind}", "a pin error may be zero or negative: use values, linspace, "
                            "range or uniform")
        f = parse_factor(ctx, name, rest, prefix, plain=True)
        vals = f.levels if f.levels is not None else ()
        for i, v in enumerate(vals):
            ctx.number(v, f"{key}.{kind}" + (f"[{i}]" if kind == "values" else ""))
        return Factor(name=name, levels=f.levels, low=f.low, high=f.high, spec=dict(spec), planet=planet)
    if isinstance(spec, list):
        if not spec:
            raise ctx.error(key, "empty list of levels")
        levels = []
        for i, v in enumerate(spec):
            if not isinstance(v, list):
                raise ctx.error(f"{key}[{i}]", f"expected a list of one error per planet (um), got "
                                f"{type_name(v)}; for one planet write {{planet: 1, values: [...]}}")
            try:
                levels.append(check_value(name, v))
            except InputError as exc:
                raise ctx.error(f"{key}[{i}]" + exc.key[len(name):], exc.problem) from None
        return Factor(name=name, levels=tuple(levels))
    raise ctx.error(key, "expected a list of per-planet lists ([[20, 0, 0], [50, 0, 0]]) or "
                    "{planet: 1, values: [0, 20, 50]}")


def parse_factor(ctx: Ctx, name: str, spec: Any, prefix: str = "factors", plain: bool = False) -> Factor:
    key = f"{prefix}.{name}"
    if name in PIN_ERROR_NAMES and not plain:
        return _parse_pin_error(ctx, name, spec, prefix)
    if name not in PARAMETER_NAMES and name not in FACTOR_EXTRA:
        hint = nearest(name, tuple(PARAMETER_NAMES) + FACTOR_EXTRA)
        raise ctx.error(key, "unknown factor: not a gear-set parameter"
                        + (f" (did you mean '{hint}'?)" if hint else ""))
    if name == "topology":
        raise ctx.error(key, "the topology cannot be a factor (run one study per topology)")
    if isinstance(spec, list):
        if not spec:
            raise ctx.error(key, "empty list of levels")
        levels = []
        for i, v in enumerate(spec):
            if isinstance(v, str) and name == "helix_angle_deg":
                if v not in NAMED_HELIX:
                    raise ctx.error(f"{key}[{i}]", f"unknown named helix angle {brief(v)}; use a number or one "
                                    f"of {', '.join(NAMED_HELIX)}")
            elif isinstance(v, (dict, list)):
                raise ctx.error(f"{key}[{i}]", f"expected a value, got {type_name(v)}")
            levels.append(v)
        return Factor(name=name, levels=tuple(levels))
    if isinstance(spec, dict):
        if len(spec) != 1:
            raise ctx.error(key, "expected one of linspace, logspace, range, values, uniform, loguniform")
        (kind, arg), = spec.items()
        ops = ("linspace", "logspace", "range", "values", "uniform", "loguniform")
        if kind not in ops:
            hint = nearest(str(kind), ops)
            raise ctx.error(f"{key}.{kind}", "unknown level generator" + (f" (did you mean '{hint}'?)" if hint else "")
                            + f"; use one of {', '.join(ops)}")
        k2 = f"{key}.{kind}"
        if kind == "values":
            if not isinstance(arg, list):
                raise ctx.error(k2, "expected a list")
            return parse_factor(ctx, name, arg, prefix, plain)
        if not isinstance(arg, list):
            raise ctx.error(k2, f"expected a list, got {type_name(arg)}")
        if kind in ("linspace", "logspace"):
            if len(arg) != 3:
                raise ctx.error(k2, "expected [first, last, count]")
            a = ctx.number(arg[0], f"{k2}[0]")
            b = ctx.number(arg[1], f"{k2}[1]")
            n = ctx.integer(arg[2], f"{k2}[2]", lo=1, hi=MAX_LEVELS)
            if kind == "logspace":
                if a <= 0 or b <= 0:
                    raise ctx.error(k2, "logspace needs positive first and last values")
                vals = [a * (b / a) ** (i / (n - 1)) if n > 1 else a for i in range(n)]
            else:
                vals = [a + (b - a) * i / (n - 1) if n > 1 else a for i in range(n)]
            return Factor(name=name, levels=tuple(vals), low=min(a, b), high=max(a, b), log=(kind == "logspace"),
                          spec={kind: list(arg)})
        if kind == "range":
            if len(arg) != 3:
                raise ctx.error(k2, "expected [start, stop, step]")
            a = ctx.number(arg[0], f"{k2}[0]")
            b = ctx.number(arg[1], f"{k2}[1]")
            st = ctx.number(arg[2], f"{k2}[2]")
            if st == 0 or (b - a) / st < 0:
                raise ctx.error(f"{k2}[2]", "step must be nonzero and point from start to stop")
            n = int(math.floor((b - a) / st + 1e-9)) + 1
            if n > MAX_LEVELS:
                raise ctx.error(k2, f"{n} levels is too many")
            vals = [a + i * st for i in range(n)]
            if name in INTEGER_PARAMETERS or name in INTEGER_SETTINGS:
                vals = [int(round(v)) for v in vals]
            return Factor(name=name, levels=tuple(vals), low=min(a, b), high=max(a, b), spec={kind: list(arg)})
        # uniform / loguniform: continuous, for sampling designs
        if len(arg) != 2:
            raise ctx.error(k2, "expected [low, high]")
        lo = ctx.number(arg[0], f"{k2}[0]")
        hi = ctx.number(arg[1], f"{k2}[1]")
        if not hi > lo:
            raise ctx.error(k2, "high must be greater than low")
        if kind == "loguniform" and lo <= 0:
            raise ctx.error(k2, "loguniform needs a positive low value")
        return Factor(name=name, levels=None, low=lo, high=hi, log=(kind == "loguniform"))
    if isinstance(spec, (int, float, str)) and not isinstance(spec, bool):
        return Factor(name=name, levels=(spec,))
    raise ctx.error(key, f"expected a list of levels or a generator mapping, got {type_name(spec)}")


def check_levels(ctx: Ctx, f: Factor, spec: Any, prefix: str = "factors") -> None:
    """Type and range of every level on its own (the physics of whole variants is checked before a run)."""
    if f.name in FACTOR_SETTINGS:
        vals = list(f.levels) if f.levels is not None else [f.low, f.high]
        for i, v in enumerate(vals):
            try:
                coerce_setting(f.name, v)
                if v is None or v == "auto":
                    raise InputError("a factor needs explicit values, not auto", key=f.name)
            except InputError as exc:
                raise ctx.error(f"{prefix}.{f.name}" + (f"[{i}]" if isinstance(spec, list) else ""),
                                exc.problem) from None
        return
    if f.name in PIN_ERROR_NAMES:
        return                             # checked whole by _parse_pin_error (lengths by the schema)
    if f.levels is None or not isinstance(spec, list):
        # generated levels lie between the endpoints: those decide the range; integers need every level
        vals = list(f.levels) if (f.levels is not None and f.name in INTEGER_PARAMETERS) else \
            [v for v in (f.low, f.high) if v is not None] or list(f.levels or ())
        keys = [f"{prefix}.{f.name}"] * len(vals)
    else:
        vals = list(f.levels)
        keys = [f"{prefix}.{f.name}[{i}]" for i in range(len(vals))]
    for key, v in zip(keys, vals):
        if f.name == "helix_angle_deg" and isinstance(v, str):
            continue                       # a named angle, resolved per variant
        try:
            check_value(f.name, v)
        except InputError as exc:
            raise ctx.error(key, exc.problem) from None
