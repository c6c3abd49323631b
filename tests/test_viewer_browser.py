"""The viewer in a real headless Chromium (Debian's chromium driven by Playwright): the page loads, the
scene is drawn where the gears are, the animation runs, the GUI selects variants, and the mesh-force
colours follow the force.

Chromium comes from ``.ci/install-browser`` (apt). In CI (``CI`` set) a missing browser or Playwright
fails these tests; elsewhere they are skipped.
"""

from __future__ import annotations

import math
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]
W, H = 900, 600

STUDY = """\
schema: 1
name: viewer-test
gearset: paper2016
factors:
  speed_rpm: [3000, 11600]
  waveform: [trapezoid, sinusoid]
design: full_factorial
solver: {record_periods: 12}
outputs: {poincare_points: 12, time_series: {rows: [0, 2, 3], decimate: 2}}
"""


def _need_browser():
    in_ci = bool(os.environ.get("CI"))
    if not CHROMIUM.exists():
        msg = f"{CHROMIUM} is missing: run .ci/install-browser (apt-get install chromium)"
        if in_ci:
            pytest.fail("CI is set but " + msg, pytrace=False)
        pytest.skip(msg)
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        msg = "the Python package playwright is missing (pip install -e '.[test]')"
        if in_ci:
            pytest.fail("CI is set but " + msg, pytrace=False)
        pytest.skip(msg)


@pytest.fixture(scope="module")
def results_dir(tmp_path_factory):
    from conftest import herringbone_exe

    d = tmp_path_factory.mktemp("viewer")
    (d / "study.yaml").write_text(STUDY)
    out = d / "results"
    r = subprocess.run([herringbone_exe(), "run", str(d / "study.yaml"), "--out", str(out), "--no-report"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def session(results_dir):
    _need_browser()
    from playwright.sync_api import sync_playwright

    from herringbone.viewer.app import ViewerApp, source_from_dir
    from herringbone.viewer.cli import free_port

    # 10 scene updates/s: SwiftShader draws only a few, a backlog would only slow the GUI down
    app = ViewerApp(source_from_dir(results_dir), port=free_port("127.0.0.1", 8471), fps=10.0)
    pw = sync_playwright().start()
    browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=FLAGS)
    page = browser.new_page(viewport={"width": W, "height": H})
    page.set_default_timeout(60_000)
    page.goto(app.url)
    t0 = time.time()
    while not app.server.get_clients():
        assert time.time() - t0 < 60, "the page never connected to the viser server"
        time.sleep(0.2)
    client = next(iter(app.server.get_clients().values()))
    client.camera.position = (0.0, 0.0, 0.75)
    client.camera.look_at = (0.0, 0.0, 0.0)
    client.camera.up_direction = (0.0, 1.0, 0.0)
    page.wait_for_selector("canvas")
    yield app, page, client
    browser.close()
    pw.stop()
    app.stop()


def _screenshot(page) -> np.ndarray:
    from io import BytesIO

    from matplotlib.image import imread

    return (imread(BytesIO(page.screenshot()), format="png")[..., :3] * 255).astype(int)


def _settled_screenshot(page, wait_s=3.0):
    time.sleep(wait_s)          # SwiftShader draws a few frames per second
    return _screenshot(page)


def _still_screenshot(page, timeout=20.0):
    """A screenshot once the (paused) scene has stopped changing: the browser has drawn the last frame."""
    t0 = time.time()
    a = _screenshot(page)
    scene = (slice(60, H - 60), slice(W // 2 - 220, W // 2 + 220))
    while True:
        time.sleep(1.0)
        b = _screenshot(page)
        if np.abs(a[scene] - b[scene]).mean() < 0.05 or time.time() - t0 > timeout:
            return b
        a = b


def _project(client, pts_m: np.ndarray) -> np.ndarray:
    """Pixel (col, row) of world points with the client's camera (OpenCV convention, vertical fov)."""
    w, x, y, z = client.camera.wxyz
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    pc = (np.asarray(pts_m) - client.camera.position) @ R
    f = 0.5 * H / math.tan(0.5 * client.camera.fov)
    return np.stack([0.5 * W + f * pc[:, 0] / pc[:, 2], 0.5 * H + f * pc[:, 1] / pc[:, 2]], axis=1)


def _patch(img, px, r=2):
    c, rr = int(round(px[0])), int(round(px[1]))
    return img[rr - r: rr + r + 1, c - r: c + r + 1].reshape(-1, 3).mean(axis=0)


def _pause(app, page):
    if app.playing:
        page.get_by_role("button", name="Pause").click()
        t0 = time.time()
        while app.playing:
            assert time.time() - t0 < 20
            time.sleep(0.1)


def _play(app, page):
    if not app.playing:
        page.get_by_role("button", name="Play").click()
        t0 = time.time()
        while not app.playing:
            assert time.time() - t0 < 20
            time.sleep(0.1)


def test_page_loads_and_gears_are_drawn_where_they_are(session):
    app, page, client = session
    assert "viser" in page.title().lower() or page.locator("canvas").count() >= 1
    _pause(app, page)
    img = _still_screenshot(page)
    kin = app.data.kin
    top = (kin.gap / 2 + kin.B) * 1e-3 if kin.halves == 2 else 0.0
    f = kin.f
    # sun: between its root circle and the axis, away from the axis itself
    sun_px = _project(client, np.array([[0.5 * f["sun"].r_f * 1e-3, 0.0, top]]))[0]
    r, g, b = _patch(img, sun_px)
    assert r > b + 60 and r > g, ("sun not orange", r, g, b)
    # planets: half way between pin and root circle, blue
    pose = app.frame_state()[2]
    for i in range(kin.N):
        c = pose.centres[i]
        ang = pose.psi[i] + 0.5 * math.pi
        p = (c + 0.55 * f["planet"].r_f * np.array([math.cos(ang), math.sin(ang)])) * 1e-3
        r, g, b = _patch(img, _project(client, np.array([[p[0], p[1], top]]))[0])
        assert b > r + 25 and b > g, ("planet not blue", i, r, g, b)
    # ring rim: grey; background corner: white
    rim = 0.5 * (f["ring"].r_f + f["ring"].r_f + 2.5 * app.data.gearset.module_mm) * 1e-3
    for ang in (0.3, 2.0, 4.0):
        r, g, b = _patch(img, _project(client, np.array([[rim * math.cos(ang), rim * math.sin(ang), top]]))[0])
        assert max(r, g, b) - min(r, g, b) < 40 and 40 < r < 225, ("ring not grey", r, g, b)
    corner = img[H - 40:H - 25, W // 2 - 10:W // 2 + 10].reshape(-1, 3).mean(axis=0)
    assert corner.min() > 200, corner


def test_two_frames_apart_differ(session):
    app, page, client = session
    _play(app, page)
    f0 = app.frames
    a = _settled_screenshot(page, 2.0)
    b = _settled_screenshot(page, 2.5)
    assert app.frames > f0 + 10
    canvas = (slice(80, H - 80), slice(W // 2 - 200, W // 2 + 200))
    assert np.abs(a[canvas] - b[canvas]).mean() > 0.5, "the scene did not move between two screenshots"


def test_choosing_a_variant_in_the_gui_changes_the_server_selection(session):
    app, page, client = session
    start = app.selected
    assert start == 0
    dd = app.factor_dd["speed_rpm"]
    page.locator(f'[id="{dd._impl.uuid}"]').click()
    page.get_by_role("option", name="11600").click()
    t0 = time.time()
    while app.selected != 2:
        assert time.time() - t0 < 30, f"server still on variant {app.selected}"
        time.sleep(0.1)
    assert app.data.series is not None and app.source.row(2)["speed_rpm"] == 11600.0
    # the row box selects too
    box = page.locator(f'[id="{app.row_input._impl.uuid}"]')
    box.fill("3")
    box.press("Enter")
    t0 = time.time()
    while app.selected != 3:
        assert time.time() - t0 < 30, f"server still on variant {app.selected}"
        time.sleep(0.1)
    # a variant without a stored series (row 1) is integrated on demand in the background
    box.fill("1")
    box.press("Enter")
    t0 = time.time()
    while app.selected != 1 or app.data.series is None:
        assert time.time() - t0 < 120, f"no on-demand series for variant 1: {app.data.status}"
        time.sleep(0.25)
    assert "on demand" in app.data.status


def test_high_force_mesh_colour_differs_from_low_force_mesh(session):
    app, page, client = session
    box = page.locator(f'[id="{app.row_input._impl.uuid}"]')
    box.fill("2")
    box.press("Enter")
    t0 = time.time()
    while app.selected != 2 or app.data.series is None:
        assert time.time() - t0 < 30
        time.sleep(0.1)
    _pause(app, page)
    d = app.data
    names = list(d.model.mesh_names)
    right = [k for k, n in enumerate(names) if n.endswith("R")]       # the half seen from +z
    kv = d.series["kv"][:, right]
    k = int(np.argmax(kv.max(axis=1) - kv.min(axis=1)))
    hi, lo = right[int(np.argmax(kv[k]))], right[int(np.argmin(kv[k]))]
    ts = d.series["t_s"]
    app.sim_t = float(ts[k] - ts[0])
    app.render()
    assert d.series["kv"][k, hi] - d.series["kv"][k, lo] > 0.2
    img = _still_screenshot(page)
    kin = d.kin
    from herringbone.viewer.animation import MARKER_PROTRUSION_MM

    z_top = (kin.gap / 2 + kin.B + MARKER_PROTRUSION_MM) * 1e-3
    centres = app.last_centres
    col = {}
    for m in (hi, lo):
        px = _project(client, np.array([[centres[m, 0], centres[m, 1], z_top]]))[0]
        col[m] = _patch(img, px, r=1)
    if os.environ.get("VIEWER_DEBUG_PNG"):
        import matplotlib.pyplot as plt

        plt.imshow(img.astype(np.uint8))
        for m in (hi, lo):
            px = _project(client, np.array([[centres[m, 0], centres[m, 1], z_top]]))[0]
            plt.plot(px[0], px[1], "r+")
        plt.savefig(os.environ["VIEWER_DEBUG_PNG"], dpi=150)
        np.save(os.environ["VIEWER_DEBUG_PNG"] + ".npy", img)
        print("PROJ", [_project(client, np.array([[centres[m, 0], centres[m, 1], z_top]]))[0] for m in (hi, lo)],
              _project(client, np.array([[0, 0, 0.04]])), client.camera.fov, client.camera.aspect, client.camera.wxyz,
              client.camera.position)
    dist = float(np.linalg.norm(col[hi] - col[lo]))
    assert dist > 40.0, (names[hi], col[hi], names[lo], col[lo])
    # each drawn colour is nearer its own colormap colour than the other mesh's
    exp = app.last_colors.astype(float)
    assert np.linalg.norm(col[hi] - exp[hi]) < np.linalg.norm(col[hi] - exp[lo])
    assert np.linalg.norm(col[lo] - exp[lo]) < np.linalg.norm(col[lo] - exp[hi])


# ------------------------------------------------------------------ the command line (no browser needed)
def _view(args, timeout=120):
    from conftest import herringbone_exe

    return subprocess.run([herringbone_exe(), "view", *args], capture_output=True, text=True, timeout=timeout)


def test_view_refuses_a_missing_or_foreign_directory(tmp_path):
    r = _view([str(tmp_path / "nope")])
    assert r.returncode == 2 and "no such results directory" in r.stderr
    r = _view([str(tmp_path)])
    assert r.returncode == 2 and "not a herringbone results directory" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_view_takes_the_next_free_port_and_prints_the_url(results_dir):
    import socket

    from herringbone.viewer.cli import free_port

    port = free_port("127.0.0.1", 8571)
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))
        s.listen(1)
        r = _view([str(results_dir), "--port", str(port), "--exit-after", "1"])
    assert r.returncode == 0, r.stderr
    assert f"port {port} is in use; using {port + 1}" in r.stdout
    assert f"http://127.0.0.1:{port + 1}" in r.stdout
