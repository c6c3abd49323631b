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

pytestmark = pytest.mark.slow

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]
W, H = 1200, 600       # wide enough that the GUI panel (right) and notifications (left) clear the gear set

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


# Every wait below is for a condition: the page connected, reported the test's camera, shows the server's
# GUI state, draws the picture a test asserts on. LIMIT_S only ends a wait on a truly broken page; no
# test asserts that anything was fast, a slower host only makes them take longer.
LIMIT_S = 300.0
CAMERA_POSITION = (0.0, 0.0, 0.75)          # on the axis, looking down -z at the origin, +y up in the image


def _wait_for(cond, what, detail=None, poll=0.2, limit=LIMIT_S):
    """The first truthy value of cond(); fails naming what never happened if none came within limit."""
    deadline = time.monotonic() + limit
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > deadline:
            extra = f" ({detail()})" if detail is not None else ""
            pytest.fail(f"waited {limit:.0f} s for {what}; it never happened{extra}", pytrace=False)
        time.sleep(poll)


def _camera_reported(client, t_set: float, position=CAMERA_POSITION, look_at=(0.0, 0.0, 0.0)) -> bool:
    """The page has sent back the camera the test set (after t_set), for a W x H canvas."""
    cam = client.camera
    if cam.update_timestamp <= t_set or (cam.image_width, cam.image_height) != (W, H):
        return False
    if not (np.allclose(cam.position, position, atol=1e-3) and np.allclose(cam.look_at, look_at, atol=1e-3)):
        return False
    c = np.asarray(look_at, dtype=float)
    o, up = _project(client, np.array([c, c + (0.0, 0.1, 0.0)]))
    return bool(np.allclose(o, (W / 2, H / 2), atol=1.0) and abs(up[0] - o[0]) < 1.0 and up[1] < o[1] - 20)


@pytest.fixture(scope="module")
def chromium():
    """One Playwright and one headless Chromium for the module (Playwright's sync API runs one at a time)."""
    _need_browser()
    from playwright.sync_api import sync_playwright

    pw = sync_playwright().start()
    browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=FLAGS, timeout=LIMIT_S * 1000)
    yield browser
    browser.close()
    pw.stop()


@pytest.fixture(scope="module")
def session(results_dir, chromium):
    from herringbone.viewer.app import ViewerApp, source_from_dir
    from herringbone.viewer.cli import free_port

    # 10 scene updates/s: SwiftShader draws only a few, a backlog would only slow the GUI down
    app = ViewerApp(source_from_dir(results_dir), port=free_port("127.0.0.1", 8471), fps=10.0)
    page = chromium.new_page(viewport={"width": W, "height": H})
    page.set_default_timeout(LIMIT_S * 1000)
    page.goto(app.url)
    _wait_for(app.server.get_clients, "the page to connect to the viser server")
    client = next(iter(app.server.get_clients().values()))
    client.camera.position = CAMERA_POSITION
    client.camera.look_at = (0.0, 0.0, 0.0)
    client.camera.up_direction = (0.0, 1.0, 0.0)
    t_set = time.time()
    _wait_for(lambda: _camera_reported(client, t_set), "the page to report the test's camera (top view, +y up)",
              lambda: f"last report: position {client.camera.position}, look_at {client.camera.look_at}, "
                      f"wxyz {client.camera.wxyz}, image {client.camera.image_width}x{client.camera.image_height}")
    page.wait_for_selector("canvas")
    yield app, page, client
    page.close()
    app.stop()


def _screenshot(page) -> np.ndarray:
    from io import BytesIO

    from matplotlib.image import imread

    return (imread(BytesIO(page.screenshot()), format="png")[..., :3] * 255).astype(int)


def _wait_for_picture(page, problems_of, what, save_dir: Path) -> np.ndarray:
    """Screenshots until problems_of(img) lists nothing wrong; that screenshot is returned.

    The browser draws in its own time (SwiftShader, a few frames per second, later on a busy host):
    the test waits for the picture it checks rather than for a time; a picture still wrong after
    LIMIT_S fails with what is wrong in it and the last screenshot saved."""
    deadline = time.monotonic() + LIMIT_S
    while True:
        img = _screenshot(page)
        problems = problems_of(img)
        if not problems:
            return img
        if time.monotonic() > deadline:
            from matplotlib.image import imsave

            path = save_dir / "last_screenshot.png"
            imsave(path, img.astype(np.uint8))
            pytest.fail(f"waited {LIMIT_S:.0f} s for {what}; the page never drew it, still: "
                        f"{'; '.join(problems)} (last screenshot: {path})", pytrace=False)
        time.sleep(0.5)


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


def _rgb(c) -> tuple:
    return tuple(int(round(float(v))) for v in c)


def _covered(page, points: dict) -> dict:
    """Sample points whose topmost page element is not the 3D canvas (the GUI panel, a notification)."""
    out = {}
    for name, px in points.items():
        el = page.evaluate("([x, y]) => { const e = document.elementFromPoint(x, y);"
                           " return e === null ? 'nothing' : e.tagName === 'CANVAS' ? '' :"
                           " e.tagName + '.' + String(e.className).slice(0, 60); }",
                           [float(px[0]), float(px[1])])
        if el:
            out[name] = (tuple(int(round(v)) for v in px), el)
    return out


def _pause(app, page):
    if app.playing:
        page.get_by_role("button", name="Pause", exact=True).click()
        _wait_for(lambda: not app.playing, "the server to pause after a click on Pause")


def _play(app, page):
    if not app.playing:
        page.get_by_role("button", name="Play", exact=True).click()
        _wait_for(lambda: app.playing, "the server to play after a click on Play")


def _gui_state(page, app) -> tuple[dict, dict]:
    """(what the page's row box and factor dropdowns show, what the server holds)."""
    shown = {"row": page.locator(f'[id="{app.row_input._impl.uuid}"]').input_value()}
    held = {"row": str(int(app.row_input.value))}
    for name, dd in app.factor_dd.items():
        shown[name] = page.locator(f'[id="{dd._impl.uuid}"]').input_value()
        held[name] = dd.value
    return shown, held


def _wait_for_gui_in_sync(page, app, before: str):
    """Wait until the page shows the server's row and factor values.

    While the animation plays a slow browser falls behind the scene updates, and the server's GUI
    updates reach it seconds late; one arriving after the test typed a row would put a stale value
    in the box (and typing that value again would then change nothing, so send nothing)."""
    _wait_for(lambda: (lambda s: s[0] == s[1])(_gui_state(page, app)),
              f"the page to show the server's row and factor values before {before}",
              lambda: "page shows {}, server holds {}".format(*_gui_state(page, app)))


def _type_row(page, app, i: int):
    _wait_for_gui_in_sync(page, app, f"typing row {i}")
    box = page.locator(f'[id="{app.row_input._impl.uuid}"]')
    box.fill(str(i))
    box.press("Enter")


@pytest.mark.browser
def test_page_loads_and_gears_are_drawn_where_they_are(session, tmp_path):
    app, page, client = session
    assert "viser" in page.title().lower() or page.locator("canvas").count() >= 1
    _pause(app, page)
    kin = app.data.kin
    top = (kin.gap / 2 + kin.B) * 1e-3 if kin.halves == 2 else 0.0
    f = kin.f
    rim = 0.5 * (f["ring"].r_f + f["ring"].r_f + 2.5 * app.data.gearset.module_mm) * 1e-3

    def samples():
        """Pixel of every sampled point: sun, planets, ring rim, background."""
        # sun: between its root circle and the axis, away from the axis itself
        px = {"sun": _project(client, np.array([[0.5 * f["sun"].r_f * 1e-3, 0.0, top]]))[0]}
        # planets: half way between pin and root circle
        pose = app.frame_state()[2]
        for i in range(kin.N):
            c = pose.centres[i]
            ang = pose.psi[i] + 0.5 * math.pi
            p = (c + 0.55 * f["planet"].r_f * np.array([math.cos(ang), math.sin(ang)])) * 1e-3
            px[f"planet {i}"] = _project(client, np.array([[p[0], p[1], top]]))[0]
        # ring rim
        for ang in (0.3, 2.0, 4.0):
            px[f"ring at {ang} rad"] = _project(client, np.array([[rim * math.cos(ang), rim * math.sin(ang), top]]))[0]
        px["background"] = np.array([W // 2, H - 33])
        return px

    covered = _covered(page, samples())
    assert not covered, f"sample points not on the 3D canvas (pixel, topmost element): {covered}"

    def problems(img):
        out = []
        for name, px in samples().items():
            r, g, b = _patch(img, px)
            if name == "sun" and not (r > b + 60 and r > g):
                out.append(f"sun not orange {_rgb((r, g, b))}")
            elif name.startswith("planet") and not (b > r + 25 and b > g):
                out.append(f"{name} not blue {_rgb((r, g, b))}")
            elif name.startswith("ring") and not (max(r, g, b) - min(r, g, b) < 40 and 40 < r < 225):
                out.append(f"{name} not grey {_rgb((r, g, b))}")
        # background corner: white
        corner = img[H - 40:H - 25, W // 2 - 10:W // 2 + 10].reshape(-1, 3).mean(axis=0)
        if not corner.min() > 200:
            out.append(f"background not white {_rgb(corner)}")
        return out

    _wait_for_picture(page, problems, "sun orange, planets blue, ring grey and background white", tmp_path)


@pytest.mark.browser
def test_two_frames_apart_differ(session):
    app, page, client = session
    _play(app, page)
    f0 = app.frames
    canvas = (slice(80, H - 80), slice(W // 2 - 200, W // 2 + 200))
    a = _screenshot(page)
    fa = app.frames

    def moved():
        if app.frames <= fa + 10:           # the server has sent fewer than 10 frames since the first screenshot
            return False
        b = _screenshot(page)
        return np.abs(a[canvas] - b[canvas]).mean() > 0.5

    _wait_for(moved, "the scene to move between two screenshots (10 frames sent apart) while playing", poll=0.5)
    assert app.frames > f0 + 10


@pytest.mark.browser
def test_choosing_a_variant_in_the_gui_changes_the_server_selection(session):
    app, page, client = session
    start = app.selected
    assert start == 0
    _wait_for_gui_in_sync(page, app, "choosing speed_rpm 11600 in the dropdown")
    dd = app.factor_dd["speed_rpm"]
    page.locator(f'[id="{dd._impl.uuid}"]').click()
    page.get_by_role("option", name="11600").click()
    _wait_for(lambda: app.selected == 2, "the server to select variant 2 after speed_rpm 11600 was chosen",
              lambda: f"server still on variant {app.selected}")
    assert app.data.series is not None and app.source.row(2)["speed_rpm"] == 11600.0
    # the row box selects too
    _type_row(page, app, 3)
    _wait_for(lambda: app.selected == 3, "the server to select variant 3 after row 3 was typed",
              lambda: f"server still on variant {app.selected}")
    # a variant without a stored series (row 1) is integrated on demand in the background
    _type_row(page, app, 1)
    _wait_for(lambda: app.selected == 1 and app.data.series is not None,
              "the on-demand series of variant 1 (typed in the row box)",
              lambda: f"server on variant {app.selected}: {app.data.status}", poll=0.25)
    assert "on demand" in app.data.status


@pytest.mark.browser
def test_high_force_mesh_colour_differs_from_low_force_mesh(session, tmp_path):
    app, page, client = session
    _type_row(page, app, 2)
    _wait_for(lambda: app.selected == 2 and app.data.series is not None,
              "the server to select variant 2 (typed in the row box) with its stored series",
              lambda: f"server on variant {app.selected}: {app.data.status}")
    _pause(app, page)
    d = app.data
    names = list(d.model.mesh_names)
    right = [k for k, n in enumerate(names) if n.endswith("R")]       # the half seen from +z
    kv = d.series["kv"][:, right]
    k = int(np.argmax(kv.max(axis=1) - kv.min(axis=1)))
    hi, lo = right[int(np.argmax(kv[k]))], right[int(np.argmin(kv[k]))]
    ts = d.series["t_s"]
    assert d.series["kv"][k, hi] - d.series["kv"][k, lo] > 0.2
    kin = d.kin
    from herringbone.viewer.animation import MARKER_PROTRUSION_MM

    z_top = (kin.gap / 2 + kin.B + MARKER_PROTRUSION_MM) * 1e-3

    def show():
        """Draw sample k (paused); the frame count, marker centres and colours sent."""
        with app.lock:
            app.sim_t = float(ts[k] - ts[0])
            app.render()
            return app.frames, app.last_centres.copy(), app.last_colors.astype(float)

    shown = [show()]
    px = {m: _project(client, np.array([[shown[0][1][m, 0], shown[0][1][m, 1], z_top]]))[0] for m in (hi, lo)}
    covered = _covered(page, {names[m]: px[m] for m in (hi, lo)})
    assert not covered, f"marker pixels not on the 3D canvas (pixel, topmost element): {covered}"

    def problems(img):
        if app.frames != shown[0][0]:
            # the animation loop drew one more frame after the pause: send sample k again
            shown[0] = show()
            return ["a frame other than sample k was sent after the pause"]
        _, centres, exp = shown[0]
        col = {}
        for m in (hi, lo):
            col[m] = _patch(img, _project(client, np.array([[centres[m, 0], centres[m, 1], z_top]]))[0], r=1)
        out = []
        dist = float(np.linalg.norm(col[hi] - col[lo]))
        if not dist > 40.0:
            out.append(f"{names[hi]} {_rgb(col[hi])} and {names[lo]} {_rgb(col[lo])} differ by {dist:.1f} only")
        # each drawn colour is nearer its own colormap colour than the other mesh's
        for m, other in ((hi, lo), (lo, hi)):
            if not np.linalg.norm(col[m] - exp[m]) < np.linalg.norm(col[m] - exp[other]):
                out.append(f"{names[m]} drawn {_rgb(col[m])} is not nearer its colour {_rgb(exp[m])} "
                           f"than {_rgb(exp[other])}")
        return out

    img = _wait_for_picture(page, problems, f"the markers of {names[hi]} (high force) and {names[lo]} (low force) "
                                            "in their own colormap colours", tmp_path)
    if os.environ.get("VIEWER_DEBUG_PNG"):
        import matplotlib.pyplot as plt

        centres = shown[0][1]
        plt.imshow(img.astype(np.uint8))
        for m in (hi, lo):
            px = _project(client, np.array([[centres[m, 0], centres[m, 1], z_top]]))[0]
            plt.plot(px[0], px[1], "r+")
        plt.savefig(os.environ["VIEWER_DEBUG_PNG"], dpi=150)
        np.save(os.environ["VIEWER_DEBUG_PNG"] + ".npy", img)
        print("PROJ", [_project(client, np.array([[centres[m, 0], centres[m, 1], z_top]]))[0] for m in (hi, lo)],
              _project(client, np.array([[0, 0, 0.04]])), client.camera.fov, client.camera.aspect, client.camera.wxyz,
              client.camera.position)


@pytest.mark.browser
def test_pair_is_drawn_pinion_and_gear_with_markers_in_their_force_colours(chromium, tmp_path):
    """`view pair_helical` (stagger 0.5): the pinion is drawn orange on the axis, the gear blue at the
    centre distance, the background white around them, and once the on-demand series is in, the marker
    of the visible (R) half-mesh is drawn in the colormap colour of its Kv, not the no-data grey."""
    from herringbone.viewer.animation import MARKER_PROTRUSION_MM
    from herringbone.viewer.app import NO_DATA_RGB, ViewerApp, source_from_gearset
    from herringbone.viewer.cli import free_port

    app = ViewerApp(source_from_gearset("pair_helical", {"stagger": 0.5}), port=free_port("127.0.0.1", 8491),
                    fps=10.0)
    page = None
    try:
        kin = app.data.kin
        assert app.data.gearset.topology == "pair" and kin.N == 1
        mid = (0.5 * kin.a * 1e-3, 0.0, 0.0)
        position = (mid[0], 0.0, CAMERA_POSITION[2])
        page = chromium.new_page(viewport={"width": W, "height": H})
        page.set_default_timeout(LIMIT_S * 1000)
        page.goto(app.url)
        _wait_for(app.server.get_clients, "the page to connect to the viser server")
        client = next(iter(app.server.get_clients().values()))
        client.camera.position = position
        client.camera.look_at = mid
        client.camera.up_direction = (0.0, 1.0, 0.0)
        t_set = time.time()
        _wait_for(lambda: _camera_reported(client, t_set, position, mid),
                  "the page to report the test's camera (top view of the pair, +y up)")
        _wait_for(lambda: app.data.series is not None or app.data.status.startswith("integration failed"),
                  "the on-demand series of the pair", lambda: app.data.status, poll=0.25)
        assert app.data.series is not None, app.data.status
        _pause(app, page)
        f = kin.f
        top = (kin.gap / 2 + kin.B) * 1e-3
        z_marker = top + MARKER_PROTRUSION_MM * 1e-3
        names = list(app.data.model.mesh_names)
        r_half = names.index("R")

        def show():
            """Draw the current sample (paused); the frame count, pose, marker centre and colour sent."""
            with app.lock:
                app.render()
                pose = app.frame_state()[2]
                return app.frames, pose, app.last_centres[r_half].copy(), app.last_colors[r_half].astype(float)

        shown = [show()]

        def samples(pose, marker):
            px = {"pinion": _project(client, np.array([[0.5 * f["sun"].r_f * 1e-3, 0.0, top]]))[0]}
            c = pose.centres[0]
            p = (c + 0.55 * f["planet"].r_f * np.array([0.0, 1.0])) * 1e-3
            px["gear"] = _project(client, np.array([[p[0], p[1], top]]))[0]
            px["background"] = _project(client, np.array([[mid[0], -1.15 * f["planet"].r_a * 1e-3, 0.0]]))[0]
            px["marker R"] = _project(client, np.array([[marker[0], marker[1], z_marker]]))[0]
            return px

        covered = _covered(page, samples(shown[0][1], shown[0][2]))
        assert not covered, f"sample points not on the 3D canvas (pixel, topmost element): {covered}"

        def problems(img):
            if app.frames != shown[0][0]:
                shown[0] = show()
                return ["a frame other than the paused one was sent after the pause"]
            _, pose, marker, expected = shown[0]
            out = []
            for name, px in samples(pose, marker).items():
                rgb = _patch(img, px, r=1 if name.startswith("marker") else 2)
                r, g, b = rgb
                if name == "pinion" and not (r > b + 60 and r > g):
                    out.append(f"pinion not orange {_rgb(rgb)}")
                elif name == "gear" and not (b > r + 25 and b > g):
                    out.append(f"gear not blue {_rgb(rgb)}")
                elif name == "background" and not min(rgb) > 200:
                    out.append(f"background not white {_rgb(rgb)}")
                elif name == "marker R" and not (np.linalg.norm(rgb - expected)
                                                  < np.linalg.norm(rgb - np.array(NO_DATA_RGB, float))):
                    out.append(f"marker R drawn {_rgb(rgb)} is not nearer its Kv colour {_rgb(expected)} "
                               f"than the no-data grey {NO_DATA_RGB}")
            return out

        _wait_for_picture(page, problems, "pinion orange, gear blue, background white and the R marker in its "
                                          "Kv colour", tmp_path)
    finally:
        if page is not None:
            page.close()
        app.stop()


def _orange(img) -> np.ndarray:
    """Sun-orange pixels: red well above green and green well above blue (viridis yellow, a bearing
    disc's colour, has green near red; the planets are blue, the carrier and ring grey)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > g + 40) & (g > b + 30) & (r > 120)


@pytest.mark.browser
def test_translational_sun_centre_is_drawn_moved_by_the_magnified_translation(chromium, tmp_path):
    """`view paper2016 --set model=translational` with a 20 um tangential error on pin 1 (the floating
    sun orbits): the viewer integrates it on demand, and at the sample where the sun is farthest from
    its axis the sun's drawn centre (the centroid of its orange pixels, seen from +z) is on the axis with
    magnification 0 and, with magnification M, displaced by the projection of M x (sun_x, sun_y) of the
    integrated series turned from the carrier frame to the world by the carrier angle (what the server
    sends, to 1e-9, and what the page draws, to 1.5 px or 10 %); the bearing discs are coloured by their
    loads at that sample."""
    from herringbone.integrate.translational_series import TRANSLATION_PREFIX
    from herringbone.viewer.animation import bearing_colors
    from herringbone.viewer.app import ViewerApp, source_from_gearset
    from herringbone.viewer.cli import free_port

    src = source_from_gearset("paper2016", {"model": "translational",
                                            "planet_pin_error_tangential_um": [20.0, 0.0, 0.0]})
    app = ViewerApp(src, port=free_port("127.0.0.1", 8511), fps=10.0)
    page = None
    try:
        kin = app.data.kin
        assert kin.coords is not None
        position = (0.0, 0.0, 0.2)
        page = chromium.new_page(viewport={"width": W, "height": H})
        page.set_default_timeout(LIMIT_S * 1000)
        page.goto(app.url)
        _wait_for(app.server.get_clients, "the page to connect to the viser server")
        client = next(iter(app.server.get_clients().values()))
        t_set = time.time()           # before the camera is set: a report, however quick, comes after it
        client.camera.position = position
        client.camera.look_at = (0.0, 0.0, 0.0)
        client.camera.up_direction = (0.0, 1.0, 0.0)
        _wait_for(lambda: _camera_reported(client, t_set, position), "the page to report the test's camera "
                  "(top view of the sun, +y up)",
                  lambda: f"last report: position {client.camera.position}, look_at {client.camera.look_at}, "
                          f"image {client.camera.image_width}x{client.camera.image_height}")
        _wait_for(lambda: app.data.series is not None or app.data.status.startswith("integration failed"),
                  "the on-demand series of the translational set", lambda: app.data.status, poll=0.25)
        d = app.data
        assert d.series is not None, d.status
        assert d.bearing_bodies == ("carrier", "p1", "p2", "p3")     # the sun floats: no sun bearing
        _pause(app, page)
        ts = d.series["t_s"]
        xs, ys = d.series[TRANSLATION_PREFIX + "sun_x"], d.series[TRANSLATION_PREFIX + "sun_y"]
        k = int(np.argmax(np.hypot(xs, ys)))
        assert np.hypot(xs[k], ys[k]) > 10.0                          # um: the orbit of the pin error
        top = (kin.gap / 2 + kin.B) * 1e-3
        M = 250.0

        def show(mag):
            """Draw sample k with magnification mag (paused); the frame count and the sun's sent position."""
            with app.lock:
                app.magnification = mag
                app.sim_t = float(ts[k] - ts[0])
                app.render()
                return app.frames, np.array(app._handles["sun_R"].position, dtype=float)

        ang = kin.w_c * float(ts[k])
        axis = _project(client, np.array([[0.0, 0.0, top]]))[0]
        sun_px = float(np.linalg.norm(_project(client, np.array([[kin.f["sun"].r_a * 1e-3, 0.0, top]]))[0] - axis))
        half = int(1.4 * sun_px) + 40
        win = (slice(int(axis[1]) - half, int(axis[1]) + half), slice(int(axis[0]) - half, int(axis[0]) + half))
        covered = _covered(page, {"sun left": axis - (sun_px, 0), "sun right": axis + (sun_px, 0),
                                  "sun top": axis - (0, sun_px), "sun bottom": axis + (0, sun_px)})
        assert not covered, f"the sun's pixels are not on the 3D canvas: {covered}"
        # the planets and the markers are hidden: nothing then covers the sun seen from +z (with the
        # magnified motion the planets' teeth would overlap it), so its orange pixels are the whole sun
        with app.lock:
            for name, h in app._handles.items():
                if name.startswith("planet_") or name == "markers":
                    h.visible = False
        for mag in (0.0, M):
            shown = [show(mag)]
            # the expectation, from the series alone: mag x the translation, turned by the carrier angle
            off = mag * 1e-6 * np.array([math.cos(ang) * xs[k] - math.sin(ang) * ys[k],
                                         math.sin(ang) * xs[k] + math.cos(ang) * ys[k]])
            np.testing.assert_allclose(shown[0][1][:2], off, rtol=1e-9, atol=1e-12)
            want = _project(client, np.array([[off[0], off[1], top]]))[0] - axis
            if mag:
                assert np.linalg.norm(off) > 2.5e-3                   # m: a displacement to be seen
                assert np.linalg.norm(want) > 8.0                      # px: a shift to be measured
                np.testing.assert_array_equal(app.last_bearing_colors,
                                              bearing_colors(d.bearing_forces(k), d.bearing_scale_n))
            tol = max(1.5, 0.1 * float(np.linalg.norm(want)))

            def problems(img, want=want, tol=tol, mag=mag, shown=shown):
                if app.frames != shown[0][0]:
                    shown[0] = show(mag)
                    return ["a frame other than sample k was sent after the pause"]
                mask = _orange(img)[win]
                if mask.sum() < 0.8 * math.pi * sun_px ** 2:
                    return [f"only {int(mask.sum())} sun-orange pixels (sun radius {sun_px:.0f} px)"]
                # the centroid of a whole gear is its centre, whatever its rotation
                rows, cols = np.nonzero(mask)
                got = np.array([cols.mean() - half, rows.mean() - half]) + np.array(
                    [int(axis[0]) - axis[0], int(axis[1]) - axis[1]])
                err = float(np.linalg.norm(got - want))
                if err > tol:
                    return [f"magnification {mag:g}: sun drawn at {np.round(got, 1)} px from the axis, expected "
                            f"{np.round(want, 1)} ({err:.1f} px off, tolerance {tol:.1f} px)"]
                return []

            _wait_for_picture(page, problems, f"the sun at M x its translation from the axis (M = {mag:g})",
                              tmp_path)
    finally:
        if page is not None:
            page.close()
        app.stop()


class _HoldingProxy:
    """A TCP relay between the page and the viser server on 127.0.0.1 that can hold back what the server
    sends: while held, the server's bytes are kept in order and delivered on release, as a page that
    falls behind receives its updates late. (The viser page's websocket lives in a web worker, which
    Playwright's websocket routing does not reach.)"""

    def __init__(self, upstream_port: int):
        import socket
        import threading

        self.upstream = upstream_port
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.lock = threading.Lock()
        self.holding = False
        self.held: list[tuple[object, bytes]] = []
        self.held_bytes = 0
        self.closed = False
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        import socket
        import threading

        while not self.closed:
            try:
                page_side, _ = self.listener.accept()
            except OSError:
                return
            server_side = socket.create_connection(("127.0.0.1", self.upstream))
            threading.Thread(target=self._relay, args=(page_side, server_side, False), daemon=True).start()
            threading.Thread(target=self._relay, args=(server_side, page_side, True), daemon=True).start()

    def _relay(self, src, dst, from_server: bool):
        try:
            while True:
                data = src.recv(65536)
                if not data:
                    break
                with self.lock:
                    if from_server and self.holding:
                        self.held.append((dst, data))
                        self.held_bytes += len(data)
                        continue
                dst.sendall(data)
        except OSError:
            pass
        finally:
            for sock in (src, dst):
                try:
                    sock.close()
                except OSError:
                    pass

    def hold(self):
        with self.lock:
            self.holding = True

    def release(self):
        with self.lock:
            for dst, data in self.held:
                try:
                    dst.sendall(data)
                except OSError:
                    pass
            self.held.clear()
            self.holding = False

    def close(self):
        self.closed = True
        self.listener.close()


@pytest.mark.browser
def test_a_late_row_update_does_not_overwrite_a_typed_row(results_dir, chromium):
    """The server's update of the row box is held back on its way to the page (a TCP relay between them)
    while the user types another row, then delivered: the page ends showing the row the server selected,
    the typed one, not the late value. Before, the late update stayed in the box and the server, which
    already held the typed row, sent nothing after it."""
    from herringbone.viewer.app import ViewerApp, source_from_dir
    from herringbone.viewer.cli import free_port

    # no animation and no kernel warm-up: only the GUI's messages go through the relay
    app = ViewerApp(source_from_dir(results_dir), port=free_port("127.0.0.1", 8511), start_loop=False,
                    warm_up=False)
    proxy = _HoldingProxy(app.port)
    page = chromium.new_page(viewport={"width": W, "height": H})
    try:
        page.set_default_timeout(LIMIT_S * 1000)
        page.goto(f"http://127.0.0.1:{proxy.port}")
        _wait_for(app.server.get_clients, "the page to connect to the viser server through the relay")
        box = page.locator(f'[id="{app.row_input._impl.uuid}"]')
        start = app.selected
        assert start not in (2, 3)
        _wait_for(lambda: box.input_value() == str(start), f"the page to show the opening row {start}")
        proxy.hold()
        app.select(2)                           # the server's update of the row box: held back
        _wait_for(lambda: proxy.held_bytes > 0, "the server to send the page its selection of row 2")
        assert box.input_value() == str(start)  # the page has not seen it
        box.fill("3")
        box.press("Enter")
        _wait_for(lambda: app.selected == 3, "the server to select the typed row 3",
                  lambda: f"server on variant {app.selected}")
        proxy.release()                         # row 2 arrives now, after the typed 3
        marker = "late-update marker: every earlier update has been applied"
        app.status_md.content = marker
        _wait_for(lambda: page.get_by_text(marker).count() > 0, "the page to show a text sent after the held updates")
        assert box.input_value() == str(app.selected) == "3", (
            f"the page's row box shows {box.input_value()}, the server holds {app.selected}")
    finally:
        page.close()
        proxy.close()
        app.stop()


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
