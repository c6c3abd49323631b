"""``simulate`` builds its frame column by column when every row parses and assembles and no output
group is asked for, and row by row otherwise; both give the same frame (values, dtypes, column order)
on the same batch."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import herringbone.integrate.simulate as sim
from herringbone.parameters.loading import load_gearset

pytestmark = pytest.mark.slow

FAST = {"transient_periods": 4, "record_periods": 4, "steps_per_period": 64}


def _both(variants, **kw):
    """(the frame as simulate builds it, the same batch through the row path): an output group takes
    the row path, and its columns are dropped again."""
    cols = sim.simulate(variants, FAST, **kw)
    rows = sim.simulate(variants, FAST, outputs=["final_state"], **kw)
    return cols, rows.drop(columns=["final_q_m", "final_qd_m_s"])


@pytest.mark.parametrize("case", ["grid", "mixed_topologies", "translational_and_rotational"])
def test_column_and_row_paths_give_the_same_frame(case):
    """A grid over speed and backlash (one layout), a pair beside a planetary set (result columns of
    their own) and a translational set beside a rotational one (the translational columns)."""
    paper = load_gearset("paper2016")
    if case == "grid":
        variants = pd.DataFrame({"speed_rpm": np.repeat([4000.0, 9000.0], 3),
                                 "backlash_um": np.tile([0.0, 10.0, 20.0], 2)})
        cols, rows = _both(variants, gearset=paper)
    elif case == "mixed_topologies":
        cols, rows = _both([paper, load_gearset("pair_helical"), paper])
    else:
        tr = load_gearset("paper2016", {"model": "translational"})
        cols, rows = _both([paper, tr])
    assert (cols["status"] == "ok").all()
    pd.testing.assert_frame_equal(cols, rows, check_exact=True)


def test_a_failing_row_takes_the_row_path_and_is_reported():
    variants = pd.DataFrame({"speed_rpm": [4000.0, -5.0]})
    cols, rows = _both(variants, gearset="paper2016")
    pd.testing.assert_frame_equal(cols, rows, check_exact=True)
    assert list(cols["status"]) == ["ok", "failed"]


def test_table_rows_are_pandas_records_value_for_value():
    """The rows read column by column are pandas' records: the same keys in order, values and types
    (numbers, strings, lists, missing values as pandas gives them) for every dtype a table may hold."""
    table = pd.DataFrame({
        "i": [1, 2, 3], "f": [1.5, np.nan, -0.0], "b": [True, False, True],
        "s_obj": ["x", None, "z"], "s_str": pd.Series(["a", None, "c"], dtype="str"),
        "s_na": pd.array(["a", None, "c"], dtype="string"), "lists": [[1, 2], [3], []],
        "mixed": pd.Series([np.float64(1.0), "s", np.int64(3)], dtype=object),
        "nullable": pd.array([1, None, 3], dtype="Int64"),
    })
    got, want = sim._table_rows(table), table.to_dict(orient="records")
    assert [list(r) for r in got] == [list(r) for r in want]
    for rg, rw in zip(got, want):
        for k in rw:
            a, b = rg[k], rw[k]
            assert type(a) is type(b), (k, a, b)
            assert a == b or (a != a and b != b) or (a is b), (k, a, b)
