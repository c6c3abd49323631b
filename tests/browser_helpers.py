"""What the browser tests share: Debian's headless Chromium driven by Playwright, waits for conditions
(never for a time), screenshots, and the projection of world points to pixels with the page's camera.

Chromium comes from ``.ci/install-browser`` (apt). In CI (``CI`` set) a missing browser or Playwright
fails the tests that need it; elsewhere they are skipped.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
FLAGS = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]
W, H = 1200, 600       # wide enough that the GUI panel (right) and notifications (left) clear the gear set


def need_browser():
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


# Every wait below is for a condition: the page connected, reported the test's camera, shows the server's
# GUI state, draws the picture a test asserts on. LIMIT_S only ends a wait on a truly broken page; no
# test asserts that anything was fast, a slower host only makes them take longer.
LIMIT_S = 300.0
CAMERA_POSITION = (0.0, 0.0, 0.75)          # on the axis, looking down -z at the origin, +y up in the image


def wait_for(cond, what, detail=None, poll=0.2, limit=LIMIT_S):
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


def camera_reported(client, t_set: float, position=CAMERA_POSITION, look_at=(0.0, 0.0, 0.0)) -> bool:
    """The page has sent back the camera the test set (after t_set), for a W x H canvas."""
    cam = client.camera
    if cam.update_timestamp <= t_set or (cam.image_width, cam.image_height) != (W, H):
        return False
    if not (np.allclose(cam.position, position, atol=1e-3) and np.allclose(cam.look_at, look_at, atol=1e-3)):
        return False
    c = np.asarray(look_at, dtype=float)
    o, up = project(client, np.array([c, c + (0.0, 0.1, 0.0)]))
    return bool(np.allclose(o, (W / 2, H / 2), atol=1.0) and abs(up[0] - o[0]) < 1.0 and up[1] < o[1] - 20)


def screenshot(page) -> np.ndarray:
    from io import BytesIO

    from matplotlib.image import imread

    return (imread(BytesIO(page.screenshot()), format="png")[..., :3] * 255).astype(int)


def wait_for_picture(page, problems_of, what, save_dir: Path) -> np.ndarray:
    """Screenshots until problems_of(img) lists nothing wrong; that screenshot is returned.

    The browser draws in its own time (SwiftShader, a few frames per second, later on a busy host):
    the test waits for the picture it checks rather than for a time; a picture still wrong after
    LIMIT_S fails with what is wrong in it and the last screenshot saved."""
    deadline = time.monotonic() + LIMIT_S
    while True:
        img = screenshot(page)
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


def project(client, pts_m: np.ndarray) -> np.ndarray:
    """Pixel (col, row) of world points with the client's camera (OpenCV convention, vertical fov)."""
    w, x, y, z = client.camera.wxyz
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    pc = (np.asarray(pts_m) - client.camera.position) @ R
    f = 0.5 * H / math.tan(0.5 * client.camera.fov)
    return np.stack([0.5 * W + f * pc[:, 0] / pc[:, 2], 0.5 * H + f * pc[:, 1] / pc[:, 2]], axis=1)


def pixel_mean(img, px, r=2):
    c, rr = int(round(px[0])), int(round(px[1]))
    return img[rr - r: rr + r + 1, c - r: c + r + 1].reshape(-1, 3).mean(axis=0)


def as_rgb(c) -> tuple:
    return tuple(int(round(float(v))) for v in c)


def not_on_canvas(page, points: dict) -> dict:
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


def pause(app, page):
    if app.playing:
        page.get_by_role("button", name="Pause", exact=True).click()
        wait_for(lambda: not app.playing, "the server to pause after a click on Pause")


def play(app, page):
    if not app.playing:
        page.get_by_role("button", name="Play", exact=True).click()
        wait_for(lambda: app.playing, "the server to play after a click on Play")
