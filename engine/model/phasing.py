"""Mesh phasing of the planets and of the two helix halves (docs/model.md section 2, Parker & Lin 2004).

Every per-mesh quantity is the base waveform of its kind delayed by ``gamma`` mesh periods:
k_m(t) = k_kind(t - gamma_m T_m), e_m(t) likewise. t = 0 is the start of a tooth-pair cycle on sp1L.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

from herringbone.model.geometry import Geometry
from herringbone.parameters.gearset import GearSet


def frac(x: float) -> float:
    """Fractional part in [0, 1), robust to values a rounding error below an integer."""
    f = x - math.floor(x)
    return 0.0 if abs(f - 1.0) < 1e-12 or abs(f) < 1e-12 else f


def planet_angles_rad(gs: GearSet) -> tuple[float, ...]:
    """Carrier angles psi_i of the planets, from planet 1, in the direction of carrier rotation."""
    if gs.planet_angles_deg is not None:
        return tuple(math.radians(a) for a in gs.planet_angles_deg)
    return tuple(2.0 * math.pi * i / gs.n_planets for i in range(gs.n_planets))


def derived_gamma_rs(gs: GearSet, geo: Geometry) -> float:
    """Phase of the ring mesh behind the sun mesh of one planet, from tooth geometry (docs/model.md (2.11)).

    The two meshes use opposite flanks of the planet teeth; their pitch points are diametrically
    opposite, so pitch-point passages coincide for odd z_p and are half a period apart for even z_p.
    Each cycle starts at the start of active contact, AP before its pitch point.
    """
    p = geo.transverse.p_bt
    ap_sp = geo.meshes["sp"].ap
    ap_rp = geo.meshes["rp"].ap
    parity = 0.0 if gs.z_planet % 2 == 1 else 0.5
    return frac(ap_sp / p - ap_rp / p + parity)


@dataclass(frozen=True)
class Phasing:
    """Delays of every half-mesh in mesh periods, in the order of :attr:`names`."""

    names: tuple[str, ...]          # e.g. sp1L, sp1R, ..., rpNR (planetary); L, R (pair)
    kinds: tuple[str, ...]          # "sp" | "rp" | "" per mesh
    planets: tuple[int, ...]        # planet number (1-based; 0 for a pair)
    sides: tuple[str, ...]          # "L" | "R"
    delays: tuple[float, ...]       # gamma_m, mesh periods, in [0, 1)
    psi_rad: tuple[float, ...]      # planet carrier angles
    gamma_s: tuple[float, ...]      # sun-planet phases per planet
    gamma_r: tuple[float, ...]      # ring-planet phases per planet
    gamma_rs: float                 # used (override or derived)
    gamma_rs_derived: float
    stagger: float


def mesh_sides(gs: GearSet) -> tuple[str, ...]:
    return ("L", "R") if gs.halves == 2 else ("L",)


@lru_cache(maxsize=256)
def _mesh_layout(planetary: bool, n_planets: int | None, sides: tuple[str, ...]) -> tuple[tuple, ...]:
    """(names, kinds, planets, sides) of the half-meshes, in the order of the rows of G."""
    names, kinds, planets, sides_out = [], [], [], []
    for kind in (("sp", "rp") if planetary else ("",)):
        for i in range(n_planets if planetary else 1):
            for side in sides:
                names.append(f"{kind}{i + 1}{side}" if planetary else side)
                kinds.append(kind)
                planets.append(i + 1 if planetary else 0)
                sides_out.append(side)
    return tuple(names), tuple(kinds), tuple(planets), tuple(sides_out)


@lru_cache(maxsize=256)
def _planet_phases(psi: tuple[float, ...], z_sun: int, z_ring: int) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(gamma_s, gamma_r) per planet: the tooth counts and carrier angles alone, shared by the sets of a
    design that varies anything else (docs/model.md section 2)."""
    return (tuple(frac(z_sun * p / (2.0 * math.pi)) for p in psi),
            tuple(frac(-z_ring * p / (2.0 * math.pi)) for p in psi))


def phasing(gs: GearSet, geo: Geometry) -> Phasing:
    sides = mesh_sides(gs)
    s = gs.stagger
    delays = []
    names, kinds, planets, sides_out = _mesh_layout(gs.is_planetary, gs.n_planets, sides)
    if gs.is_planetary:
        psi = planet_angles_rad(gs)
        gamma_s, gamma_r = _planet_phases(psi, gs.z_sun, gs.z_ring)
        g_rs_derived = derived_gamma_rs(gs, geo)
        g_rs = g_rs_derived if gs.gamma_rs is None else frac(gs.gamma_rs)
        for kind in ("sp", "rp"):
            for i in range(gs.n_planets):
                base = gamma_s[i] if kind == "sp" else frac(gamma_r[i] + g_rs)
                for side in sides:
                    delays.append(frac(base + (s if side == "R" else 0.0)))
    else:
        psi, gamma_s, gamma_r = (), (), ()
        g_rs = g_rs_derived = 0.0
        for side in sides:
            delays.append(frac(s if side == "R" else 0.0))
    return Phasing(names=names, kinds=kinds, planets=planets, sides=sides_out,
                   delays=tuple(delays), psi_rad=tuple(psi), gamma_s=gamma_s, gamma_r=gamma_r,
                   gamma_rs=g_rs, gamma_rs_derived=g_rs_derived, stagger=s)
