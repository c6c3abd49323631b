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

import numpy as np
import pytest
from browser_helpers import (
    CAMERA_POSITION,
    LIMIT_S,
    H,
    W,
    as_rgb,
    camera_reported,
    not_on_canvas,
    pause,
    pixel_mean,
    play,
    project,
    screenshot,
    wait_for,
    wait_for_picture,
)

pytestmark = pytest.mark.slow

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
def session(results_dir, chromium):
    from herringbone.viewer.app import ViewerApp, source_from_dir
    from herringbone.viewer.cli import free_port

    # 10 scene updates/s: SwiftShader draws only a few, a backlog would only slow the GUI down
    app = ViewerApp(source_from_dir(results_dir), port=free_port("127.0.0.1", 8471), fps=10.0)
    page = chromium.new_page(viewport={"width": W, "height": H})
    page.set_default_timeout(LIMIT_S * 1000)
    page.goto(app.url)
    wait_for(app.server.get_clients, "the page to connect to the viser server")
    client = next(iter(app.server.get_clients().values()))
    client.camera.position = CAMERA_POSITION
    client.camera.look_at = (0.0, 0.0, 0.0)
    client.camera.up_direction = (0.0, 1.0, 0.0)
    t_set = time.time()
    wait_for(lambda: camera_reported(client, t_set), "the page to report the test's camera (top view, +y up)",
              lambda: f"last report: position {client.camera.position}, look_at {client.camera.look_at}, "
                      f"wxyz {client.camera.wxyz}, image {client.camera.image_width}x{client.camera.image_height}")
    page.wait_for_selector("canvas")
    yield app, page, client
    page.close()
    app.stop()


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
    wait_for(lambda: (lambda s: s[0] == s[1])(_gui_state(page, app)),
              f"the page to show the server's row and factor values before {before}",
              lambda: "page shows {}, server holds {}".format(*_gui_state(page, app)))


def _type_row(page, app, i: int):
    _wait_for_gui_in_sync(page, app, f"typing row {i}")
    box = page.locator(f'[id="{app.row_input._impl.uuid}"]')
    box.fill(str(i))
    box.press("Enter")


# The relay test runs before the module's session page opens (tests run in file order): that page
# keeps drawing its scene in software GL and takes the cores from any other page of the browser
# (measured: a second page's websocket connected after 14-48 s beside it, 1.5-3.5 s alone).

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
        wait_for(app.server.get_clients, "the page to connect to the viser server through the relay")
        box = page.locator(f'[id="{app.row_input._impl.uuid}"]')
        start = app.selected
        assert start not in (2, 3)
        wait_for(lambda: box.input_value() == str(start), f"the page to show the opening row {start}")
        proxy.hold()
        app.select(2)                           # the server's update of the row box: held back
        wait_for(lambda: proxy.held_bytes > 0, "the server to send the page its selection of row 2")
        assert box.input_value() == str(start)  # the page has not seen it
        box.fill("3")
        box.press("Enter")
        wait_for(lambda: app.selected == 3, "the server to select the typed row 3",
                  lambda: f"server on variant {app.selected}")
        proxy.release()                         # row 2 arrives now, after the typed 3
        marker = "late-update marker: every earlier update has been applied"
        app.status_md.content = marker
        wait_for(lambda: page.get_by_text(marker).count() > 0, "the page to show a text sent after the held updates")
        assert box.input_value() == str(app.selected) == "3", (
            f"the page's row box shows {box.input_value()}, the server holds {app.selected}")
    finally:
        page.close()
        proxy.close()
        app.stop()


@pytest.mark.browser
def test_page_loads_and_gears_are_drawn_where_they_are(session, tmp_path):
    app, page, client = session
    assert "viser" in page.title().lower() or page.locator("canvas").count() >= 1
    pause(app, page)
    kin = app.data.kin
    top = (kin.gap / 2 + kin.B) * 1e-3 if kin.halves == 2 else 0.0
    f = kin.f
    rim = 0.5 * (f["ring"].r_f + f["ring"].r_f + 2.5 * app.data.gearset.module_mm) * 1e-3

    def samples():
        """Pixel of every sampled point: sun, planets, ring rim, background."""
        # sun: between its root circle and the axis, away from the axis itself
        px = {"sun": project(client, np.array([[0.5 * f["sun"].r_f * 1e-3, 0.0, top]]))[0]}
        # planets: half way between pin and root circle
        pose = app.frame_state()[2]
        for i in range(kin.N):
            c = pose.centres[i]
            ang = pose.psi[i] + 0.5 * math.pi
            p = (c + 0.55 * f["planet"].r_f * np.array([math.cos(ang), math.sin(ang)])) * 1e-3
            px[f"planet {i}"] = project(client, np.array([[p[0], p[1], top]]))[0]
        # ring rim
        for ang in (0.3, 2.0, 4.0):
            px[f"ring at {ang} rad"] = project(client, np.array([[rim * math.cos(ang), rim * math.sin(ang), top]]))[0]
        px["background"] = np.array([W // 2, H - 33])
        return px

    covered = not_on_canvas(page, samples())
    assert not covered, f"sample points not on the 3D canvas (pixel, topmost element): {covered}"

    def problems(img):
        out = []
        for name, px in samples().items():
            r, g, b = pixel_mean(img, px)
            if name == "sun" and not (r > b + 60 and r > g):
                out.append(f"sun not orange {as_rgb((r, g, b))}")
            elif name.startswith("planet") and not (b > r + 25 and b > g):
                out.append(f"{name} not blue {as_rgb((r, g, b))}")
            elif name.startswith("ring") and not (max(r, g, b) - min(r, g, b) < 40 and 40 < r < 225):
                out.append(f"{name} not grey {as_rgb((r, g, b))}")
        # background corner: white
        corner = img[H - 40:H - 25, W // 2 - 10:W // 2 + 10].reshape(-1, 3).mean(axis=0)
        if not corner.min() > 200:
            out.append(f"background not white {as_rgb(corner)}")
        return out

    wait_for_picture(page, problems, "sun orange, planets blue, ring grey and background white", tmp_path)


@pytest.mark.browser
def test_two_frames_apart_differ(session):
    app, page, client = session
    play(app, page)
    f0 = app.frames
    canvas = (slice(80, H - 80), slice(W // 2 - 200, W // 2 + 200))
    a = screenshot(page)
    fa = app.frames

    def moved():
        if app.frames <= fa + 10:           # the server has sent fewer than 10 frames since the first screenshot
            return False
        b = screenshot(page)
        return np.abs(a[canvas] - b[canvas]).mean() > 0.5

    wait_for(moved, "the scene to move between two screenshots (10 frames sent apart) while playing", poll=0.5)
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
    wait_for(lambda: app.selected == 2, "the server to select variant 2 after speed_rpm 11600 was chosen",
              lambda: f"server still on variant {app.selected}")
    assert app.data.series is not None and app.source.row(2)["speed_rpm"] == 11600.0
    # the row box selects too
    _type_row(page, app, 3)
    wait_for(lambda: app.selected == 3, "the server to select variant 3 after row 3 was typed",
              lambda: f"server still on variant {app.selected}")
    # a variant without a stored series (row 1) is integrated on demand in the background
    _type_row(page, app, 1)
    wait_for(lambda: app.selected == 1 and app.data.series is not None,
              "the on-demand series of variant 1 (typed in the row box)",
              lambda: f"server on variant {app.selected}: {app.data.status}", poll=0.25)
    assert "on demand" in app.data.status


@pytest.mark.browser
def test_high_force_mesh_colour_differs_from_low_force_mesh(session, tmp_path):
    app, page, client = session
    _type_row(page, app, 2)
    wait_for(lambda: app.selected == 2 and app.data.series is not None,
              "the server to select variant 2 (typed in the row box) with its stored series",
              lambda: f"server on variant {app.selected}: {app.data.status}")
    pause(app, page)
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
    px = {m: project(client, np.array([[shown[0][1][m, 0], shown[0][1][m, 1], z_top]]))[0] for m in (hi, lo)}
    covered = not_on_canvas(page, {names[m]: px[m] for m in (hi, lo)})
    assert not covered, f"marker pixels not on the 3D canvas (pixel, topmost element): {covered}"

    def problems(img):
        if app.frames != shown[0][0]:
            # the animation loop drew one more frame after the pause: send sample k again
            shown[0] = show()
            return ["a frame other than sample k was sent after the pause"]
        _, centres, exp = shown[0]
        col = {}
        for m in (hi, lo):
            col[m] = pixel_mean(img, project(client, np.array([[centres[m, 0], centres[m, 1], z_top]]))[0], r=1)
        out = []
        dist = float(np.linalg.norm(col[hi] - col[lo]))
        if not dist > 40.0:
            out.append(f"{names[hi]} {as_rgb(col[hi])} and {names[lo]} {as_rgb(col[lo])} differ by {dist:.1f} only")
        # each drawn colour is nearer its own colormap colour than the other mesh's
        for m, other in ((hi, lo), (lo, hi)):
            if not np.linalg.norm(col[m] - exp[m]) < np.linalg.norm(col[m] - exp[other]):
                out.append(f"{names[m]} drawn {as_rgb(col[m])} is not nearer its colour {as_rgb(exp[m])} "
                           f"than {as_rgb(exp[other])}")
        return out

    img = wait_for_picture(page, problems, f"the markers of {names[hi]} (high force) and {names[lo]} (low force) "
                                            "in their own colormap colours", tmp_path)
    if os.environ.get("VIEWER_DEBUG_PNG"):
        import matplotlib.pyplot as plt

        centres = shown[0][1]
        plt.imshow(img.astype(np.uint8))
        for m in (hi, lo):
            px = project(client, np.array([[centres[m, 0], centres[m, 1], z_top]]))[0]
            plt.plot(px[0], px[1], "r+")
        plt.savefig(os.environ["VIEWER_DEBUG_PNG"], dpi=150)
        np.save(os.environ["VIEWER_DEBUG_PNG"] + ".npy", img)
        print("PROJ", [project(client, np.array([[centres[m, 0], centres[m, 1], z_top]]))[0] for m in (hi, lo)],
              project(client, np.array([[0, 0, 0.04]])), client.camera.fov, client.camera.aspect, client.camera.wxyz,
              client.camera.position)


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
