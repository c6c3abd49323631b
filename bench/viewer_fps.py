"""Scene updates per second of the viewer for an N = 3 set (target >= 30).

One update is what the animation loop sends per frame: the transforms of the sun halves, the planet
batches and the carrier, and the positions, orientations, sizes and colours of the 4N mesh markers,
in one ``server.atomic()`` block, plus the Kv plot a few times a second. Measured by calling
:meth:`ViewerApp.render` back to back, with no client and with a headless Chromium connected
(``--browser``; the browser draws fewer frames than it receives under SwiftShader).

    python bench/viewer_fps.py [DIR] [--seconds 5] [--browser]
"""

from __future__ import annotations

import argparse
import time


def measure(app, seconds: float) -> float:
    app.playing = False
    n, t0 = 0, time.perf_counter()
    T = app.data.model.T_m
    while time.perf_counter() - t0 < seconds:
        app.sim_t += 0.02 * T
        app.render()
        n += 1
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", nargs="?", help="a results directory (default: paper2016 integrated on demand)")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--browser", action="store_true", help="also measure with headless Chromium connected")
    ap.add_argument("--port", type=int, default=8190)
    args = ap.parse_args()

    from herringbone.viewer.app import ViewerApp, source_from_dir, source_from_gearset
    from herringbone.viewer.cli import free_port

    src = source_from_dir(args.dir) if args.dir else source_from_gearset("paper2016")
    app = ViewerApp(src, port=free_port("127.0.0.1", args.port), start_loop=False)
    if args.dir:
        stored = src.results.time_series_variants()
        if stored:
            app.select(stored[0])
    t0 = time.time()
    while app.data.series is None:
        if time.time() - t0 > 300:
            raise SystemExit("no time series after 300 s")
        time.sleep(0.2)
    print(f"N = {app.data.gearset.n_planets}, {app.data.model.n_meshes} half-meshes, variant {app.selected}")
    measure(app, 1.0)                                     # warm-up
    fps = measure(app, args.seconds)
    print(f"scene updates per second, no client:       {fps:7.1f}")
    if args.browser:
        from playwright.sync_api import sync_playwright

        flags = ["--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--no-first-run"]
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path="/usr/bin/chromium", args=flags)
            page = browser.new_page(viewport={"width": 900, "height": 600})
            page.goto(app.url)
            while not app.server.get_clients():
                time.sleep(0.2)
            page.wait_for_selector("canvas", timeout=120_000)
            time.sleep(3.0)
            fps_b = measure(app, args.seconds)
            drawn = page.evaluate("""() => new Promise(r => { let n = 0; const t0 = performance.now();
                function f() { n++; if (performance.now() - t0 < 3000) requestAnimationFrame(f);
                               else r(n / 3); } requestAnimationFrame(f); })""")
            print(f"scene updates per second, Chromium client: {fps_b:7.1f}")
            print(f"frames per second drawn by the browser:    {drawn:7.1f}  (SwiftShader, software WebGL)")
            browser.close()
    app.stop()
    print("target: >= 30 scene updates per second:", "met" if fps >= 30 else "NOT met")


if __name__ == "__main__":
    main()
