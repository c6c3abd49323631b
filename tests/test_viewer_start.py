"""The viewer opens on a variant whose time series is stored (the first one), so the first sight is the
stored motion, not an on-demand integration; with no stored series at all it opens on row 0 and
integrates that one. No browser: the app is built on a real viser server and its state is read."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from study_helpers import cli, study_dict, write_study

pytestmark = pytest.mark.slow

pytest.importorskip("viser")


def _results(root, name: str, rows: list[int]):
    study = study_dict(name, {"speed_rpm": [3000, 11600], "waveform": ["trapezoid", "sinusoid"]},
                       outputs={"poincare_points": 12, "time_series": {"rows": rows, "decimate": 2}})
    path = write_study(root / f"{name}.yaml", study)
    out = root / name
    # a separate process: Taichi then belongs to the viewer's integration thread here, as in `view`
    proc = cli("run", path, "--out", out, "--no-report")
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    root = tmp_path_factory.mktemp("viewer-start")
    return {"later_rows": _results(root, "later-rows", [2, 3]), "none": _results(root, "no-rows", [])}


def _app(results_dir):
    from herringbone.viewer.app import ViewerApp, source_from_dir
    from herringbone.viewer.cli import free_port

    return ViewerApp(source_from_dir(results_dir), port=free_port("127.0.0.1", 8531), start_loop=False)


def _integrating() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name.startswith("integrate-")]


def test_opens_on_the_first_variant_with_a_stored_series(dirs):
    """Row 0 has no stored series, rows 2 and 3 have: the viewer opens on row 2, shows its stored series
    (the same samples as the results directory) and starts no integration."""
    from herringbone.results.reader import open as open_results

    assert _integrating() == []
    app = _app(dirs["later_rows"])
    try:
        assert app.selected == 2
        assert int(app.row_input.value) == 2
        assert app.data.status == "stored time series"
        assert app.progress.visible is False
        assert _integrating() == []
        stored = open_results(dirs["later_rows"]).time_series(2)
        assert app.data.series["t_s"].tobytes() == np.asarray(stored["t_s"]).tobytes()
        assert app.data.series["delta_um"].tobytes() == np.asarray(stored["delta_um"]).tobytes()
        # the factor dropdowns show variant 2's values, not row 0's
        assert app.factor_dd["speed_rpm"].value == app.factor_dd["speed_rpm"].options[1]
    finally:
        app.stop()


def test_with_no_stored_series_it_opens_on_row_0_and_integrates_it(dirs):
    app = _app(dirs["none"])
    try:
        assert app.selected == 0
        # with the kernel already compiled in this process the integration may be done by now
        assert app.data.status.startswith("integrat"), app.data.status
        deadline = time.monotonic() + 300
        while app.data.series is None:
            assert time.monotonic() < deadline, "the on-demand integration of row 0 did not finish in 300 s"
            assert app.data.status.startswith("integrat"), app.data.status
            time.sleep(0.1)
        with app.lock:                # the worker sets the series and then the status under the lock
            status = app.data.status
        assert status.startswith("integrated on demand"), status
        assert np.all(np.isfinite(app.data.series["delta_um"]))
    finally:
        app.stop()
