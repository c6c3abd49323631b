"""Kinematics of the drawn set: nominal rigid rotation, vibratory displacement, per-frame transforms,
mesh-force colours and the contact-zone markers of the 4N half-meshes.

Frame: ring fixed, sun input turning counter-clockwise about +z, carrier and planets orbiting with
the carrier, planets spinning clockwise (absolute). Lengths in mm, angles in rad, time in s.

Placement (from the parameters, docs/model.md sections 1-2): the sun is turned so that at t = 0 a tooth pair of
sp1L enters the zone of action at its leading face (t = 0 is the start of a cycle on sp1L, as in
:mod:`herringbone.model.phasing`); every planet is turned to mesh with the sun without backlash, and the ring is
turned to mesh with planet 1. Nothing else is imposed: the phases of the other meshes are what the
drawing gives, and the tests compare them with the engine's delays.

A pair is placed the same way with the carrier at rest: the pinion in the sun's place (turning
counter-clockwise at the input speed), the gear as planet 1 at Psi = 0 (turning clockwise at
-n z_pinion / z_gear), its one mesh (L, R halves) the sun-planet mesh of planet 1.

Lines of action, planet i at carrier angle Psi (the sun mesh driven by the sun's counter-clockwise
facing flanks, the ring mesh by the planet's clockwise-facing flanks):

* S-P: tangent to the sun base circle at angle Psi - alpha_t, direction n = rot(Psi)(sin a, cos a);
  the start of active contact (planet tip) lies d_A = a sin(alpha_t) - sqrt(r_ap^2 - r_bp^2) from
  the sun's tangent point. A sun flank of centreline c is at x = r_bs (c + beta0_s - Psi + alpha_t) - d_A.
* R-P: tangent to the ring base circle at angle Psi + alpha_t, direction m = rot(Psi)(sin a, -cos a);
  the start (ring tip) lies sqrt(r_ar^2 - r_br^2) from the ring's tangent point. A ring space of
  centreline c is at x = r_br (Psi + alpha_t - c + beta0_r) - sqrt(r_ar^2 - r_br^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from herringbone.model.assembly import Model
from herringbone.model.phasing import planet_angles_rad
from herringbone.viewer.teeth import GearSetDrawing, half_z_range, section_twist

# ------------------------------------------------------------------------------------------ colours
# viridis at 9 evenly spaced anchors (matplotlib's table), interpolated linearly in numpy
_VIRIDIS = np.array([
    [68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
    [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]], dtype=float)
SEPARATED_RGB = (255, 0, 255)     # |delta| <= b: teeth apart (magenta, outside viridis)
BACKSIDE_RGB = (230, 20, 20)      # delta < -b: back-side contact (red, outside viridis)
KV_RANGE = (0.0, 2.0)             # colormap range of Kv = F / F_0
MARKER_PROTRUSION_MM = 8.0        # markers stand out of both end faces of their half by this much


def viridis(s: np.ndarray) -> np.ndarray:
    """RGB (uint8) of viridis at s in [0, 1]."""
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    i = np.minimum(np.floor(s).astype(int), len(_VIRIDIS) - 2)
    f = (s - i)[..., None]
    return np.round(_VIRIDIS[i] * (1.0 - f) + _VIRIDIS[i + 1] * f).astype(np.uint8)


def mesh_colors(kv: np.ndarray, delta_um: np.ndarray, backlash_um: float,
                kv_range: tuple[float, float] = KV_RANGE) -> np.ndarray:
    """Per half-mesh RGB: viridis on Kv in contact, distinct colours for separation and back side."""
    kv = np.asarray(kv, dtype=float)
    d = np.asarray(delta_um, dtype=float)
    lo, hi = kv_range
    rgb = viridis((kv - lo) / (hi - lo))
    sep = np.abs(d) <= backlash_um
    back = d < -backlash_um
    rgb[sep] = SEPARATED_RGB
    rgb[back] = BACKSIDE_RGB
    return rgb


def legend_html(kv_range: tuple[float, float] = KV_RANGE) -> str:
    stops = ", ".join(f"rgb({r},{g},{b}) {100 * k / (len(_VIRIDIS) - 1):.0f}%"
                      for k, (r, g, b) in enumerate(_VIRIDIS.astype(int)))
    lo, hi = kv_range
    sw = "display:inline-block;width:14px;height:14px;vertical-align:middle;margin-right:4px"
    return (
        '<div style="font-size:12px;line-height:1.5">'
        f'<div>mesh force Kv = F / F<sub>0</sub> (viridis)</div>'
        f'<div style="height:14px;background:linear-gradient(to right, {stops})"></div>'
        f'<div style="display:flex;justify-content:space-between"><span>{lo:g}</span>'
        f'<span>{0.5 * (lo + hi):g}</span><span>&ge;{hi:g}</span></div>'
        f'<div><span style="{sw};background:rgb{SEPARATED_RGB}"></span>separated (|&delta;| &le; b)</div>'
        f'<div><span style="{sw};background:rgb{BACKSIDE_RGB}"></span>back-side contact (&delta; &lt; -b)</div>'
        '</div>')


def quat_z(angle: np.ndarray) -> np.ndarray:
    """wxyz quaternions of rotations about +z."""
    a = 0.5 * np.asarray(angle, dtype=float)
    out = np.zeros(a.shape + (4,))
    out[..., 0] = np.cos(a)
    out[..., 3] = np.sin(a)
    return out


def _rot2(v: np.ndarray, ang) -> np.ndarray:
    c, s = np.cos(ang), np.sin(ang)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


@dataclass
class Pose:
    """Where every body is at one instant: rotation angles (rad, about +z), planet centres (mm) and, for
    the translational model, the bodies' magnified translations (mm, world frame; zero otherwise)."""

    t: float
    carrier: float                       # carrier angle
    sun: dict                            # side -> angle
    planet: dict                         # side -> (N,) angles
    centres: np.ndarray                  # (N, 2) planet centres (with their translations)
    psi: np.ndarray                      # (N,) planet carrier angles Psi_i = psi_i + carrier
    ring: float
    sun_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))       # the sun's (pinion's) centre
    carrier_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ring_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    planet_z: np.ndarray | None = None                                        # (N,) axial shift of the planets


@dataclass(frozen=True)
class CoordinateMap:
    """Where the drawn bodies' motions sit in a translational model's coordinates (docs/model.md
    section 8; -1: the coordinate does not exist, its support is rigid). Lateral pairs are (x, y) in the
    carrier frame, for a planet (zeta, eta): radial and tangential at its carrier angle."""

    sun_u: dict                          # side -> index of u of the sun (pinion) half
    planet_u: dict                       # side -> (N,) indices of u of the planet (gear) halves
    carrier_u: int
    sun_xy: tuple[int, int]
    sun_z: int
    planet_xy: np.ndarray                # (N, 2)
    planet_z: np.ndarray                 # (N,)
    carrier_xy: tuple[int, int]
    ring_xy: tuple[int, int]
    ring_z: int


def coordinate_map(model, drawing: GearSetDrawing) -> CoordinateMap | None:
    """The :class:`CoordinateMap` of a translational model, None for the rotational one."""
    if getattr(model, "model_kind", "rotational") != "translational":
        return None
    idx = {nm: i for i, nm in enumerate(model.coord_names)}

    def at(name):
        return idx.get(name, -1)

    sun = drawing.gear_names["sun"]
    planets = ["gear"] if drawing.is_pair else [f"p{n + 1}" for n in range(model.gearset.n_planets)]
    lateral = ("x", "y") if drawing.is_pair else ("zeta", "eta")
    return CoordinateMap(
        sun_u={s: at(f"{sun}_{s}") for s in drawing.sides},
        planet_u={s: np.array([at(f"{p}_{s}") for p in planets]) for s in drawing.sides},
        carrier_u=at("carrier"), sun_xy=(at(f"{sun}_x"), at(f"{sun}_y")), sun_z=at(f"{sun}_z"),
        planet_xy=np.array([[at(f"{p}_{lateral[0]}"), at(f"{p}_{lateral[1]}")] for p in planets]),
        planet_z=np.array([at(f"{p}_z") for p in planets]),
        carrier_xy=(at("carrier_x"), at("carrier_y")), ring_xy=(at("ring_x"), at("ring_y")), ring_z=at("ring_z"))


def _take(q: np.ndarray, i) -> np.ndarray:
    """q[i] with index -1 (a coordinate the model does not have) read as 0."""
    i = np.asarray(i)
    return np.where(i >= 0, q[np.maximum(i, 0)], 0.0)


class Kinematics:
    """Nominal rigid motion of the drawn set and its placement (see the module docstring)."""

    def __init__(self, model: Model, drawing: GearSetDrawing):
        self.model, self.drawing = model, drawing
        gs, geo = model.gearset, model.geometry
        tr = geo.transverse
        self.alpha = tr.alpha_t
        self.tb = math.tan(tr.beta_b)
        self.a = geo.center_distance
        self.B = geo.face_width
        self.gap = gs.gap_mm if gs.halves == 2 else 0.0
        self.halves = gs.halves
        self.sides = drawing.sides
        f = drawing.forms
        self.f = f
        self.pair = drawing.is_pair
        self.reach_p = math.sqrt(f["planet"].r_a ** 2 - f["planet"].r_b ** 2)
        self.reach_r = 0.0 if self.pair else math.sqrt(f["ring"].r_a ** 2 - f["ring"].r_b ** 2)
        self.d_A = self.a * math.sin(self.alpha) - self.reach_p
        self.kinds = tuple(model.kinds)           # ("sp", "rp"), or ("",) for a pair
        if self.pair:
            # the pair's one mesh is the sun-planet mesh of the planetary placement, carrier at rest
            self.g = {"sp": geo.meshes[""].g, "": geo.meshes[""].g}
            self.psi0 = np.zeros(1)
        else:
            self.g = {"sp": geo.meshes["sp"].g, "rp": geo.meshes["rp"].g}
            self.psi0 = np.array(planet_angles_rad(gs))
        self.p_bt = tr.p_bt
        self.N = len(self.psi0)
        w_s = 2.0 * math.pi * gs.speed_rpm / 60.0      # sun, or the pair's pinion
        self.w_s = w_s
        if self.pair:
            self.w_c = 0.0
            self.w_p = -w_s * gs.z_pinion / gs.z_gear
        else:
            self.w_c = w_s * gs.z_sun / (gs.z_sun + gs.z_ring)
            self.w_p = self.w_c - gs.z_sun / gs.z_planet * (w_s - self.w_c)
        self.T_m = model.T_m
        self.coords = coordinate_map(model, drawing)
        # --- placement at t = 0
        zl = self.lead_z("L")
        self.theta_s0 = self.d_A / f["sun"].r_b - self.twist("sun", zl) - f["sun"].beta0 - self.alpha
        zi = self.inner_z("L")
        self.theta_p0 = np.empty(self.N)
        for i, psi in enumerate(self.psi0):
            x = self.sun_flank_x(0.0, i, zi, 0, theta_s=self.theta_s0, psi=psi)
            self.theta_p0[i] = (psi + math.pi - self.alpha - f["planet"].beta0
                                + (self.reach_p - x) / f["planet"].r_b)
        if self.pair:
            self.theta_r = 0.0
            return
        psi = self.psi0[0]
        self.theta_r = (psi + self.alpha + f["ring"].beta0
                        - (self.a * math.sin(self.alpha)
                           + f["planet"].r_b * (psi + self.alpha - self.theta_p0[0] + f["planet"].beta0))
                        / f["ring"].r_b)

    # ---- helix and faces
    def lead_z(self, side: str) -> float:
        z0, z1 = half_z_range(side, self.B, self.gap, self.halves)
        return z0 if side == "L" else z1

    def inner_z(self, side: str) -> float:
        z0, z1 = half_z_range(side, self.B, self.gap, self.halves)
        return z1 if side == "L" else z0

    def twist(self, name: str, z: float) -> float:
        return float(section_twist(np.array([z]), self.drawing.hands[name], self.tb, self.f[name].r_b,
                                   self.gap)[0])

    def offset(self, name: str, side: str) -> float:
        return self.drawing.stagger_offset[name] if side == "R" else 0.0

    # ---- nominal motion
    def pose(self, t: float, q: np.ndarray | None = None, magnification: float = 0.0) -> Pose:
        """Body angles at time t, plus magnification x the vibratory coordinates q (m, model order)."""
        carrier = self.w_c * t
        sun = {s: self.theta_s0 + self.w_s * t for s in self.sides}
        planet = {s: self.theta_p0 + self.w_p * t for s in self.sides}
        if q is not None and magnification and self.coords is not None:
            return self._translational_pose(t, q, magnification, carrier, sun, planet)
        if q is not None and magnification:
            m = self.model
            H = len(self.sides)
            rb = m.base_radius_m
            names = self.drawing.gear_names
            # the same coordinate order for both topologies: driving gear halves, then per planet (or the
            # pair's gear) its halves, then the carrier (planetary only)
            for k, s in enumerate(self.sides):
                sun[s] = sun[s] + magnification * q[k] / rb[names["sun"]]
                planet[s] = planet[s] - magnification * q[H + np.arange(self.N) * H + k] / rb[names["planet"]]
            if not self.pair:
                carrier = carrier + magnification * q[-1] / rb["carrier"]
        psi = self.psi0 + carrier
        centres = self.a * np.stack([np.cos(psi), np.sin(psi)], axis=1)
        return Pose(t=t, carrier=carrier, sun=sun, planet=planet, centres=centres, psi=psi, ring=self.theta_r)

    def _translational_pose(self, t, q, mag, carrier, sun, planet) -> Pose:
        """The pose with magnification x the translational model's coordinates q (m): each half turns by
        mag u / r_b (the planets with section 3's sign, the carrier by mag u_c / r_c) and every body's
        centre moves by mag x its translation, the carrier frame's x, y turned to the world by the
        carrier angle, a planet's zeta, eta along and across its carrier radius (docs/model.md section 8)."""
        c = self.coords
        rb = self.model.base_radius_m
        names = self.drawing.gear_names
        for s in self.sides:
            sun[s] = sun[s] + mag * float(_take(q, c.sun_u[s])) / rb[names["sun"]]
            planet[s] = planet[s] - mag * _take(q, c.planet_u[s]) / rb[names["planet"]]
        if c.carrier_u >= 0:
            carrier = carrier + mag * q[c.carrier_u] / rb["carrier"]
        frame = 0.0 if self.pair else self.w_c * t      # the carrier frame's nominal angle

        def world(xy_idx, z_idx=-1) -> np.ndarray:
            v = _rot2(np.array([float(_take(q, xy_idx[0])), float(_take(q, xy_idx[1]))]), frame)
            return mag * 1e3 * np.array([v[0], v[1], float(_take(q, z_idx))])

        psi = self.psi0 + carrier
        car = world(c.carrier_xy)
        rad = _take(q, c.planet_xy[:, 0])
        tan = _take(q, c.planet_xy[:, 1])
        u_r = np.stack([np.cos(psi), np.sin(psi)], axis=1)
        u_t = np.stack([-np.sin(psi), np.cos(psi)], axis=1)
        centres = self.a * u_r + mag * 1e3 * (rad[:, None] * u_r + tan[:, None] * u_t)
        on_pin = c.planet_xy[:, 0] < 0            # rigid pins: the planet goes with the carrier (8.2)
        centres[on_pin] += car[:2]
        return Pose(t=t, carrier=carrier, sun=sun, planet=planet, centres=centres, psi=psi, ring=self.theta_r,
                    sun_offset=world(c.sun_xy, c.sun_z), carrier_offset=car, ring_offset=world(c.ring_xy, c.ring_z),
                    planet_z=mag * 1e3 * _take(q, c.planet_z))

    # ---- where the flanks cross the lines of action (analytic; the tests read the drawn flanks)
    def sun_flank_x(self, t, i, z, j, *, theta_s=None, psi=None, side="L") -> float:
        f = self.f["sun"]
        th = self.theta_s0 + self.w_s * t if theta_s is None else theta_s
        ps = self.psi0[i] + self.w_c * t if psi is None else psi
        c = th + 2.0 * math.pi * j / f.z + self.twist("sun", z) + self.offset("sun", side)
        tau = (c + f.beta0 - ps + self.alpha + math.pi) % (2.0 * math.pi) - math.pi
        return f.r_b * tau - self.d_A

    def line_of_action(self, kind: str, psi: float) -> tuple[np.ndarray, np.ndarray]:
        """(start of active contact A, unit direction) of a mesh of the planet at carrier angle psi."""
        al = self.alpha
        if kind == "sp":
            rb = self.f["sun"].r_b
            T = rb * np.array([math.cos(psi - al), math.sin(psi - al)])
            d = _rot2(np.array([math.sin(al), math.cos(al)]), psi)
            return T + self.d_A * d, d
        rb = self.f["ring"].r_b
        T = rb * np.array([math.cos(psi + al), math.sin(psi + al)])
        d = _rot2(np.array([math.sin(al), -math.cos(al)]), psi)
        return T + self.reach_r * d, d

    # ---- markers
    def marker_layout(self, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Centres (4N, 3) mm, angles (4N,) about z and sizes (4N, 3) mm of the contact-zone markers,
        in the model's mesh order (sp1L, sp1R, ..., spNR, rp1L, ..., rpNR; a pair's L, R).

        With the translational model's magnified translations in the pose a mesh's marker moves by the
        mean of its two bodies' drawn translations (the sun's or the ring's and the planet's): the line
        of action goes with both centres, and its tilt when they move apart is second order, not drawn."""
        centres, angles, sizes = [], [], []
        # the planets' (the pair's gear's) drawn translations: their centres less the nominal ones
        moved = pose.centres - self.a * np.stack([np.cos(pose.psi), np.sin(pose.psi)], axis=1)
        moved_z = np.zeros(self.N) if pose.planet_z is None else np.asarray(pose.planet_z, dtype=float)
        for kind in (("sp",) if self.pair else ("sp", "rp")):
            other = pose.sun_offset if kind == "sp" else pose.ring_offset
            for i in range(self.N):
                A, d = self.line_of_action(kind, float(pose.psi[i]))
                mid = A + 0.5 * self.g[kind] * d + 0.5 * (moved[i] + other[:2])
                dz = 0.5 * (moved_z[i] + other[2])
                for s in self.sides:
                    z0, z1 = half_z_range(s, self.B, self.gap, self.halves)
                    centres.append([mid[0], mid[1], 0.5 * (z0 + z1) + dz])
                    angles.append(math.atan2(d[1], d[0]))
                    sizes.append([self.g[kind], 2.5 * self.model.gearset.module_mm,
                                  self.B + 2.0 * MARKER_PROTRUSION_MM])
        return np.array(centres), np.array(angles), np.array(sizes)


def vibratory_coordinates(model: Model, delta_um: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Coordinates q (samples, n) in m from the stored mesh deflections: least squares of G q = delta + e.

    G has rank n - 1 (the rigid mode is in its null space); the minimum-norm solution has no rigid
    content, which is what the series' vibratory displacement means.
    """
    e, _ = model.transmission_error(np.asarray(t_s))
    rhs = np.asarray(delta_um) * 1e-6 + e
    pinv = np.linalg.pinv(model.G)
    return rhs @ pinv.T


# ------------------------------------------------------------------------------------------ bearings
BEARING_THICKNESS_MM = 1.0


def bearing_layout(kin: Kinematics, pose: Pose, bodies) -> tuple[np.ndarray, np.ndarray]:
    """Centres (B, 3) mm and radii (B,) mm of the bearing discs of ``bodies`` (the names of the
    ``bearing_force_n_*`` series: sun, carrier, ring, p1, ..., pinion, gear), each at its body's drawn
    centre: the sun's (pinion's, gear's) and the planets' on top of the gears, at the pins' ends for the
    planets; the carrier's and the ring's on the axis below the carrier plate."""
    f = kin.f
    m_n = kin.model.gearset.module_mm
    z_top = half_z_range(kin.sides[-1], kin.B, kin.gap, kin.halves)[1]
    z_bot = half_z_range("L", kin.B, kin.gap, kin.halves)[0] - 3.0 * m_n - 2.0
    pin_r = max(0.25 * f["planet"].r_f, 2.0 * m_n)
    centres, radii = [], []
    for body in bodies:
        if body in ("sun", "pinion"):
            xy, z, r = pose.sun_offset[:2], z_top + 1.0, 0.35 * f["sun"].r_f
        elif body == "gear":
            xy, z, r = pose.centres[0], z_top + 1.0, 0.35 * f["planet"].r_f
        elif body == "carrier":
            xy, z, r = pose.carrier_offset[:2], z_bot - 2.0, 0.5 * f["sun"].r_f
        elif body == "ring":
            xy, z, r = pose.ring_offset[:2], z_bot - 5.0, 0.8 * f["sun"].r_f
        elif body.startswith("p") and body[1:].isdigit():
            xy, z, r = pose.centres[int(body[1:]) - 1], z_top + 2.0 * m_n + 0.5, 1.5 * pin_r
        else:
            raise ValueError(f"no bearing drawing for body {body!r}")
        centres.append([xy[0], xy[1], z])
        radii.append(r)
    return np.array(centres, dtype=float).reshape(-1, 3), np.array(radii, dtype=float)


def bearing_colors(force_n: np.ndarray, scale_n: float) -> np.ndarray:
    """RGB (uint8) of bearing loads: viridis on F / scale (scale: the variant's largest bearing load)."""
    return viridis(np.asarray(force_n, dtype=float) / max(float(scale_n), 1e-300))


def bearing_legend_html(scale_n: float) -> str:
    stops = ", ".join(f"rgb({r},{g},{b}) {100 * k / (len(_VIRIDIS) - 1):.0f}%"
                      for k, (r, g, b) in enumerate(_VIRIDIS.astype(int)))
    return ('<div style="font-size:12px;line-height:1.5">'
            '<div>bearing discs: radial load sqrt(F<sub>a</sub><sup>2</sup> + F<sub>b</sub><sup>2</sup>)'
            ' (viridis)</div>'
            f'<div style="height:14px;background:linear-gradient(to right, {stops})"></div>'
            f'<div style="display:flex;justify-content:space-between"><span>0 N</span>'
            f'<span>{0.5 * scale_n:.4g}</span><span>{scale_n:.4g} N</span></div>'
            '<div>(the largest load of this variant over its series)</div></div>')
