"""The viewer's other topologies and models in a real headless Chromium: the pair drawn pinion and gear
with its mesh markers in their force colours, and the translational set's sun drawn moved by its
magnified translation with the bearings coloured by their loads. (A file of its own so that the test
suite's two workers share the browser tests.)"""

from __future__ import annotations

import math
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
    project,
    wait_for,
    wait_for_picture,
)

pytestmark = pytest.mark.slow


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
        wait_for(app.server.get_clients, "the page to connect to the viser server")
        client = next(iter(app.server.get_clients().values()))
        client.camera.position = position
        client.camera.look_at = mid
        client.camera.up_direction = (0.0, 1.0, 0.0)
        t_set = time.time()
        wait_for(lambda: camera_reported(client, t_set, position, mid),
                  "the page to report the test's camera (top view of the pair, +y up)")
        wait_for(lambda: app.data.series is not None or app.data.status.startswith("integration failed"),
                  "the on-demand series of the pair", lambda: app.data.status, poll=0.25)
        assert app.data.series is not None, app.data.status
        pause(app, page)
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
            px = {"pinion": project(client, np.array([[0.5 * f["sun"].r_f * 1e-3, 0.0, top]]))[0]}
            c = pose.centres[0]
            p = (c + 0.55 * f["planet"].r_f * np.array([0.0, 1.0])) * 1e-3
            px["gear"] = project(client, np.array([[p[0], p[1], top]]))[0]
            px["background"] = project(client, np.array([[mid[0], -1.15 * f["planet"].r_a * 1e-3, 0.0]]))[0]
            px["marker R"] = project(client, np.array([[marker[0], marker[1], z_marker]]))[0]
            return px

        covered = not_on_canvas(page, samples(shown[0][1], shown[0][2]))
        assert not covered, f"sample points not on the 3D canvas (pixel, topmost element): {covered}"

        def problems(img):
            if app.frames != shown[0][0]:
                shown[0] = show()
                return ["a frame other than the paused one was sent after the pause"]
            _, pose, marker, expected = shown[0]
            out = []
            for name, px in samples(pose, marker).items():
                rgb = pixel_mean(img, px, r=1 if name.startswith("marker") else 2)
                r, g, b = rgb
                if name == "pinion" and not (r > b + 60 and r > g):
                    out.append(f"pinion not orange {as_rgb(rgb)}")
                elif name == "gear" and not (b > r + 25 and b > g):
                    out.append(f"gear not blue {as_rgb(rgb)}")
                elif name == "background" and not min(rgb) > 200:
                    out.append(f"background not white {as_rgb(rgb)}")
                elif name == "marker R" and not (np.linalg.norm(rgb - expected)
                                                  < np.linalg.norm(rgb - np.array(NO_DATA_RGB, float))):
                    out.append(f"marker R drawn {as_rgb(rgb)} is not nearer its Kv colour {as_rgb(expected)} "
                               f"than the no-data grey {NO_DATA_RGB}")
            return out

        wait_for_picture(page, problems, "pinion orange, gear blue, background white and the R marker in its "
                                          "Kv colour", tmp_path)
    finally:
        if page is not None:
            page.close()
        app.stop()


def _orange(img) -> np.ndarray:
    """Sun-orange pixels, by hue rather than by level: red above green above blue, red well above blue
    and green nearer blue than red, however bright the page's lighting draws it (a pale sun is still
    orange). Viridis yellow, a bearing disc's colour, has green near red; the planets are blue, the
    carrier and ring grey."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return (r > g) & (g > b) & (r - b > 40) & (r - g > 0.3 * (r - b)) & (r > 120)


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
        wait_for(app.server.get_clients, "the page to connect to the viser server")
        client = next(iter(app.server.get_clients().values()))
        def set_camera():
            """The test's camera (top view of the sun, +y up), set and reported back by the page."""
            t_set = time.time()       # before the camera is set: a report, however quick, comes after it
            client.camera.position = position
            client.camera.look_at = (0.0, 0.0, 0.0)
            client.camera.up_direction = (0.0, 1.0, 0.0)
            wait_for(lambda: camera_reported(client, t_set, position), "the page to report the test's camera "
                     "(top view of the sun, +y up)",
                     lambda: f"last report: position {client.camera.position}, look_at {client.camera.look_at}, "
                             f"image {client.camera.image_width}x{client.camera.image_height}")

        wait_for(lambda: app.data.series is not None or app.data.status.startswith("integration failed"),
                  "the on-demand series of the translational set", lambda: app.data.status, poll=0.25)
        # after the variant is loaded: loading it sets the server's initial camera, which a page that
        # is still starting may take as its own
        set_camera()
        d = app.data
        assert d.series is not None, d.status
        assert d.bearing_bodies == ("carrier", "p1", "p2", "p3")     # the sun floats: no sun bearing
        pause(app, page)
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
        axis = project(client, np.array([[0.0, 0.0, top]]))[0]
        sun_px = float(np.linalg.norm(project(client, np.array([[kin.f["sun"].r_a * 1e-3, 0.0, top]]))[0] - axis))
        half = int(1.4 * sun_px) + 40
        win = (slice(int(axis[1]) - half, int(axis[1]) + half), slice(int(axis[0]) - half, int(axis[0]) + half))
        covered = not_on_canvas(page, {"sun left": axis - (sun_px, 0), "sun right": axis + (sun_px, 0),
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
            want = project(client, np.array([[off[0], off[1], top]]))[0] - axis
            if mag:
                assert np.linalg.norm(off) > 2.5e-3                   # m: a displacement to be seen
                assert np.linalg.norm(want) > 8.0                      # px: a shift to be measured
                np.testing.assert_array_equal(app.last_bearing_colors,
                                              bearing_colors(d.bearing_forces(k), d.bearing_scale_n))
            tol = max(1.5, 0.1 * float(np.linalg.norm(want)))

            def problems(img, want=want, tol=tol, mag=mag, shown=shown):
                if not np.allclose(client.camera.position, position, atol=1e-3):
                    set_camera()
                    return [f"the page's camera moved to {client.camera.position}; set again"]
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

            wait_for_picture(page, problems, f"the sun at M x its translation from the axis (M = {mag:g})",
                              tmp_path)
    finally:
        if page is not None:
            page.close()
        app.stop()
