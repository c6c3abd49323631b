"""Designs: from validated factors to the variant table (one row per variant) and its gear sets.

Full factorial (itertools order, last factor fastest), zip, Latin hypercube and scrambled Sobol
(scipy.stats.qmc), and Saltelli's sampling for Sobol sensitivity indices: matrices A, B and the n d
matrices AB_i (A with column i from B), n (d + 2) runs in all. The estimator of the indices from those
runs is :mod:`herringbone.study.sensitivity`.
"""

from __future__ import annotations

import itertools
import math
import warnings
from typing import Any

import numpy as np
from scipy.stats import qmc

from herringbone.errors import InputError
from herringbone.model.geometry import beta0_deg
from herringbone.parameters.gearset import INTEGER_PARAMETERS, PIN_ERROR_NAMES, SUPPORT_STIFFNESS_NAMES, GearSet
from herringbone.parameters.loading import gearset_from_mapping
from herringbone.parameters.run_settings import FACTOR_SETTINGS, INTEGER_SETTINGS
from herringbone.study.factors import Factor, pin_error_list
from herringbone.study.schema import Study, count_variants

__all__ = ["SPECIAL_COLUMNS", "count_variants", "design_table", "resolve_row"]

SPECIAL_COLUMNS = ("sample_block", "sample_index", "sweep_direction")


def from_unit(f: Factor, u: np.ndarray) -> list:
    """Values of factor f at unit-cube coordinates u in [0, 1): levels by equal shares, ranges linearly
    (log ranges in log), integer parameters rounded; shared by the sampled designs and an optimisation's
    noise factors."""
    if f.levels is not None and (f.low is None or not all(isinstance(v, (int, float)) for v in f.levels)):
        idx = np.minimum((u * len(f.levels)).astype(int), len(f.levels) - 1)
        return [f.levels[i] for i in idx]
    lo, hi = float(f.low), float(f.high)
    vals = np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo))) if f.log else lo + u * (hi - lo)
    if f.name in INTEGER_PARAMETERS or f.name in INTEGER_SETTINGS:
        return [int(round(v)) for v in vals]
    return [float(v) for v in vals]


def _unit_sample(kind: str, n: int, d: int, seed: int) -> np.ndarray:
    if kind == "lhs":
        return qmc.LatinHypercube(d=d, seed=seed).random(n)
    sampler = qmc.Sobol(d=d, scramble=True, seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # n need not be a power of two; balance is then approximate
        return sampler.random(n)


def design_table(study: Study) -> list[dict[str, Any]]:
    """Rows of factor values (as written: numbers, strings, named helix angles), in variant order."""
    d = study.design
    f = study.factors
    names = [x.name for x in f]
    if not f:
        return [{}]
    if d.kind == "full_factorial":
        rows = [dict(zip(names, combo)) for combo in itertools.product(*(x.levels for x in f))]
        if study.sweep is None:
            return rows
        directions = ("up", "down") if study.sweep.direction == "both" else (study.sweep.direction,)
        return [{**r, "sweep_direction": dr} for dr in directions for r in rows]
    if d.kind == "zip":
        return [dict(zip(names, combo)) for combo in zip(*(x.levels for x in f))]
    if d.kind in ("lhs", "sobol"):
        u = _unit_sample(d.kind, d.n, len(f), d.seed)
        cols = [from_unit(x, u[:, j]) for j, x in enumerate(f)]
        return [dict(zip(names, row)) for row in zip(*cols)]
    # Saltelli: one Sobol sample in 2d dimensions gives A (first d) and B (last d)
    dim = len(f)
    u = _unit_sample("sobol", d.n, 2 * dim, d.seed)
    A, B = u[:, :dim], u[:, dim:]
    blocks = [("A", A), ("B", B)]
    for i in range(dim):
        ABi = A.copy()
        ABi[:, i] = B[:, i]
        blocks.append((f"AB{i + 1}", ABi))
    rows = []
    for label, mat in blocks:
        cols = [from_unit(x, mat[:, j]) for j, x in enumerate(f)]
        for k, row in enumerate(zip(*cols)):
            r = dict(zip(names, row))
            r["sample_block"] = label
            r["sample_index"] = k
            rows.append(r)
    return rows


def pin_level_text(planet: int, level: float) -> str:
    """A one-planet pin-error level as variants.parquet holds it: ``p1=25`` (planet 1, 25 um)."""
    return f"p{planet}={float(level):g}"


def read_pin_level(text: str) -> tuple[int | None, Any]:
    """(planet, level) of ``p1=25``, or (None, list) of a whole list written as text (``[20.0, 0.0, 0.0]``)."""
    t = text.strip()
    try:
        if t.startswith("p") and "=" in t:
            planet, level = t[1:].split("=", 1)
            return int(planet), float(level)
        if t.startswith("["):
            return None, [float(x) for x in t.strip("[]").split(",") if x.strip()]
    except ValueError:
        pass
    raise InputError(f"cannot read the pin-error level {text!r}")


def resolve_row(study: Study, row: dict[str, Any], index: int) -> tuple[GearSet, dict[str, Any]]:
    """The validated gear set of one design row, and the row's resolved factor columns.

    Named helix angles (``beta0_sp``, ``beta0_rp``) become the variant's own self-consistent critical
    angle, so a study can sit exactly on case 2 whatever the other factors do to the geometry.
    """
    params = dict(study.base)
    named = {}
    extra = {}
    # (a recording rebuilds variants from variants.parquet with a stand-in holding only base and path)
    opt = getattr(study, "optimize", None)
    inner = (opt.grid + opt.noise) if opt is not None else ()
    one_planet = {f.name: f.planet for f in (*getattr(study, "factors", ()), *inner) if f.planet is not None}
    levels: dict[str, float] = {}
    for k, v in row.items():
        if k in SPECIAL_COLUMNS or k in FACTOR_SETTINGS:
            extra[k] = v
            continue
        if k == "helix_angle_deg" and isinstance(v, str):
            named[k] = v
            continue
        if k in PIN_ERROR_NAMES and isinstance(v, str):
            planet, v = read_pin_level(v)
            if planet is not None:
                one_planet[k] = planet
        params[k] = v
    try:
        for k, planet in one_planet.items():
            if k not in row:
                continue
            n = params.get("n_planets") or 0
            if planet > n:
                raise InputError(f"planet {planet} does not exist (n_planets = {n})", key=k)
            levels[k] = float(params[k])
            params[k] = pin_error_list(planet, levels[k], n)
        if named:
            probe = gearset_from_mapping({**params, "helix_angle_deg": 0.0}, check_physics=False)
            label = named["helix_angle_deg"]
            kind = {"beta0_sp": "sp", "beta0_rp": "rp", "beta0": ""}[label]
            if probe.is_planetary and kind == "":
                raise InputError("use beta0_sp or beta0_rp for a planetary set", key="helix_angle_deg")
            if not probe.is_planetary and kind != "":
                raise InputError("use beta0 for a gear pair", key="helix_angle_deg")
            params["helix_angle_deg"] = beta0_deg(probe, kind)
        gs = gearset_from_mapping(params)
    except InputError as exc:
        values = ", ".join(f"{k}={v}" for k, v in row.items() if k not in SPECIAL_COLUMNS)
        raise InputError(f"variant {index} ({values}) is not a valid gear set: {exc.problem}",
                         source=study.path, key=f"factors.{exc.key}" if exc.key in row else "factors") from None
    cols: dict[str, Any] = {}
    for k in row:
        if k in SPECIAL_COLUMNS or k in FACTOR_SETTINGS:
            continue
        cols[k] = getattr(gs, k)
        if k in SUPPORT_STIFFNESS_NAMES and cols[k] == "rigid":
            cols[k] = math.inf           # a numeric column (N/m) also where levels mix numbers and rigid
        if k in PIN_ERROR_NAMES:
            # a list per variant, as text (one hashable, parquet-friendly column); the one-planet form
            # also keeps its level, the error of that planet, as a number
            cols[k] = ", ".join(f"{e:g}" for e in cols[k])
            if k in levels:
                cols[f"{k}_level"] = levels[k]
    if named:
        cols["helix_angle_level"] = named["helix_angle_deg"]
    elif "helix_angle_deg" in row:
        cols["helix_angle_level"] = f"{row['helix_angle_deg']:g}"
    cols.update(extra)
    return gs, cols
