"""``simulate`` builds its frame column by column when every row parses and assembles, and row by row
otherwise; both give the same frame (values, dtypes, column order) on the same batch."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import herringbone.integrate.simulate as sim
from herringbone.parameters.loading import load_gearset

pytestmark = pytest.mark.slow

FAST = {"transient_periods": 4, "record_periods": 4, "steps_per_period": 64}


def _both(monkeypatch, variants, **kw):
    cols = sim.simulate(variants, FAST, **kw)
    with monkeypatch.context() as mp:
        mp.setattr(sim, "_simulate_columns", lambda *a, **k: None)
        rows = sim.simulate(variants, FAST, **kw)
    return cols, rows


@pytest.mark.parametrize("case", ["grid", "mixed_topologies", "translational_and_rotational"])
def test_column_and_row_paths_give_the_same_frame(monkeypatch, case):
    """A grid over speed and backlash (one layout), a pair beside a planetary set (result columns of
    their own) and a translational set beside a rotational one (the translational columns)."""
    paper = load_gearset("paper2016")
    if case == "grid":
        variants = pd.DataFrame({"speed_rpm": np.repeat([4000.0, 9000.0], 3),
                                 "backlash_um": np.tile([0.0, 10.0, 20.0], 2)})
        cols, rows = _both(monkeypatch, variants, gearset=paper)
    elif case == "mixed_topologies":
        cols, rows = _both(monkeypatch, [paper, load_gearset("pair_helical"), paper])
    else:
        tr = load_gearset("paper2016", {"model": "translational"})
        cols, rows = _both(monkeypatch, [paper, tr])
    assert (cols["status"] == "ok").all()
    pd.testing.assert_frame_equal(cols, rows, check_exact=True)


def test_a_failing_row_takes_the_row_path_and_is_reported(monkeypatch):
    variants = pd.DataFrame({"speed_rpm": [4000.0, -5.0]})
    cols, rows = _both(monkeypatch, variants, gearset="paper2016")
    pd.testing.assert_frame_equal(cols, rows, check_exact=True)
    assert list(cols["status"]) == ["ok", "failed"]
