"""Derived gear geometry in the transverse plane (docs/model.md section 1) and the three helix cases (P17).

All lengths here are in millimetres and angles in radians unless a name says otherwise; this module
is pure geometry (no stiffness, no dynamics). A planetary set has two mesh kinds, ``sp`` (external,
sun-planet) and ``rp`` (internal, ring-planet); a pair has one external mesh of kind ``""``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

from scipy.optimize import brentq

from herringbone.errors import InputError
from herringbone.parameters.gearset import GearSet

CASE2_REL_TOL = 1e-9  # docs/model.md section 1: case 2 where |eps_beta - eps_alpha| <= 1e-9 eps_alpha


@dataclass(frozen=True)
class Transverse:
    """Transverse-plane quantities common to all gears of a set at one helix angle."""

    m_t: float          # transverse module, mm
    alpha_t: float      # transverse pressure angle, rad
    beta_b: float       # base helix angle, rad
    p_bt: float         # transverse base pitch, mm (the same for every gear of the set)


@dataclass(frozen=True)
class Gear:
    name: str
    z: int
    internal: bool
    r: float            # pitch radius, mm
    r_b: float          # base radius, mm
    r_a: float          # tip radius, mm (below the pitch radius for the internal ring)
    r_f: float          # root radius, mm (dedendum 1.25 m_n)


@dataclass(frozen=True)
class MeshGeometry:
    """One mesh kind: the path of contact, contact ratios, helix case and critical angles."""

    kind: str           # "sp", "rp" or "" (pair)
    internal: bool
    g: float            # length of the path of contact, mm
    eps_alpha: float    # transverse contact ratio g / p_bt
    eps_beta: float     # overlap ratio B tan(beta_b) / p_bt
    ap: float           # start of active contact to pitch point along the line of action, mm
    beta0_deg: float    # self-consistent critical helix angle: B tan(beta_b) = g (docs/model.md (1.10))
    beta0_paper_deg: float  # the paper's explicit atan(eps_alpha p_bt / B) at this beta (P17)
    case: int           # 1: eps_beta < eps_alpha, 2: equal, 3: eps_beta > eps_alpha


@dataclass(frozen=True)
class Geometry:
    transverse: Transverse
    gears: dict[str, Gear]
    center_distance: float          # carrier radius a (planetary) or pair centre distance, mm
    meshes: dict[str, MeshGeometry]
    face_width: float               # B, one helix half, mm

    @property
    def beta_b_deg(self) -> float:
        return math.degrees(self.transverse.beta_b)


def transverse(module_mm: float, pressure_angle_deg: float, helix_angle_deg: float) -> Transverse:
    beta = math.radians(helix_angle_deg)
    alpha_n = math.radians(pressure_angle_deg)
    m_t = module_mm / math.cos(beta)
    alpha_t = math.atan(math.tan(alpha_n) / math.cos(beta))
    beta_b = math.atan(math.tan(beta) * math.cos(alpha_t))
    p_bt = math.pi * m_t * math.cos(alpha_t)
    return Transverse(m_t=m_t, alpha_t=alpha_t, beta_b=beta_b, p_bt=p_bt)


def _gear(name: str, z: int, internal: bool, tr: Transverse, module_mm: float, ha: float) -> Gear:
    r = tr.m_t * z / 2.0
    r_b = r * math.cos(tr.alpha_t)
    if internal:
        r_a = r - ha * module_mm
        r_f = r + 1.25 * module_mm
    else:
        r_a = r + ha * module_mm
        r_f = r - 1.25 * module_mm
    return Gear(name=name, z=z, internal=internal, r=r, r_b=r_b, r_a=r_a, r_f=r_f)


def _tip_reach(gear: Gear) -> float:
    """Distance along the line of action from the gear's base tangent point to its tip circle."""
    return math.sqrt(max(gear.r_a ** 2 - gear.r_b ** 2, 0.0))


def _external_path(g1: Gear, g2: Gear, a: float, alpha_t: float) -> tuple[float, float]:
    """Path of contact g and AP (driven gear 2's tip start to pitch point) of an external mesh."""
    g = _tip_reach(g1) + _tip_reach(g2) - a * math.sin(alpha_t)
    ap = _tip_reach(g2) - g2.r_b * math.tan(alpha_t)
    return g, ap


def _internal_path(planet: Gear, ring: Gear, a: float, alpha_t: float) -> tuple[float, float]:
    """Path of contact g and AP (ring tip start to pitch point) of the internal ring-planet mesh."""
    g = _tip_reach(planet) - _tip_reach(ring) + a * math.sin(alpha_t)
    ap = ring.r_b * math.tan(alpha_t) - _tip_reach(ring)
    return g, ap


def _set_gears(gs: GearSet, tr: Transverse) -> tuple[dict[str, Gear], float]:
    ha, mn = gs.addendum_coef, gs.module_mm
    if gs.is_planetary:
        gears = {"sun": _gear("sun", gs.z_sun, False, tr, mn, ha),
                 "planet": _gear("planet", gs.z_planet, False, tr, mn, ha),
                 "ring": _gear("ring", gs.z_ring, True, tr, mn, ha)}
        a = gears["sun"].r + gears["planet"].r
    else:
        gears = {"pinion": _gear("pinion", gs.z_pinion, False, tr, mn, ha),
                 "gear": _gear("gear", gs.z_gear, False, tr, mn, ha)}
        a = gears["pinion"].r + gears["gear"].r
    return gears, a


def _paths(gs: GearSet, tr: Transverse, gears: dict[str, Gear], a: float) -> dict[str, tuple[float, float]]:
    if gs.is_planetary:
        return {"sp": _external_path(gears["sun"], gears["planet"], a, tr.alpha_t),
                "rp": _internal_path(gears["planet"], gears["ring"], a, tr.alpha_t)}
    return {"": _external_path(gears["pinion"], gears["gear"], a, tr.alpha_t)}


def _path_length(gs: GearSet, helix_angle_deg: float, kind: str) -> tuple[float, Transverse]:
    tr = transverse(gs.module_mm, gs.pressure_angle_deg, helix_angle_deg)
    gears, a = _set_gears(gs, tr)
    return _paths(gs, tr, gears, a)[kind][0], tr


def beta0_deg(gs: GearSet, kind: str) -> float:
    """Self-consistent critical helix angle of one mesh kind: the root of B tan(beta_b(beta)) = g(beta).

    Both sides depend on beta (through m_t and alpha_t), which the paper's explicit (P17) ignores.
    The root does not depend on the set's own helix angle, so it is cached on the tooth geometry.
    """
    if gs.is_planetary:
        teeth = (gs.z_sun, gs.z_planet, gs.z_ring)
    else:
        teeth = (gs.z_pinion, gs.z_gear)
    return _beta0_cached(gs.topology, teeth, gs.module_mm, gs.pressure_angle_deg, gs.face_width_mm,
                         gs.addendum_coef, kind)


@lru_cache(maxsize=4096)
def _beta0_cached(topology, teeth, module_mm, pressure_angle_deg, face_width_mm, addendum_coef, kind):
    if topology == "planetary":
        gs = GearSet(topology=topology, z_sun=teeth[0], z_planet=teeth[1], z_ring=teeth[2], module_mm=module_mm,
                     pressure_angle_deg=pressure_angle_deg, face_width_mm=face_width_mm,
                     addendum_coef=addendum_coef)
    else:
        gs = GearSet(topology=topology, n_planets=None, z_pinion=teeth[0], z_gear=teeth[1], module_mm=module_mm,
                     pressure_angle_deg=pressure_angle_deg, face_width_mm=face_width_mm,
                     addendum_coef=addendum_coef)
    B = gs.face_width_mm

    def f(beta_deg: float) -> float:
        g, tr = _path_length(gs, beta_deg, kind)
        return B * math.tan(tr.beta_b) - g

    lo, hi = 0.0, 89.0
    if f(hi) <= 0.0:
        return float("nan")
    # f(0) = -g < 0; scan for the first sign change so brentq has a clean bracket.
    grid = [lo + (hi - lo) * i / 64 for i in range(65)]
    prev = grid[0]
    for b in grid[1:]:
        if f(b) > 0.0:
            return brentq(f, prev, b, xtol=1e-13, rtol=1e-15, maxiter=200)
        prev = b
    return float("nan")


def classify_case(eps_alpha: float, eps_beta: float) -> int:
    if abs(eps_beta - eps_alpha) <= CASE2_REL_TOL * eps_alpha:
        return 2
    return 1 if eps_beta < eps_alpha else 3


def geometry(gs: GearSet) -> Geometry:
    """All derived geometry of a gear set (docs/model.md section 1)."""
    tr = transverse(gs.module_mm, gs.pressure_angle_deg, gs.helix_angle_deg)
    gears, a = _set_gears(gs, tr)
    B = gs.face_width_mm
    eps_beta = B * math.tan(tr.beta_b) / tr.p_bt
    meshes = {}
    for kind, (g, ap) in _paths(gs, tr, gears, a).items():
        eps_alpha = g / tr.p_bt
        meshes[kind] = MeshGeometry(
            kind=kind, internal=(kind == "rp"), g=g, eps_alpha=eps_alpha, eps_beta=eps_beta, ap=ap,
            beta0_deg=beta0_deg(gs, kind),
            beta0_paper_deg=math.degrees(math.atan(eps_alpha * tr.p_bt / B)),
            case=classify_case(eps_alpha, eps_beta))
    return Geometry(transverse=tr, gears=gears, center_distance=a, meshes=meshes, face_width=B)


def check_gearset(gs: GearSet) -> Geometry:
    """Raise InputError naming the field for an unphysical set; return its geometry otherwise."""
    if gs.is_planetary:
        if gs.z_ring != gs.z_sun + 2 * gs.z_planet:
            raise InputError(f"tooth numbers are not concentric: z_ring must be z_sun + 2 z_planet = "
                             f"{gs.z_sun + 2 * gs.z_planet}, got {gs.z_ring}", key="z_ring")
        n = gs.n_planets
        if gs.planet_angles_deg is None:
            if (gs.z_sun + gs.z_ring) % n != 0:
                raise InputError(f"{n} planets cannot be equally spaced: (z_sun + z_ring) / n_planets = "
                                 f"{gs.z_sun + gs.z_ring}/{n} is not an integer (give planet_angles_deg)",
                                 key="n_planets")
        else:
            ang = gs.planet_angles_deg
            if len(ang) != n:
                raise InputError(f"expected {n} angles (n_planets), got {len(ang)}", key="planet_angles_deg")
            if abs(ang[0]) > 1e-9:
                raise InputError("the first planet defines the reference: its angle must be 0",
                                 key="planet_angles_deg[0]")
            for i, psi in enumerate(ang):
                turns = (gs.z_sun + gs.z_ring) * psi / 360.0
                if abs(turns - round(turns)) > 1e-6:
                    raise InputError(f"planet at {psi:g} deg cannot be assembled: (z_sun + z_ring) psi / 360 "
                                     f"= {turns:.6g} is not an integer", key=f"planet_angles_deg[{i}]")
    if gs.halves == 1 and gs.stagger != 0.0:
        raise InputError("stagger needs two helix halves (halves: 2)", key="stagger")
    geo = geometry(gs)
    # Tip circles must lie above the base circles and the path of contact inside the interference limits.
    for name, gear in geo.gears.items():
        if gear.r_a <= gear.r_b:
            raise InputError(f"{name} tip radius {gear.r_a:.3f} mm is not above its base radius "
                             f"{gear.r_b:.3f} mm", key="addendum_coef")
        if not gear.internal and gear.r_f <= 0.0:
            raise InputError(f"{name} root radius is not positive", key="module_mm")
    tr = geo.transverse
    a = geo.center_distance
    limit = a * math.sin(tr.alpha_t)
    if gs.is_planetary:
        checks = [("sun", geo.gears["sun"], limit), ("planet", geo.gears["planet"], limit)]
        planet, ring = geo.gears["planet"], geo.gears["ring"]
        # The ring's tip contact must not pass the planet's base tangent point (internal interference).
        if _tip_reach(ring) < limit:
            raise InputError("ring tip interferes with the planet flank below its base circle "
                             "(increase z_planet or reduce addendum_coef)", key="addendum_coef")
        if gs.n_planets > 1:
            angles = (gs.planet_angles_deg if gs.planet_angles_deg is not None
                      else [360.0 * i / gs.n_planets for i in range(gs.n_planets)])
            sorted_a = sorted(x % 360.0 for x in angles)
            gaps = [(sorted_a[(i + 1) % len(sorted_a)] - sorted_a[i]) % 360.0 for i in range(len(sorted_a))]
            min_gap = math.radians(min(gaps))
            if 2.0 * a * math.sin(min_gap / 2.0) <= 2.0 * planet.r_a:
                raise InputError(f"neighbouring planets collide: tip diameter {2 * planet.r_a:.1f} mm exceeds "
                                 f"their spacing {2 * a * math.sin(min_gap / 2):.1f} mm", key="n_planets")
    else:
        checks = [("pinion", geo.gears["pinion"], limit), ("gear", geo.gears["gear"], limit)]
    for name, gear, lim in checks:
        if _tip_reach(gear) > lim + 1e-12:
            raise InputError(f"{name} tip passes the interference point of its mate (undercut or tip "
                             f"interference; increase the tooth numbers or reduce addendum_coef)",
                             key="addendum_coef")
    for kind, mesh in geo.meshes.items():
        # Helical teeth keep a tooth pair in contact while eps_alpha + eps_beta >= 1 (ISO 6336-1's
        # total contact ratio); for spur teeth eps_beta = 0 and this is eps_alpha >= 1.
        sfx = f"_{kind}" if kind else ""
        total = mesh.eps_alpha + mesh.eps_beta
        if total < 1.0:
            what = (f"contact ratio eps_alpha{sfx} = {mesh.eps_alpha:.4f} is below 1" if mesh.eps_beta == 0.0 else
                    f"total contact ratio eps_alpha{sfx} + eps_beta = {total:.4f} is below 1")
            raise InputError(f"{what} (the mesh would lose contact between tooth pairs)", key="addendum_coef")
    return geo


def mesh_frequency_rad_s(gs: GearSet) -> float:
    """omega_m: one mesh frequency shared by both kinds (ring fixed, sun input; docs/model.md (2.8))."""
    omega_in = 2.0 * math.pi * gs.speed_rpm / 60.0
    if gs.is_planetary:
        omega_c = omega_in * gs.z_sun / (gs.z_sun + gs.z_ring)
        return gs.z_sun * (omega_in - omega_c)
    return gs.z_pinion * omega_in


def mesh_frequency_per_rpm_hz(gs: GearSet) -> float:
    """f_m / n: mesh frequency in Hz per r/min of input speed."""
    if gs.is_planetary:
        return gs.z_sun * gs.z_ring / (gs.z_sun + gs.z_ring) / 60.0
    return gs.z_pinion / 60.0
