"""The one run configuration: every setting is declared once (type, bounds, default, study block) and the
study schema, the Python API (``simulate``) and ``RunSettings`` itself enforce exactly that declaration."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from herringbone.errors import InputError
from herringbone.integrate.simulate import simulate
from herringbone.parameters.run_settings import (
    DEFAULT_MEMORY_BUDGET_MB,
    SPECS,
    RunSettings,
    coerce_setting,
    setting_names,
)
from herringbone.study.schema import OUTPUT_KEYS, SOLVER_KEYS, load_study

GOOD = """\
schema: 1
name: probe
gearset: paper2016
factors:
  speed_rpm: [4000, 6000]
solver:
  record_periods: 12
outputs:
  poincare_points: 4
"""


def _bad_values(name: str) -> list:
    """Values outside the declaration of setting ``name``: below / above its bounds, a wrong type, a
    non-finite number, an unknown choice."""
    sp = SPECS[name]
    if sp.kind is bool:
        return ["yes", 1]
    if sp.kind is str:
        return ["no_such_choice", 3]
    out = ["many", math.nan, math.inf, True]
    if sp.lo is not None:
        out.append(sp.lo if sp.lo_open else sp.lo - 1)
    if sp.hi is not None:
        out.append(sp.hi + 1)
    if sp.kind is int:
        out.append(sp.lo + 0.5 if sp.lo is not None else 0.5)
    return out


CASES = [(n, v) for n in SPECS for v in _bad_values(n)]


def _study_with(tmp_path: Path, name: str, value) -> Path:
    section = SPECS[name].section
    text = "\n".join(l for l in GOOD.splitlines() if not l.startswith(f"  {name}:")) + "\n"
    text = text.replace(f"{section}:\n", f"{section}:\n  {name}: {_yaml(value)}\n", 1)
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return p


def _yaml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and math.isnan(v):
        return ".nan"
    if isinstance(v, float) and math.isinf(v):
        return ".inf"
    if isinstance(v, str):
        return f'"{v}"'                 # a string, also where YAML 1.1 would read a boolean (yes)
    return str(v)


def test_study_blocks_list_exactly_the_declared_settings():
    """The solver block's keys and the settings of the outputs block are the RunSettings declarations."""
    assert set(SOLVER_KEYS) == set(setting_names(section="solver"))
    assert set(setting_names(section="outputs")) <= set(OUTPUT_KEYS)
    assert set(SOLVER_KEYS) | set(setting_names(section="outputs")) == {f.name for f in dataclasses.fields(RunSettings)}


@pytest.mark.parametrize("name,value", CASES, ids=[f"{n}={v!r}" for n, v in CASES])
def test_one_declaration_is_enforced_by_the_study_the_api_and_the_dataclass(tmp_path, name, value):
    """A value outside a setting's declaration is refused with the same problem text by RunSettings, by a
    study file (file:line: solver.NAME or outputs.NAME) and, for run settings, by simulate(solver=...)."""
    with pytest.raises(InputError) as direct:
        RunSettings(**{name: value})
    assert direct.value.key == name
    p = _study_with(tmp_path, name, value)
    with pytest.raises(InputError) as from_file:
        load_study(p)
    msg = str(from_file.value)
    section = SPECS[name].section
    line = GOOD.splitlines().index(f"{section}:") + 2
    assert msg.startswith(f"{p}:{line}: {section}.{name}: "), msg
    if not (isinstance(value, float) and math.isnan(value)):       # nan != nan in the message text
        assert direct.value.problem == from_file.value.problem
    assert "\n" not in msg
    if SPECS[name].scope == "run":
        with pytest.raises(InputError) as api:
            simulate([], solver={name: value})
        assert str(api.value).startswith(f"solver.{name}: ")


def test_defaults_and_auto_values_are_the_declared_ones(tmp_path):
    """A study without a solver block runs with RunSettings() (one default memory budget everywhere);
    'auto' is None; integral floats become integers."""
    p = tmp_path / "s.yaml"
    p.write_text(GOOD.replace("  record_periods: 12\n", ""))
    assert load_study(p).solver == RunSettings()
    assert RunSettings().memory_budget_mb == DEFAULT_MEMORY_BUDGET_MB == 1024.0
    assert coerce_setting("steps_per_period", "auto") is None
    assert RunSettings(steps_per_period=128.0).steps_per_period == 128
    assert isinstance(RunSettings(steps_per_period=128.0).steps_per_period, int)


def test_overrides_are_dataclass_replace_and_are_validated():
    """A variant's own steps per period is dataclasses.replace of the base settings, checked like any other."""
    base = RunSettings(record_periods=12)
    assert dataclasses.replace(base, steps_per_period=96).steps_per_period == 96
    with pytest.raises(InputError, match="steps_per_period: must be >= 8"):
        dataclasses.replace(base, steps_per_period=4)


def test_study_settings_are_refused_by_the_python_api():
    """Settings that only a study run reads (chunking, convergence check, orbit method) are not silently
    accepted by simulate: they are named."""
    with pytest.raises(InputError, match="solver.chunk_variants: a study setting"):
        simulate([], solver={"chunk_variants": 4})
    with pytest.raises(InputError, match="solver.settings.convergence_check: a study setting"):
        simulate([], solver={"settings": {"convergence_check": True}})
