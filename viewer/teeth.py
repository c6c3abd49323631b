"""Tooth geometry of the drawn gear set, built from the gear-set parameters (docs/model.md section 1).

Everything here is in millimetres and radians, in the transverse plane (x, y) with the gear axis along
z. Gears carry standard teeth (no profile shift, tooth thickness and space width half the transverse
pitch on the pitch circle), involute flanks from the base (or root) circle to the tip circle, a radial
flank below the base circle and root and tip arcs. A double-helical gear is two helix halves of
opposite hand, each of face width B, separated by the gap; a transverse section at axial position z
is turned by ``hand * tan(beta_b) / r_b * (|z| - gap/2)`` (the same base-helix lead for all gears, so
the mates stay conjugate at every section), which makes the teeth meet at the apex (aligned halves);
a stagger of s mesh periods turns the R half of every gear back by s tooth pitches in its sense of
rotation.

Conventions (inertial frame, ring fixed, sun input turning counter-clockwise, seen from +z):

* a tooth's *centreline angle* c is that of tooth 0 of the section (tooth j at c + 2 pi j / z);
  for the ring c is the centreline of tooth *space* 0 (an internal gear's space is shaped like an
  external gear's tooth);
* the drive flank of the sun is its counter-clockwise-facing flank, of the planet in the sun mesh its
  counter-clockwise-facing flank, of the planet in the ring mesh its clockwise-facing flank, and of
  the ring the clockwise-facing wall of its tooth space (see :mod:`herringbone.viewer.animation`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from herringbone.model.geometry import Geometry
from herringbone.model.phasing import planet_angles_rad
from herringbone.parameters.gearset import GearSet


def inv(alpha: np.ndarray | float):
    """Involute function tan(a) - a."""
    return np.tan(alpha) - alpha


def pressure_angle_at(r_b: float, rho: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(r_b / np.asarray(rho, dtype=float), -1.0, 1.0))


@dataclass(frozen=True)
class ToothForm:
    """The transverse form of one gear: half-angles of a tooth (or of a ring's space) against radius."""

    z: int
    internal: bool
    r: float
    r_b: float
    r_a: float
    r_f: float
    alpha_t: float

    @property
    def half_pitch_angle(self) -> float:
        return math.pi / self.z

    @property
    def beta0(self) -> float:
        """Angle from the centreline to the start of the involute on the base circle."""
        return math.pi / (2.0 * self.z) + float(inv(self.alpha_t))

    def half_angle(self, rho: np.ndarray) -> np.ndarray:
        """Half-angle of the tooth (external) or space (internal) at radius rho >= r_b."""
        return self.beta0 - inv(pressure_angle_at(self.r_b, rho))

    def flank_radii(self, n: int) -> np.ndarray:
        """Radii of the involute part of the flank, from its inner end to its outer end."""
        if self.internal:
            lo = max(self.r_a, self.r_b)
            hi = self._space_root()
        else:
            lo = max(self.r_f, self.r_b)
            hi = self.r_a
        # cluster points towards the base circle where the involute curves most
        s = np.linspace(0.0, 1.0, n)
        return lo + (hi - lo) * (1.0 - (1.0 - s) ** 1.5)

    def _space_root(self) -> float:
        """Outer end of the ring's involute: its root circle, or where the space would close."""
        floor = 0.12 * self.half_pitch_angle
        if self.half_angle(np.array([self.r_f]))[0] >= floor:
            return self.r_f
        lo, hi = self.r, self.r_f
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if self.half_angle(np.array([mid]))[0] >= floor:
                lo = mid
            else:
                hi = mid
        return lo


def tooth_form(geo: Geometry, name: str) -> ToothForm:
    g = geo.gears[name]
    return ToothForm(z=g.z, internal=g.internal, r=g.r, r_b=g.r_b, r_a=g.r_a, r_f=g.r_f,
                     alpha_t=geo.transverse.alpha_t)


@dataclass
class Outline:
    """One transverse section of a gear's toothed boundary, counter-clockwise, centreline 0 at angle 0.

    ``ccw_flank[j]`` / ``cw_flank[j]`` index the points of the counter-clockwise-facing and the
    clockwise-facing involute of tooth j (for the ring: of the walls of space j), ordered from the
    inner to the outer radius.
    """

    points: np.ndarray              # (P, 2)
    ccw_flank: np.ndarray           # (z, n_flank) indices
    cw_flank: np.ndarray            # (z, n_flank) indices


def _arc(r: float, a0: float, a1: float, n: int) -> np.ndarray:
    a = np.linspace(a0, a1, max(n, 2))
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def outline(form: ToothForm, n_flank: int = 10, n_arc: int = 3) -> Outline:
    """The toothed boundary of one section (external: tooth outline; internal: the ring's bore)."""
    radii = form.flank_radii(n_flank)
    half = form.half_angle(radii)
    pitch = 2.0 * form.half_pitch_angle
    pts: list[np.ndarray] = []
    ccw_idx, cw_idx = [], []
    count = 0

    def add(arr: np.ndarray) -> np.ndarray:
        nonlocal count
        pts.append(arr)
        idx = np.arange(count, count + len(arr))
        count += len(arr)
        return idx

    for j in range(form.z):
        c = j * pitch
        if not form.internal:
            # root arc from mid-space to the radial flank, radial flank, involute up, tip, involute down
            base_half = form.beta0 if form.r_f < form.r_b else float(half[0])
            add(_arc(form.r_f, c - form.half_pitch_angle, c - base_half, n_arc)[:-1])
            if form.r_f < form.r_b:
                add(np.array([[form.r_f * math.cos(c - base_half), form.r_f * math.sin(c - base_half)]]))
            ang = c - half
            cw_idx.append(add(np.stack([radii * np.cos(ang), radii * np.sin(ang)], axis=1)))
            add(_arc(form.r_a, c - half[-1], c + half[-1], n_arc)[1:-1])
            ang = c + half[::-1]
            idx = add(np.stack([radii[::-1] * np.cos(ang), radii[::-1] * np.sin(ang)], axis=1))
            ccw_idx.append(idx[::-1])
            if form.r_f < form.r_b:
                add(np.array([[form.r_f * math.cos(c + base_half), form.r_f * math.sin(c + base_half)]]))
            add(_arc(form.r_f, c + base_half, c + form.half_pitch_angle, n_arc)[1:-1])
        else:
            # ring: tip arc (inner) from mid-tooth to the space wall, wall out, root arc, wall in
            add(_arc(form.r_a, c - form.half_pitch_angle, c - half[0], n_arc)[:-1])
            ang = c - half
            cw_idx.append(add(np.stack([radii * np.cos(ang), radii * np.sin(ang)], axis=1)))
            add(_arc(radii[-1], c - half[-1], c + half[-1], n_arc)[1:-1])
            ang = c + half[::-1]
            idx = add(np.stack([radii[::-1] * np.cos(ang), radii[::-1] * np.sin(ang)], axis=1))
            ccw_idx.append(idx[::-1])
            add(_arc(form.r_a, c + half[0], c + form.half_pitch_angle, n_arc)[1:-1])
    return Outline(points=np.concatenate(pts), ccw_flank=np.array(ccw_idx), cw_flank=np.array(cw_idx))


# ------------------------------------------------------------------------------------------ 3D bodies
@dataclass
class Body:
    """A drawn solid: vertices (mm) and triangles in the body's own frame; per-section data for tests.

    ``section_z[k]`` is the axial position of section k and ``section_rows[k]`` the vertex rows of
    its toothed outline (same order as :class:`Outline.points`), so a test can read the drawn flanks
    of any section straight from the mesh.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    outline: Outline | None = None
    section_z: np.ndarray = field(default_factory=lambda: np.zeros(0))
    section_rows: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=int))
    half: str = ""


def section_twist(z: np.ndarray, hand: float, tan_beta_b: float, r_b: float, gap: float) -> np.ndarray:
    """Rotation of the transverse section at axial position z (rad) for one gear."""
    return hand * tan_beta_b / r_b * (np.abs(z) - 0.5 * gap)


def half_z_range(side: str, face_width: float, gap: float, halves: int) -> tuple[float, float]:
    """Axial extent of a helix half: L at negative z, R at positive z (single half: centred)."""
    if halves == 1:
        return (-face_width, 0.0)     # one half, twist linear in z (|z| = -z)
    if side == "L":
        return (-0.5 * gap - face_width, -0.5 * gap)
    return (0.5 * gap, 0.5 * gap + face_width)


def _rot(points: np.ndarray, ang: float) -> np.ndarray:
    c, s = math.cos(ang), math.sin(ang)
    return np.stack([c * points[:, 0] - s * points[:, 1], s * points[:, 0] + c * points[:, 1]], axis=1)


def helix_half(name: str, ol: Outline, z0: float, z1: float, twist, offset: float, n_sections: int,
               *, internal: bool, rim_radius: float | None = None, side: str = "") -> Body:
    """Extrude a toothed outline from z0 to z1 with section rotation twist(z) + offset, capped.

    External gears get a star fan cap at each end; the ring's bore outline is joined to an outer rim
    circle (side wall and annular caps).
    """
    P = len(ol.points)
    zs = np.linspace(z0, z1, n_sections)
    verts, rows = [], []
    for k, z in enumerate(zs):
        sec = _rot(ol.points, float(twist(np.array([z]))[0]) + offset)
        verts.append(np.column_stack([sec, np.full(P, z)]))
        rows.append(np.arange(k * P, (k + 1) * P))
    faces = []
    ring_idx = np.arange(P)
    nxt = (ring_idx + 1) % P
    for k in range(n_sections - 1):
        a, b = k * P + ring_idx, k * P + nxt
        c, d = (k + 1) * P + nxt, (k + 1) * P + ring_idx
        if internal:       # normals point into the bore (towards the axis)
            faces.append(np.stack([a, c, b], axis=1))
            faces.append(np.stack([a, d, c], axis=1))
        else:
            faces.append(np.stack([a, b, c], axis=1))
            faces.append(np.stack([a, c, d], axis=1))
    nv = n_sections * P
    if not internal:
        # end caps: a fan from the axis (the outline is star-shaped about the centre)
        verts.append(np.array([[0.0, 0.0, z0], [0.0, 0.0, z1]]))
        c0, c1 = nv, nv + 1
        faces.append(np.stack([np.full(P, c0), nxt, ring_idx], axis=1))
        last = (n_sections - 1) * P
        faces.append(np.stack([np.full(P, c1), last + ring_idx, last + nxt], axis=1))
    else:
        # outer rim: a circle at the same polar angles as the bore points, on both end sections
        rr = rim_radius
        for k in (0, n_sections - 1):
            ang = np.arctan2(verts[k][:, 1], verts[k][:, 0])
            verts.append(np.column_stack([rr * np.cos(ang), rr * np.sin(ang), np.full(P, zs[k])]))
        o0, o1 = nv, nv + P
        last = (n_sections - 1) * P
        faces.append(np.stack([ring_idx, o0 + ring_idx, o0 + nxt], axis=1))
        faces.append(np.stack([ring_idx, o0 + nxt, nxt], axis=1))
        faces.append(np.stack([last + ring_idx, last + nxt, o1 + nxt], axis=1))
        faces.append(np.stack([last + ring_idx, o1 + nxt, o1 + ring_idx], axis=1))
        faces.append(np.stack([o0 + ring_idx, o1 + ring_idx, o1 + nxt], axis=1))
        faces.append(np.stack([o0 + ring_idx, o1 + nxt, o0 + nxt], axis=1))
    return Body(name=name, vertices=np.concatenate(verts), faces=np.concatenate(faces).astype(np.int32),
                outline=ol, section_z=zs, section_rows=np.array(rows), half=side)


def cylinder(radius: float, z0: float, z1: float, n: int = 32, center=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    cx, cy = center
    ring = np.column_stack([cx + radius * np.cos(a), cy + radius * np.sin(a)])
    v = np.concatenate([np.column_stack([ring, np.full(n, z0)]), np.column_stack([ring, np.full(n, z1)]),
                        np.array([[cx, cy, z0], [cx, cy, z1]])])
    i = np.arange(n)
    j = (i + 1) % n
    f = [np.stack([i, j, n + j], 1), np.stack([i, n + j, n + i], 1),
         np.stack([np.full(n, 2 * n), j, i], 1), np.stack([np.full(n, 2 * n + 1), n + i, n + j], 1)]
    return v, np.concatenate(f).astype(np.int32)


def box(center, axes, half_sizes) -> tuple[np.ndarray, np.ndarray]:
    """A box with orthonormal axes (3 x 3 rows) and half sizes."""
    c = np.asarray(center, float)
    A = np.asarray(axes, float) * np.asarray(half_sizes, float)[:, None]
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    v = c + signs @ A
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]], dtype=np.int32)
    return v, f


def merge(parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    vs, fs, off = [], [], 0
    for v, f in parts:
        vs.append(v)
        fs.append(f + off)
        off += len(v)
    return np.concatenate(vs), np.concatenate(fs).astype(np.int32)


@dataclass
class GearSetDrawing:
    """All drawn bodies of a gear set, each in its own frame (mm), and the data that places them.

    Bodies are held by role (``sun``, ``planet``, ``ring``); a pair's pinion and gear are drawn in the
    sun's and a planet's role (see :func:`build`), ``gear_names`` gives each role's parameter name."""

    gearset: GearSet
    geometry: Geometry
    forms: dict[str, ToothForm]
    sun: dict[str, Body]            # side -> body
    planet: dict[str, Body]         # side -> body (one geometry, instanced per planet)
    ring: dict[str, Body]           # empty for a pair
    carrier: tuple[np.ndarray, np.ndarray] | None   # None for a pair
    hands: dict[str, float]         # per gear: +1 / -1 for the L half (R is the opposite hand)
    stagger_offset: dict[str, float]  # per gear: extra rotation of the R half's teeth, rad
    sides: tuple[str, ...]
    # the parameters' name of the gear drawn in each role ({"sun": "pinion", "planet": "gear"} for a pair)
    gear_names: dict[str, str] = field(default_factory=lambda: {"sun": "sun", "planet": "planet", "ring": "ring"})

    @property
    def is_pair(self) -> bool:
        return not self.ring


HANDS = {"sun": 1.0, "planet": -1.0, "ring": -1.0}   # mates of an external mesh have opposite hands


def build(gs: GearSet, geo: Geometry, *, n_flank: int = 10, n_sections: int | None = None) -> GearSetDrawing:
    """Build the sun, planet, ring (per helix half) and the carrier from the parameters.

    A pair (``topology: pair``) is drawn in the same roles, which is what its equations are (the pair's
    mesh is the planetary sun-planet mesh with the carrier at rest, docs/model.md section 3): the driving
    pinion in the sun's place on the axis, the gear as the one planet at carrier angle 0, at the centre
    distance along +x; no ring and no carrier."""
    tr = geo.transverse
    tb = math.tan(tr.beta_b)
    B, gap = geo.face_width, (gs.gap_mm if gs.halves == 2 else 0.0)
    sides = ("L", "R") if gs.halves == 2 else ("L",)
    if gs.is_planetary:
        gear_names = {"sun": "sun", "planet": "planet", "ring": "ring"}
    else:
        gear_names = {"sun": "pinion", "planet": "gear"}
    forms = {role: tooth_form(geo, name) for role, name in gear_names.items()}

    def sections(form: ToothForm) -> int:
        """Enough sections that a section turns by under a degree from the next one."""
        if n_sections is not None:
            return n_sections
        twist = B * tb / form.r_b
        return int(min(24, max(2, math.ceil(math.degrees(twist) / 1.0) + 1)))
    sense = {"sun": 1.0, "planet": -1.0, "ring": -1.0}  # sense of rotation relative to the carrier
    stagger_offset = {n: -gs.stagger * sense[n] * 2.0 * math.pi / forms[n].z for n in forms}
    bodies: dict[str, dict[str, Body]] = {"sun": {}, "planet": {}, "ring": {}}  # by role
    m_n = gs.module_mm
    for name, form in forms.items():
        ol = outline(form, n_flank=n_flank, n_arc=3)
        for side in sides:
            z0, z1 = half_z_range(side, B, gap, gs.halves)
            # |z| grows outwards on both halves, so one formula in |z| gives the halves opposite hands
            def twist(z, h=HANDS[name], rb=form.r_b):
                return section_twist(z, h, tb, rb, gap)

            off = stagger_offset[name] if side == "R" else 0.0
            bodies[name][side] = helix_half(f"{gear_names[name]}_{side}", ol, z0, z1, twist, off, sections(form),
                                            internal=form.internal,
                                            rim_radius=form.r_f + 2.5 * m_n if form.internal else None,
                                            side=side)
    if not gs.is_planetary:
        return GearSetDrawing(gearset=gs, geometry=geo, forms=forms, sun=bodies["sun"], planet=bodies["planet"],
                              ring={}, carrier=None, hands={r: HANDS[r] for r in forms},
                              stagger_offset=stagger_offset, sides=sides, gear_names=gear_names)
    # carrier: a plate on the far side of the L half and one pin per planet (in the carrier frame)
    a = geo.center_distance
    zmin = half_z_range("L", B, gap, gs.halves)[0]
    zmax = half_z_range(sides[-1], B, gap, gs.halves)[1]
    pin_r = max(0.25 * forms["planet"].r_f, 2.0 * m_n)
    parts = [cylinder(a + pin_r * 1.6, zmin - 3.0 * m_n - 2.0, zmin - 3.0 * m_n, n=96)]

    for psi in planet_angles_rad(gs):
        parts.append(cylinder(pin_r, zmin - 3.0 * m_n, zmax + 2.0 * m_n, n=24,
                              center=(a * math.cos(psi), a * math.sin(psi))))
    carrier = merge(parts)
    return GearSetDrawing(gearset=gs, geometry=geo, forms=forms, sun=bodies["sun"], planet=bodies["planet"],
                          ring=bodies["ring"], carrier=carrier, hands=dict(HANDS),
                          stagger_offset=stagger_offset, sides=sides, gear_names=gear_names)
