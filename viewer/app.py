"""The viser server of ``herringbone view``: the animated gear set, its GUI and its plots.

A :class:`Source` is what is viewed: a results directory (a study's variants, their summary rows,
Poincare sections and the stored time series of some) or a single gear set. The variant shown is
chosen by its factor values or its row; a variant without a stored time series is integrated on
demand (one variant, at the study's settings, in the viewer's integration process), the rigid motion
playing meanwhile with grey markers. A planetary set or a pair (``topology: pair``) is drawn.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import herringbone.results.reader as results_mod
from herringbone.errors import InputError
from herringbone.integrate.translational_series import state_from_series
from herringbone.model.assembly import Model, assemble
from herringbone.parameters.gearset import GearSet
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings
from herringbone.study.execute import run_settings_for, variant
from herringbone.study.schema import study_from_mapping
from herringbone.viewer.animation import (
    BEARING_THICKNESS_MM,
    KV_RANGE,
    Kinematics,
    bearing_colors,
    bearing_layout,
    bearing_legend_html,
    legend_html,
    mesh_colors,
    quat_z,
    vibratory_coordinates,
)
from herringbone.viewer.teeth import build, cylinder
from herringbone.viewer.wakeup import StreamWakeup
from herringbone.viewer.worker import OnDemand, submit_integration

BEARING_PREFIX = "bearing_force_n_"

MM = 1e-3                      # scene units are metres
COLORS = {"sun": (214, 140, 64), "planet": (52, 96, 168), "ring": (128, 128, 136),
          "carrier": (84, 84, 96)}
NO_DATA_RGB = (60, 60, 60)
GEOMETRY_KEYS = ("topology", "z_sun", "z_planet", "z_ring", "z_pinion", "z_gear", "n_planets", "planet_angles_deg",
                 "module_mm", "pressure_angle_deg", "helix_angle_deg", "face_width_mm", "addendum_coef", "gap_mm",
                 "halves", "stagger", "gamma_rs")


# -------------------------------------------------------------------------------------------- sources
@dataclass
class Source:
    """What the viewer shows: variants with parameters, optional stored results."""

    title: str
    n_variants: int
    factors: list                    # [(name, [values in table order])]
    summary: object = None           # pandas DataFrame or None
    results: object = None           # herringbone.results.reader.Results or None
    study: object = None             # herringbone.study.schema.Study or None
    single: GearSet | None = None
    decimate: int = 2
    _factor_cols: dict = field(default_factory=dict)

    def gearset(self, i: int) -> tuple[GearSet, RunSettings]:
        if self.single is not None:
            return self.single, RunSettings(record_periods=24)

        gs, cols = variant(self.study, i)
        return gs, run_settings_for(self.study, cols)

    def first_stored(self) -> int:
        """The first variant with a stored time series (row 0 when none has one): the viewer opens
        on something that moves at once rather than on an integration."""
        stored = self.results.time_series_variants() if self.results is not None else []
        return stored[0] if stored else 0

    def stored_series(self, i: int) -> dict | None:
        if self.results is None or i not in self.results.time_series_variants():
            return None
        return self.results.time_series(i)

    def poincare(self, i: int) -> tuple[np.ndarray, np.ndarray] | None:
        if self.results is None or "poincare_defl_um" not in self.results.arrays:
            return None
        var = np.asarray(self.results.arrays["variant"])
        rows = np.nonzero(var == i)[0]
        if rows.size == 0:
            return None
        r = int(rows[0])
        return self.results.arrays["poincare_defl_um"][r], self.results.arrays["poincare_rate_mm_s"][r]

    def row(self, i: int) -> dict:
        if self.summary is None or len(self.summary) == 0:
            return {}
        s = self.summary
        sel = s[s["variant"] == i]
        return sel.iloc[0].to_dict() if len(sel) else {}

    def factor_values(self, i: int) -> dict:
        if self.summary is not None and len(self.summary):
            r = self.row(i)
            return {name: r.get(name) for name, _ in self.factors}
        return {}

    def find(self, values: dict) -> int | None:
        """Row whose factor values (compared as displayed strings) are all equal to ``values``."""
        s = self.summary
        if s is None or not len(s):
            return None
        mask = np.ones(len(s), dtype=bool)
        for name, v in values.items():
            mask &= np.array([fmt_value(x) == v for x in s[name]])
        hits = s["variant"][mask]
        return int(hits.iloc[0]) if len(hits) else None


def fmt_value(v) -> str:
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.6g}"
    if isinstance(v, (np.integer,)):
        return str(int(v))
    return str(v)


def _clean_resolved(o):
    if isinstance(o, dict):
        return {k: _clean_resolved(v) for k, v in o.items()
                if not (isinstance(v, str) and v in ("auto", "record_periods"))}
    return o


def source_from_dir(path: str | Path) -> Source:
    """A results directory; InputError for a missing or foreign directory."""

    res = results_mod.open(path)
    if res.summary is None or len(res.summary) == 0:
        raise InputError("the results directory has no finished variants yet", source=str(path))
    data = _clean_resolved(dict(res.study))
    data["gearset"] = data.pop("base_parameters")
    data["set"] = {}
    study = study_from_mapping(data, source=f"{path}/study.yaml")
    factors = []
    for f in study.factors:
        if f.name in res.summary.columns:
            vals = []
            for v in res.summary[f.name]:
                s = fmt_value(v)
                if s not in vals:
                    vals.append(s)
            factors.append((f.name, vals))
    return Source(title=f"{study.name} ({path})", n_variants=int(res.summary["variant"].max()) + 1,
                  factors=factors, summary=res.summary, results=res, study=study,
                  decimate=study.outputs.time_series.decimate)


def source_from_gearset(spec: str, overrides: dict | None = None) -> Source:
    gs = load_gearset(spec, overrides or {})
    return Source(title=f"gear set {spec}", n_variants=1, factors=[], single=gs)


# ---------------------------------------------------------------------------------------- variant data
@dataclass
class VariantData:
    index: int
    gearset: GearSet
    model: Model
    kin: Kinematics
    series: dict | None = None       # t_s, delta_um, kv, force_n
    q: np.ndarray | None = None      # (samples, n) vibratory coordinates, m
    poincare: tuple | None = None
    status: str = ""
    run_row: dict = field(default_factory=dict)    # the engine's summary row of an on-demand integration
    integrated_on: str = ""                        # where it ran: 'pid N', the integration process

    def attach(self, series: dict) -> None:
        self.series = {k: np.asarray(v) for k, v in series.items()}
        if getattr(self.model, "model_kind", "rotational") == "translational":
            # the translational series hold the whole state (translations and turning coordinates)

            self.q = state_from_series(self.model, self.series)
        else:
            self.q = vibratory_coordinates(self.model, self.series["delta_um"], self.series["t_s"])

    @property
    def bearing_bodies(self) -> tuple[str, ...]:
        """Bodies with a radial bearing load series (translational variants), in the series' order."""
        if self.series is None:
            return ()
        return tuple(k[len(BEARING_PREFIX):] for k in self.series if k.startswith(BEARING_PREFIX))

    def bearing_forces(self, k: int) -> np.ndarray:
        return np.array([self.series[BEARING_PREFIX + b][k] for b in self.bearing_bodies], dtype=float)

    @property
    def bearing_scale_n(self) -> float:
        return max((float(np.max(self.series[BEARING_PREFIX + b])) for b in self.bearing_bodies), default=0.0)


def integrate_variant(gs: GearSet, settings: RunSettings, decimate: int) -> OnDemand:
    """Integrate one variant with the engine in the viewer's integration process (viewer/worker.py).

    Requests come from the viewer's per-request threads (and may overlap: a user typing rows, several
    browser tabs); they queue in that process, and a kernel compile there never holds this process's
    interpreter (the server and the page keep answering)."""
    return submit_integration(gs, settings, decimate).result()


# ---------------------------------------------------------------------------------------------- app
class ViewerApp:
    def __init__(self, source: Source, host: str = "127.0.0.1", port: int = 8080, *, start_loop: bool = True,
                 fps: float = 30.0, verbose: bool = False, warm_up: bool = True):
        import viser

        self.source = source
        self.server = viser.ViserServer(host=host, port=port, verbose=verbose)
        self.port = self.server.get_port()
        self.host = host
        self.fps = fps
        self.lock = threading.RLock()
        self.playing = True
        self.sim_t = 0.0                 # playback time since the start of the series, s
        self.rate = 0.5                  # mesh periods per second of wall time
        self.magnification = 200.0
        self.frames = 0
        self.selected: int | None = None
        self.data: VariantData | None = None
        self._geo_key = None
        self._handles: dict = {}
        self._guard = False
        self._jobs = 0
        self._last_plot = 0.0
        self._stop = threading.Event()
        self.last_colors: np.ndarray | None = None
        self.last_pose = None
        self.last_bearing_colors: np.ndarray | None = None
        self._bearing_bodies: tuple[str, ...] = ()
        self.last_kv: np.ndarray | None = None
        self.last_delta: np.ndarray | None = None
        # no shadows (SwiftShader and small GPUs), a softer environment so the colours read true
        self.server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        self.server.scene.configure_environment_map(environment_intensity=0.5)
        self.server.initial_camera.position = (0.0, -0.42, 0.55)
        self.server.initial_camera.look_at = (0.0, 0.0, 0.0)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        self._wakeup = StreamWakeup(self.server)
        self._build_gui()
        self.select(source.first_stored())
        self.warm_up = None
        if warm_up and self.data.series is not None:
            self.warm_up = self._warm_up_kernel()
        self._thread = None
        if start_loop:
            self._thread = threading.Thread(target=self._loop, name="viewer-animation", daemon=True)
            self._thread.start()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    # ------------------------------------------------------------------ GUI
    def _build_gui(self) -> None:
        gui = self.server.gui
        src = self.source
        gui.add_markdown(f"**herringbone viewer** - {src.title}")
        with gui.add_folder("Variant"):
            self.factor_dd = {}
            for name, vals in src.factors:
                dd = gui.add_dropdown(name, tuple(vals), initial_value=vals[0])
                dd.on_update(self._on_factor)
                self.factor_dd[name] = dd
            self.waveform_toggle = None
            vals = dict(src.factors).get("waveform", [])
            if "trapezoid" in vals and "sinusoid" in vals:
                self.waveform_toggle = gui.add_button_group("stiffness", ("TW", "SW"))
                self.waveform_toggle.on_click(self._on_waveform)
            self.row_input = gui.add_number("row", 0, min=0, max=max(src.n_variants - 1, 0), step=1)
            self.row_input.on_update(self._on_row)
            self.progress = gui.add_progress_bar(0.0, visible=False, animated=True)
            self.status_md = gui.add_markdown("")
        with gui.add_folder("Playback"):
            self.play_btn = gui.add_button("Pause")
            self.play_btn.on_click(self._on_play)
            self.scrub = gui.add_slider("time (mesh periods)", min=0.0, max=1.0, step=0.01, initial_value=0.0)
            self.scrub.on_update(self._on_scrub)
            self.rate_sl = gui.add_slider("rate (mesh periods/s)", min=0.01, max=5.0, step=0.01,
                                          initial_value=self.rate)
            self.rate_sl.on_update(lambda _: setattr(self, "rate", float(self.rate_sl.value)))
            self.mag_sl = gui.add_slider("magnification", min=0.0, max=2000.0, step=10.0,
                                         initial_value=self.magnification)
            self.mag_sl.on_update(lambda _: setattr(self, "magnification", float(self.mag_sl.value)))
            gui.add_markdown("magnification x the vibratory motion: rotations u / r_b and, with "
                             "`model: translational`, the centres' translations")
        with gui.add_folder("Mesh force"):
            gui.add_html(legend_html())
            self.planet_dd = gui.add_dropdown("Kv plot: planet", ("1",), initial_value="1")
            self.kv_plot = gui.add_uplot(
                data=(np.array([0.0, 1.0]),) + tuple(np.array([1.0, 1.0]) for _ in range(5)),
                series=_kv_series(pair=False),
                title="Kv = F / F0 (planet's meshes; black: now)", aspect=1.6,
                scales={"x": {"time": False}, "y": {"auto": True}})
        with gui.add_folder("Bearings"):
            self.bearing_md = gui.add_html("<div style='font-size:12px'>bearing loads: translational "
                                           "variants (<code>model: translational</code>) only</div>")
        with gui.add_folder("Poincare section"):
            self.poinc_dd = gui.add_dropdown("mesh", ("sp1L",), initial_value="sp1L")
            self.poinc_dd.on_update(lambda _: self._update_poincare())
            self.poinc_plot = gui.add_uplot(
                data=(np.array([0.0, 1.0]), np.array([0.0, 0.0])),
                series=({"label": "delta (um)"},
                        {"label": "rate (mm/s)", "stroke": "#6a3d9a", "width": 0,
                         "points": {"show": True, "size": 6, "fill": "#6a3d9a"}}),
                title="Poincare section at t = n T_m", aspect=1.3, scales={"x": {"time": False}})
        with gui.add_folder("Parameters and status"):
            self.params_md = gui.add_markdown("")

    def _on_factor(self, _event) -> None:
        if self._guard:
            return
        values = {n: dd.value for n, dd in self.factor_dd.items()}
        i = self.source.find(values)
        if i is None:
            self.status_md.content = "no variant with these factor values"
            return
        self.select(i)

    def _on_waveform(self, event) -> None:
        dd = self.factor_dd.get("waveform")
        if dd is not None:
            dd.value = "trapezoid" if self.waveform_toggle.value == "TW" else "sinusoid"

    def _on_row(self, _event) -> None:
        if self._guard:
            return
        try:
            i = int(self.row_input.value)
        except (TypeError, ValueError):
            return
        if 0 <= i < self.source.n_variants and i != self.selected:
            self.select(i)
        else:                   # a row already shown, or out of range: the page gets the server's row back
            with self.lock:
                self._guard = True
                try:
                    self.row_input.value = self.selected
                    self._resend_selection()
                finally:
                    self._guard = False

    def _on_play(self, _event) -> None:
        self.playing = not self.playing
        self.play_btn.label = "Pause" if self.playing else "Play"

    def _on_scrub(self, _event) -> None:
        if self._guard:
            return
        d = self.data
        if d is not None:
            self.sim_t = float(self.scrub.value) * d.model.T_m
            if not self.playing:
                self.render()

    # ------------------------------------------------------------------ selection
    def select(self, i: int) -> VariantData:
        """Show variant i: rebuild the scene if its geometry differs, load or compute its series."""
        gs, settings = self.source.gearset(i)
        model = assemble(gs)
        key = tuple(getattr(gs, k) for k in GEOMETRY_KEYS)
        with self.lock:
            if key != self._geo_key:
                drawing = build(gs, model.geometry)
                self._build_scene(drawing)
                self.kv_plot.series = _kv_series(drawing.is_pair)
                self.kv_plot.title = ("Kv = F / F0 (the pair's half-meshes; black: now)" if drawing.is_pair
                                      else "Kv = F / F0 (planet's meshes; black: now)")
                self.planet_dd.visible = not drawing.is_pair
                # a pair is framed about the middle of its centre distance (the gear is on +x)
                cx = 0.5 * model.geometry.center_distance * MM if drawing.is_pair else 0.0
                self.server.initial_camera.look_at = (cx, 0.0, 0.0)
                self.server.initial_camera.position = (cx, -0.42, 0.55)
                self._geo_key = key
                self._drawing = drawing
            kin = Kinematics(model, self._drawing)
            data = VariantData(index=i, gearset=gs, model=model, kin=kin)
            stored = self.source.stored_series(i)
            self.data = data
            self.sim_t = 0.0
            self._guard = True
            try:
                for name, v in self.source.factor_values(i).items():
                    if name in self.factor_dd:
                        self.factor_dd[name].value = fmt_value(v)
                if self.waveform_toggle is not None and "waveform" in self.factor_dd:
                    self.waveform_toggle.value = "TW" if self.factor_dd["waveform"].value == "trapezoid" else "SW"
                self.row_input.value = i
                self._resend_selection()
                names = tuple(model.mesh_names)
                self.poinc_dd.options = names
                if self.poinc_dd.value not in names:
                    self.poinc_dd.value = names[0]
                self.planet_dd.options = tuple(str(k + 1) for k in range(gs.n_planets or 1))
            finally:
                self._guard = False
        data.poincare = self.source.poincare(i)
        if stored is not None:
            data.attach(stored)
        self.selected = i
        self._set_bearings(data)
        if stored is not None:
            data.status = "stored time series"
            self._after_series(data)
        else:
            data.status = "integrating on demand..."
            self._start_integration(data, settings)
        self._update_params()
        return data

    def _start_integration(self, data: VariantData, settings: RunSettings) -> None:
        self.progress.visible = True
        self.progress.value = 5.0
        with self.lock:
            self._jobs += 1
        t0 = time.perf_counter()

        def work():
            try:
                done = integrate_variant(data.gearset, settings, self.source.decimate)
                with self.lock:
                    data.attach(done.series)
                    if data.poincare is None:
                        data.poincare = done.poincare
                    data.status = (f"integrated on demand in {time.perf_counter() - t0:.1f} s "
                                   f"({done.row.get('status', 'ok')})")
                    data.run_row = done.row
                    data.integrated_on = done.ran_in
            except Exception as exc:  # noqa: BLE001 - shown in the GUI, the server keeps running
                data.status = f"integration failed: {exc}"
            finally:
                with self.lock:
                    self._jobs -= 1
                if self.data is data:
                    self.progress.visible = False
                    self._after_series(data)
                    self._update_params()

        def ticker():
            while self._jobs and data.series is None and not self._stop.is_set():
                el = time.perf_counter() - t0
                self.progress.value = float(min(95.0, 5.0 + 90.0 * (1.0 - math.exp(-el / 8.0))))
                if self.data is data:
                    self.status_md.content = f"integrating variant {data.index} on demand ... {el:.0f} s"
                time.sleep(0.5)

        threading.Thread(target=work, name=f"integrate-{data.index}", daemon=True).start()
        threading.Thread(target=ticker, daemon=True).start()

    def _resend_selection(self) -> None:
        """Send the row box's and factor dropdowns' values to every page again, even where unchanged.

        A page applies the server's GUI updates in the order they were sent, but it may apply one late
        (a browser behind on a playing scene gets them seconds later). An update sent before the user
        typed a row would then overwrite the typed row in the box, and the server, which already holds
        that row, would send nothing more (viser sends a value only when it changes, and never back to
        the page it came from). Sending the values of every selection again puts an update behind any
        stale one, so the page's last word is always the server's current selection."""
        handles = [self.row_input, *self.factor_dd.values()]
        for h in handles:
            queue = getattr(h, "_queue_update", None)
            if queue is not None:
                queue("value", h.value)

    def _warm_up_kernel(self):
        """Start the integration process and have it trace and load the opening variant's kernel.

        A process pays for Taichi once, at its first kernel call, even with the compiled kernel in the
        offline cache: importing and initialising Taichi, turning the kernel's Python into Taichi IR (the
        cache key) and loading the cached code (seconds; docs/viewer.md). The viewer opens on a stored
        series, so that time passes in the integration process while the user looks at it; a later
        on-demand integration of a variant of the same kernel shape then costs its integration alone. A
        one-period run has the shape of the full one (the shape depends on the model and the
        reductions, not on the periods)."""
        gs, settings = self.source.gearset(self.data.index)
        short = dataclasses.replace(settings, transient_periods=0, record_periods=1)
        return submit_integration(gs, short, 1)

    def _set_bearings(self, data: VariantData) -> None:
        """One disc per bearing of the shown variant (a batched mesh), made when the set of bodies changes."""
        bodies = data.bearing_bodies if data.series is not None else ()
        with self.lock:
            if bodies == getattr(self, "_bearing_bodies", ()) and ("bearings" in self._handles) == bool(bodies):
                return
            old = self._handles.pop("bearings", None)
            if old is not None:
                old.remove()
            self._bearing_bodies = bodies
            if bodies:
                v, f = cylinder(1.0, -0.5, 0.5, n=40)
                B = len(bodies)
                self._handles["bearings"] = self.server.scene.add_batched_meshes_simple(
                    "/bearings", v.astype(np.float32), f, batched_wxyzs=np.tile([1.0, 0, 0, 0], (B, 1)),
                    batched_positions=np.zeros((B, 3)), batched_scales=np.full((B, 3), 0.01),
                    batched_colors=np.tile(NO_DATA_RGB, (B, 1)).astype(np.uint8), lod="off",
                    cast_shadow=False, receive_shadow=False, side="double")
                self.bearing_md.content = bearing_legend_html(data.bearing_scale_n)
            else:
                self.bearing_md.content = ("<div style='font-size:12px'>bearing loads: translational variants "
                                           "(<code>model: translational</code>) only</div>")

    def _after_series(self, data: VariantData) -> None:
        if self.data is data:
            self._set_bearings(data)
        if data.series is not None:
            n = len(data.series["t_s"])
            dur = (data.series["t_s"][-1] - data.series["t_s"][0]) / data.model.T_m if n > 1 else 1.0
            self._guard = True
            try:
                self.scrub.max = float(max(dur, 0.01))
            finally:
                self._guard = False
        self._update_poincare()
        self.status_md.content = f"variant {data.index}: {data.status}"

    def _update_poincare(self) -> None:
        d = self.data
        if d is None or d.poincare is None:
            return
        names = list(d.model.mesh_names)
        name = self.poinc_dd.value if self.poinc_dd.value in names else names[0]
        m = names.index(name)
        x, y = np.asarray(d.poincare[0])[:, m], np.asarray(d.poincare[1])[:, m]
        ok = np.isfinite(x) & np.isfinite(y)
        x, y = x[ok], y[ok]
        if x.size < 2:
            return
        o = np.argsort(x, kind="stable")
        self.poinc_plot.data = (x[o].astype(float), y[o].astype(float))

    def _update_params(self) -> None:
        d = self.data
        gs = d.gearset
        lines = [f"**variant {d.index}** - {d.status}", ""]
        for name, v in self.source.factor_values(d.index).items():
            lines.append(f"- {name}: {fmt_value(v)}")
        row = self.source.row(d.index) or getattr(d, "run_row", {})
        for k in ("status", "regime", "dynamics", "period", "kv_max_sp", "kv_max_rp", "sep_frac_sp",
                  "back_frac_sp", "case_sp", "case_rp", "kv_max", "sep_frac", "back_frac", "case"):
            if k in row:
                lines.append(f"- {k}: {fmt_value(row[k])}")
        geo = d.model.geometry
        if gs.is_planetary:
            lines += ["", f"- z = {gs.z_sun}/{gs.z_planet}/{gs.z_ring}, N = {gs.n_planets}, m_n = {gs.module_mm:g} mm",
                      f"- eps_alpha sp/rp = {geo.meshes['sp'].eps_alpha:.3f}/{geo.meshes['rp'].eps_alpha:.3f}, "
                      f"eps_beta = {geo.meshes['sp'].eps_beta:.3f}"]
        else:
            lines += ["", f"- pair: z = {gs.z_pinion}/{gs.z_gear} (pinion orange, gear blue), "
                          f"m_n = {gs.module_mm:g} mm",
                      f"- eps_alpha = {geo.meshes[''].eps_alpha:.3f}, eps_beta = {geo.meshes[''].eps_beta:.3f}"]
        lines += [f"- helix {gs.helix_angle_deg:.4g} deg, B = {gs.face_width_mm:g} mm per half, gap {gs.gap_mm:g} mm",
                  f"- {gs.speed_rpm:g} r/min, {gs.torque_nm:g} N m, backlash b = {gs.backlash_um:g} um, {gs.waveform}"]
        self.params_md.content = "\n".join(lines)

    # ------------------------------------------------------------------ scene
    def _build_scene(self, drawing) -> None:
        for h in self._handles.values():
            h.remove()
        self._handles = {}
        sc = self.server.scene
        N = drawing.gearset.n_planets or 1          # a pair: its gear drawn as the one planet
        with self.server.atomic():
            for side in drawing.sides:
                if not drawing.is_pair:
                    b = drawing.ring[side]
                    self._handles[f"ring_{side}"] = sc.add_mesh_simple(
                        f"/gears/ring_{side}", b.vertices * MM, b.faces, color=COLORS["ring"], side="double",
                        cast_shadow=False, receive_shadow=False)
                b = drawing.sun[side]
                self._handles[f"sun_{side}"] = sc.add_mesh_simple(
                    f"/gears/{drawing.gear_names['sun']}_{side}", b.vertices * MM, b.faces, color=COLORS["sun"],
                    side="double", cast_shadow=False, receive_shadow=False)
                b = drawing.planet[side]
                self._handles[f"planet_{side}"] = sc.add_batched_meshes_simple(
                    f"/gears/{drawing.gear_names['planet']}_{side}", b.vertices * MM, b.faces,
                    batched_wxyzs=np.tile([1.0, 0, 0, 0], (N, 1)), batched_positions=np.zeros((N, 3)),
                    batched_colors=np.tile(COLORS["planet"], (N, 1)).astype(np.uint8), lod="off", side="double",
                    cast_shadow=False, receive_shadow=False)
            if drawing.carrier is not None:
                v, f = drawing.carrier
                self._handles["carrier"] = sc.add_mesh_simple("/gears/carrier", v * MM, f, color=COLORS["carrier"],
                                                              side="double", cast_shadow=False, receive_shadow=False)
            unit_v, unit_f = _unit_box()
            M = (1 if drawing.is_pair else 2) * N * len(drawing.sides)      # one marker per half-mesh
            self._handles["markers"] = sc.add_batched_meshes_simple(
                "/markers", unit_v, unit_f, batched_wxyzs=np.tile([1.0, 0, 0, 0], (M, 1)),
                batched_positions=np.zeros((M, 3)), batched_scales=np.full((M, 3), 0.01),
                batched_colors=np.tile(NO_DATA_RGB, (M, 1)).astype(np.uint8), lod="off",
                cast_shadow=False, receive_shadow=False, side="double")

    # ------------------------------------------------------------------ frames
    def frame_state(self, t_rel: float | None = None):
        """(t, sample index or None, pose, kv, delta) at playback time t_rel (s since the series start)."""
        d = self.data
        t_rel = self.sim_t if t_rel is None else t_rel
        if d.series is None:
            return t_rel, None, d.kin.pose(t_rel), None, None
        ts = d.series["t_s"]
        n = len(ts)
        dt = (ts[-1] - ts[0]) / max(n - 1, 1)
        span = dt * n
        k = int(round((t_rel % span) / dt)) % n
        t = float(ts[k])
        pose = d.kin.pose(t, d.q[k], self.magnification)
        return t, k, pose, d.series["kv"][k], d.series["delta_um"][k]

    def render(self) -> None:
        """Push one frame: body transforms, marker colours, and (a few times a second) the Kv plot."""
        with self.lock:
            d = self.data
            if d is None:
                return
            t, k, pose, kv, delta = self.frame_state()
            kin = d.kin
            N = kin.N
            centres, angles, sizes = kin.marker_layout(pose)
            if kv is None:
                colors = np.tile(NO_DATA_RGB, (len(angles), 1)).astype(np.uint8)
            else:
                colors = mesh_colors(kv, delta, d.gearset.backlash_um)
            self.last_colors, self.last_kv, self.last_delta = colors, kv, delta
            self.last_centres = centres * MM
            self.last_pose = pose
            moving = kin.coords is not None          # the translational model: the centres move too
            bearings = self._handles.get("bearings")
            if bearings is not None and k is not None and d.bearing_bodies == self._bearing_bodies:
                b_c, b_r = bearing_layout(kin, pose, self._bearing_bodies)
                b_rgb = bearing_colors(d.bearing_forces(k), d.bearing_scale_n)
            else:
                bearings = None
            self.last_bearing_colors = b_rgb if bearings is not None else None
            pz = pose.planet_z if pose.planet_z is not None else np.zeros(N)
            with self.server.atomic():
                for side in kin.sides:
                    self._handles[f"sun_{side}"].wxyz = quat_z(pose.sun[side])
                    if moving:
                        self._handles[f"sun_{side}"].position = tuple(pose.sun_offset * MM)
                        if f"ring_{side}" in self._handles:
                            self._handles[f"ring_{side}"].position = tuple(pose.ring_offset * MM)
                    h = self._handles[f"planet_{side}"]
                    h.batched_wxyzs = quat_z(pose.planet[side]).astype(np.float32)
                    h.batched_positions = np.column_stack([pose.centres * MM, pz * MM]).astype(np.float32)
                if "carrier" in self._handles:
                    self._handles["carrier"].wxyz = quat_z(pose.carrier)
                    if moving:
                        self._handles["carrier"].position = tuple(pose.carrier_offset * MM)
                if bearings is not None:
                    bearings.batched_positions = (b_c * MM).astype(np.float32)
                    bearings.batched_scales = np.column_stack(
                        [b_r * MM, b_r * MM, np.full(len(b_r), BEARING_THICKNESS_MM * MM)]).astype(np.float32)
                    bearings.batched_colors = b_rgb
                mk = self._handles["markers"]
                mk.batched_positions = (centres * MM).astype(np.float32)
                mk.batched_wxyzs = quat_z(angles).astype(np.float32)
                mk.batched_scales = (sizes * MM).astype(np.float32)
                mk.batched_colors = colors
            self.frames += 1
            now = time.perf_counter()
            if now - self._last_plot > 0.2:
                self._last_plot = now
                self._update_kv_plot(d, k)
                self._guard = True
                try:
                    self.scrub.value = float(min(self.scrub.max,
                                                 (self.sim_t / d.model.T_m) % max(self.scrub.max, 1e-9)))
                finally:
                    self._guard = False

    def _update_kv_plot(self, d: VariantData, k: int | None) -> None:
        if d.series is None or k is None:
            return
        ts, kv = d.series["t_s"], d.series["kv"]
        n = len(ts)
        dt = (ts[-1] - ts[0]) / max(n - 1, 1)
        half = int(2.0 * d.model.T_m / dt)
        lo, hi = max(0, k - half), min(n, k + half + 1)
        names = list(d.model.mesh_names)
        p = self.planet_dd.value
        if d.gearset.is_planetary:
            cols = [names.index(f"{kind}{p}{s}") for kind in ("sp", "rp") for s in ("L", "R")
                    if f"{kind}{p}{s}" in names]
        else:                                   # a pair's L and R half-meshes
            cols = list(range(len(names)))
        x = (ts[lo:hi] - ts[0]) / d.model.T_m
        ys = [np.nan_to_num(kv[lo:hi, c]) for c in cols]
        while len(ys) < 4:                      # a single-helical set has no R meshes: repeat L
            ys.append(ys[len(ys) - 2])
        # the cursor at the current time: a one-sample spike from the bottom to the top of the plot
        # (uPlot reads no NaN gaps from here, so the line is drawn as data)
        top = max(2.0, float(max(y.max() for y in ys)) * 1.05)
        cur = np.zeros(hi - lo)
        cur[k - lo] = top
        self.kv_plot.data = (x,) + tuple(ys) + (cur,)

    def _loop(self) -> None:
        period = 1.0 / self.fps
        last = time.perf_counter()
        while not self._stop.is_set():
            now = time.perf_counter()
            wall = now - last
            last = now
            if self.playing and self.data is not None:
                self.sim_t += wall * self.rate * self.data.model.T_m
                try:
                    self.render()
                except Exception:  # noqa: BLE001 - a client vanishing mid-frame must not stop the loop
                    pass
            time.sleep(max(0.0, period - (time.perf_counter() - now)))

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._wakeup.stop()
        self.server.stop()


def _kv_series(pair: bool) -> tuple:
    """uPlot series of the Kv plot: a planet's four half-meshes, or a pair's two (the other two unused)."""
    if pair:
        meshes = ({"label": "L", "stroke": "#1f77b4", "width": 1.5}, {"label": "R", "stroke": "#17becf", "width": 1.5},
                  {"label": "-", "stroke": "#ffffff", "width": 0}, {"label": "-", "stroke": "#ffffff", "width": 0})
    else:
        meshes = ({"label": "sp L", "stroke": "#1f77b4", "width": 1.5},
                  {"label": "sp R", "stroke": "#17becf", "width": 1.5},
                  {"label": "rp L", "stroke": "#d62728", "width": 1.5},
                  {"label": "rp R", "stroke": "#ff9896", "width": 1.5})
    return ({"label": "t / T_m"},) + meshes + ({"label": "now", "stroke": "#000000", "width": 2},)


def _unit_box():
    v = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], dtype=np.float32)
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.int32)
    return v, f


__all__ = ["ViewerApp", "Source", "source_from_dir", "source_from_gearset", "KV_RANGE", "cylinder"]
