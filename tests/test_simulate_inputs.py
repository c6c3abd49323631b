"""``simulate`` is as strict as a study file: unknown solver keys and unknown table columns are an
InputError naming them, never dropped; a base gear set lets a table carry only the varied columns."""

from __future__ import annotations

import pytest

from herringbone.errors import InputError
from herringbone.integrate.simulate import simulate

pytestmark = pytest.mark.slow

FAST = {"transient_periods": 20, "record_periods": 12, "steps_per_period": 64}


def test_flat_solver_keys_are_run_settings(paper):
    """solver={'steps_per_period': 72} runs at 72 steps per period (it used to be dropped in silence:
    only solver={'settings': {...}} was read), and equals the same setting given under 'settings'."""
    flat = simulate([paper], solver={**FAST, "steps_per_period": 72})
    nested = simulate([paper], solver={"settings": {**FAST, "steps_per_period": 72}})
    assert flat.loc[0, "steps_per_period"] == 72
    assert flat.loc[0, "status"] == "ok"
    assert flat.loc[0, "kv_max_sp"] == nested.loc[0, "kv_max_sp"]


def test_unknown_solver_key_is_named():
    with pytest.raises(InputError) as exc:
        simulate([], solver={"steps_per_periods": 128})
    assert str(exc.value) == ("solver.steps_per_periods: unknown run setting (did you mean 'steps_per_period'?); "
                              "valid settings: " + str(exc.value).split("valid settings: ")[1])
    with pytest.raises(InputError, match="solver.method: unknown method 'rk5'"):
        simulate([], solver="rk5")


def test_misspelt_column_is_named_not_dropped(paper):
    """A column 'backlash_mm' (for backlash_um) is an InputError naming it and the nearest name; before,
    the variant ran without backlash."""
    table = {k: [v] for k, v in paper.to_dict().items()}
    table["backlash_mm"] = [0.02]
    with pytest.raises(InputError) as exc:
        simulate(table, solver=FAST)
    msg = str(exc.value)
    assert msg.startswith("variants: unknown column backlash_mm (did you mean 'backlash_um'?)"), msg
    assert "\n" not in msg


def test_table_of_varied_columns_on_a_base_gear_set(paper):
    """gearset='paper2016' (or a GearSet) is the base of every row: a table of speed_rpm and backlash_um
    alone gives the same numbers as the full gear sets (before: every row failed 'z_sun: required')."""
    table = {"speed_rpm": [6000.0, 9000.0], "backlash_um": [0.0, 10.0]}
    by_name = simulate(table, solver=FAST, gearset="paper2016")
    by_object = simulate(table, solver=FAST, gearset=paper)
    full = simulate([paper.replace(speed_rpm=6000.0, backlash_um=0.0),
                     paper.replace(speed_rpm=9000.0, backlash_um=10.0)], solver=FAST)
    assert list(by_name["status"]) == ["ok", "ok"]
    assert list(by_name["speed_rpm"]) == [6000.0, 9000.0]
    for col in ("kv_max_sp", "kv_max_rp", "dpp_um_rp"):
        assert list(by_name[col]) == list(full[col]) == list(by_object[col]), col
    assert by_name.loc[0, "dof"] == full.loc[0, "dof"] and "n_dof" not in by_name.columns


def test_row_run_settings_and_bad_base():
    """Run-setting columns apply per row; an unknown base preset is an InputError naming it."""
    df = simulate({"speed_rpm": [6000.0, 6000.0], "steps_per_period": [64, 80]},
                  solver={"transient_periods": 20, "record_periods": 12}, gearset="paper2016")
    assert list(df["steps_per_period"]) == [64, 80]
    with pytest.raises(InputError, match="paper2061"):
        simulate({"speed_rpm": [6000.0]}, gearset="paper2061")
