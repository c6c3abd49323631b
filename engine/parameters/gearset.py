"""Gear-set parameters: one immutable, validated object per variant (docs/model.md sections 1-4, names of section 7).

A :class:`GearSet` holds the physical parameters and the operating point of one planetary set or one
gear pair, in the user-facing units of docs/model.md section 7 (mm, um, deg, r/min, N*m, GN/m, kg*m^2).
It is built from a mapping (a preset, a YAML file, ``--set`` overrides, a study row) by
:func:`gearset_from_mapping`, which checks names, types and ranges and then the physics (concentric
tooth numbers, equal spacing, contact ratio, tip interference) through :mod:`herringbone.model.geometry`.
Conversion to SI happens in :mod:`herringbone.model.geometry` and :mod:`herringbone.model.assembly`, never here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

from herringbone.errors import InputError, brief, nearest

TOPOLOGIES = ("planetary", "pair")
WAVEFORMS = ("trapezoid", "sinusoid", "constant")
SINUSOID_PHASES = ("aligned", "sine")
MESH_DAMPING = ("always", "contact")


@dataclass(frozen=True)
class GearSet:
    """One gear set and its operating point. Field names and units: docs/model.md section 7.

    Per-half quantities (``face_width_mm``, inertias of sun, planet, pinion and gear) refer to one
    helix half; with ``halves: 1`` the single half is the whole gear. ``None`` marks a parameter that
    does not apply to the topology, or one derived on demand (``sinusoid_ratio_*``, ``gamma_rs``).
    """

    topology: str = "planetary"
    halves: int = 2
    # --- planetary tooth numbers and layout
    n_planets: int | None = 3
    planet_angles_deg: tuple[float, ...] | None = None
    z_sun: int | None = None
    z_planet: int | None = None
    z_ring: int | None = None
    # --- pair tooth numbers
    z_pinion: int | None = None
    z_gear: int | None = None
    # --- tooth geometry (normal module and pressure angle; face width of one half)
    module_mm: float = 4.0
    pressure_angle_deg: float = 20.0
    helix_angle_deg: float = 16.0
    face_width_mm: float = 20.0
    addendum_coef: float = 1.0
    gap_mm: float = 40.0
    # --- mesh stiffness of one half-mesh; a number in GN/m or "iso" (ISO 6336-1 estimate)
    k_mean_sp_gn_m: float | str | None = None
    k_mean_rp_gn_m: float | str | None = None
    k_mean_gn_m: float | str | None = None
    iso_single_stiffness_n_mm_um: float = 14.0
    # --- twist coupling of the two halves of one body (N*m/rad)
    twist_stiffness_sun_nm_rad: float | None = None
    twist_stiffness_planet_nm_rad: float | None = None
    twist_stiffness_pinion_nm_rad: float | None = None
    twist_stiffness_gear_nm_rad: float | None = None
    # --- inertias (one half) and masses
    inertia_sun_kgm2: float | None = None
    inertia_planet_kgm2: float | None = None
    inertia_carrier_kgm2: float | None = None
    mass_planet_kg: float | None = None
    inertia_pinion_kgm2: float | None = None
    inertia_gear_kgm2: float | None = None
    # --- damping
    damping_ratio_mesh: float = 0.02
    damping_ratio_twist: float = 0.02
    mesh_damping: str = "always"
    # --- nonlinearity and load
    backlash_um: float = 0.0
    torque_nm: float = 1000.0
    speed_rpm: float = 6000.0
    # --- excitation
    te_amplitude_um: float = 0.0
    te_phase_deg: float = 0.0
    waveform: str = "trapezoid"
    sinusoid_ratio_sp: float | None = None
    sinusoid_ratio_rp: float | None = None
    sinusoid_ratio: float | None = None
    sinusoid_phase: str = "aligned"
    stagger: float = 0.0
    gamma_rs: float | None = None
    # --- translational model (docs/model.md, "Translational model"). Support stiffnesses in N/m (the
    # ring's torsional one in N*m/rad) or "rigid" (the coordinate is removed); 0 = floating.
    model: str = "rotational"
    bearing_stiffness_sun_n_m: float | str = "rigid"
    bearing_stiffness_carrier_n_m: float | str = "rigid"
    bearing_stiffness_planet_n_m: float | str = "rigid"
    bearing_stiffness_ring_n_m: float | str = "rigid"
    axial_stiffness_sun_n_m: float | str = "rigid"
    axial_stiffness_planet_n_m: float | str = "rigid"
    axial_stiffness_ring_n_m: float | str = "rigid"
    torsional_stiffness_ring_nm_rad: float | str = "rigid"
    damping_ratio_bearing: float = 0.02
    mass_sun_kg: float | None = None
    mass_carrier_kg: float | None = None
    mass_ring_kg: float | None = None
    inertia_ring_kgm2: float | None = None
    planet_pin_error_radial_um: tuple[float, ...] | None = None
    planet_pin_error_tangential_um: tuple[float, ...] | None = None
    # lumped overrides of the derived geometry (None: derived from the teeth)
    base_radius_sun_mm: float | None = None
    base_radius_planet_mm: float | None = None
    base_radius_ring_mm: float | None = None
    carrier_radius_mm: float | None = None
    operating_pressure_angle_deg: float | None = None
    # translational pair (topology: pair): lateral bearings and axial supports of pinion and gear
    bearing_stiffness_pinion_n_m: float | str = "rigid"
    bearing_stiffness_gear_n_m: float | str = "rigid"
    axial_stiffness_pinion_n_m: float | str = "rigid"
    axial_stiffness_gear_n_m: float | str = "rigid"
    mass_pinion_kg: float | None = None
    mass_gear_kg: float | None = None

    # ------------------------------------------------------------------ convenience
    def replace(self, **changes: Any) -> GearSet:
        """A copy with some parameters changed, each value checked as in a mapping; whether the set can be
        built is checked where it is built (:func:`herringbone.model.assembly.assemble`) or loaded
        (:func:`herringbone.parameters.loading.load_gearset`)."""
        data = self.to_dict()
        data.update(changes)
        return gearset_from_values(data)

    def to_dict(self, *, drop_none: bool = False) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                v = list(v)
            if drop_none and v is None:
                continue
            out[f.name] = v
        return out

    @property
    def is_planetary(self) -> bool:
        return self.topology == "planetary"

    @property
    def is_translational(self) -> bool:
        return self.model == "translational"

    @property
    def kinds(self) -> tuple[str, ...]:
        """Mesh kinds: ``sp`` and ``rp`` for a planetary set, one unnamed kind for a pair."""
        return ("sp", "rp") if self.is_planetary else ("",)


# Which parameters belong to which topology (the rest are shared).
_PLANETARY_ONLY = {
    "n_planets", "planet_angles_deg", "z_sun", "z_planet", "z_ring", "k_mean_sp_gn_m",
    "k_mean_rp_gn_m", "twist_stiffness_sun_nm_rad", "twist_stiffness_planet_nm_rad",
    "inertia_sun_kgm2", "inertia_planet_kgm2", "inertia_carrier_kgm2", "mass_planet_kg",
    "sinusoid_ratio_sp", "sinusoid_ratio_rp", "gamma_rs",
}
_PAIR_ONLY = {
    "z_pinion", "z_gear", "k_mean_gn_m", "twist_stiffness_pinion_nm_rad",
    "twist_stiffness_gear_nm_rad", "inertia_pinion_kgm2", "inertia_gear_kgm2", "sinusoid_ratio",
}
_REQUIRED = {
    "planetary": ("z_sun", "z_planet", "z_ring", "k_mean_sp_gn_m", "k_mean_rp_gn_m",
                  "inertia_sun_kgm2", "inertia_planet_kgm2", "inertia_carrier_kgm2", "mass_planet_kg"),
    "pair": ("z_pinion", "z_gear", "k_mean_gn_m", "inertia_pinion_kgm2", "inertia_gear_kgm2"),
}
_TWIST = {
    "planetary": ("twist_stiffness_sun_nm_rad", "twist_stiffness_planet_nm_rad"),
    "pair": ("twist_stiffness_pinion_nm_rad", "twist_stiffness_gear_nm_rad"),
}
PARAMETER_NAMES: tuple[str, ...] = tuple(f.name for f in fields(GearSet))

# The integer parameters: the one list (study designs round generated levels of these).
INTEGER_PARAMETERS: tuple[str, ...] = ("halves", "n_planets", "z_sun", "z_planet", "z_ring", "z_pinion", "z_gear")
_INT = frozenset(INTEGER_PARAMETERS)
_CHOICE = {"topology": TOPOLOGIES, "waveform": WAVEFORMS, "sinusoid_phase": SINUSOID_PHASES,
           "mesh_damping": MESH_DAMPING}
_STIFFNESS = {"k_mean_sp_gn_m", "k_mean_rp_gn_m", "k_mean_gn_m"}
# (lower, lower inclusive, upper, upper inclusive) for numeric parameters
_RANGE: dict[str, tuple[float | None, bool, float | None, bool]] = {
    "halves": (1, True, 2, True),
    "n_planets": (1, True, 32, True),
    "z_sun": (5, True, None, False), "z_planet": (5, True, None, False),
    "z_ring": (10, True, None, False), "z_pinion": (5, True, None, False), "z_gear": (5, True, None, False),
    "module_mm": (0.0, False, None, False),
    "pressure_angle_deg": (0.0, False, 45.0, False),
    "helix_angle_deg": (0.0, True, 90.0, False),
    "face_width_mm": (0.0, False, None, False),
    "addendum_coef": (0.0, False, 2.0, True),
    "gap_mm": (0.0, True, None, False),
    "iso_single_stiffness_n_mm_um": (0.0, False, None, False),
    "k_mean_sp_gn_m": (0.0, False, None, False), "k_mean_rp_gn_m": (0.0, False, None, False),
    "k_mean_gn_m": (0.0, False, None, False),
    "twist_stiffness_sun_nm_rad": (0.0, False, None, False),
    "twist_stiffness_planet_nm_rad": (0.0, False, None, False),
    "twist_stiffness_pinion_nm_rad": (0.0, False, None, False),
    "twist_stiffness_gear_nm_rad": (0.0, False, None, False),
    "inertia_sun_kgm2": (0.0, False, None, False), "inertia_planet_kgm2": (0.0, False, None, False),
    "inertia_carrier_kgm2": (0.0, True, None, False), "mass_planet_kg": (0.0, True, None, False),
    "inertia_pinion_kgm2": (0.0, False, None, False), "inertia_gear_kgm2": (0.0, False, None, False),
    "damping_ratio_mesh": (0.0, True, 1.0, False), "damping_ratio_twist": (0.0, True, 1.0, False),
    "backlash_um": (0.0, True, 1000.0, True),
    "torque_nm": (0.0, False, None, False),
    "speed_rpm": (0.0, False, 1e6, True),
    "te_amplitude_um": (0.0, True, 1000.0, True),
    "te_phase_deg": (None, False, None, False),
    "sinusoid_ratio_sp": (0.0, True, 1.0, False), "sinusoid_ratio_rp": (0.0, True, 1.0, False),
    "sinusoid_ratio": (0.0, True, 1.0, False),
    "stagger": (None, False, None, False),
    "gamma_rs": (None, False, None, False),
}


def _check_number(name: str, value: Any) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind = "an integer" if name in _INT else "a number"
        raise InputError(f"expected {kind}, got {brief(value)}", key=name)
    if name in _INT:
        if isinstance(value, float):
            if not value.is_integer():
                raise InputError(f"expected an integer, got {brief(value)}", key=name)
            value = int(value)
    else:
        value = float(value)
        if not math.isfinite(value):
            raise InputError(f"expected a finite number, got {brief(value)}", key=name)
    lo, lo_inc, hi, hi_inc = _RANGE.get(name, (None, False, None, False))
    if lo is not None and (value < lo or (value == lo and not lo_inc)):
        rel = ">=" if lo_inc else ">"
        raise InputError(f"must be {rel} {lo:g}, got {value:g}", key=name)
    if hi is not None and (value > hi or (value == hi and not hi_inc)):
        rel = "<=" if hi_inc else "<"
        raise InputError(f"must be {rel} {hi:g}, got {value:g}", key=name)
    return value


def check_value(name: str, value: Any) -> Any:
    """One parameter's value checked on its own (type, range, choices); InputError with the key."""
    if value is None:
        return None
    if name in TRANSLATIONAL_NAMES:
        return _coerce_translational(name, value)
    if name in _CHOICE:
        if not isinstance(value, str) or value not in _CHOICE[name]:
            raise InputError(f"must be one of {', '.join(_CHOICE[name])}, got {brief(value)}", key=name)
        return value
    if name in _STIFFNESS and isinstance(value, str):
        if value != "iso":
            raise InputError(f"expected a stiffness in GN/m or 'iso', got {brief(value)}", key=name)
        return value
    if name == "planet_angles_deg":
        if not isinstance(value, (list, tuple)) or not value:
            raise InputError("expected a non-empty list of angles in degrees", key=name)
        out = []
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"expected a number, got {brief(v)}", key=f"{name}[{i}]")
            out.append(float(v))
        return tuple(out)
    return _check_number(name, value)

# ------------------------------------------------------------------ translational model parameters
# docs/model.md, "Translational model". Kept apart from the rotational names above: each support
# stiffness takes a number (N/m; the ring's torsional support N*m/rad) >= 0 or "rigid".
MODELS = ("rotational", "translational")
SUPPORT_STIFFNESS_NAMES = (
    "bearing_stiffness_sun_n_m", "bearing_stiffness_carrier_n_m", "bearing_stiffness_planet_n_m",
    "bearing_stiffness_ring_n_m", "axial_stiffness_sun_n_m", "axial_stiffness_planet_n_m",
    "axial_stiffness_ring_n_m", "torsional_stiffness_ring_nm_rad",
    "bearing_stiffness_pinion_n_m", "bearing_stiffness_gear_n_m", "axial_stiffness_pinion_n_m",
    "axial_stiffness_gear_n_m",
)
PIN_ERROR_NAMES = ("planet_pin_error_radial_um", "planet_pin_error_tangential_um")
LUMPED_NAMES = ("base_radius_sun_mm", "base_radius_planet_mm", "base_radius_ring_mm", "carrier_radius_mm",
                "operating_pressure_angle_deg")
_TR_POSITIVE = ("mass_sun_kg", "mass_carrier_kg", "mass_ring_kg", "inertia_ring_kgm2", "mass_pinion_kg", "mass_gear_kg",
                "base_radius_sun_mm", "base_radius_planet_mm", "base_radius_ring_mm", "carrier_radius_mm")
TRANSLATIONAL_NAMES = frozenset(("model", "damping_ratio_bearing", "operating_pressure_angle_deg")
                                + SUPPORT_STIFFNESS_NAMES + PIN_ERROR_NAMES + _TR_POSITIVE)


def _tr_number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"expected a finite number, got {value!r}", key=name)
    return float(value)


def _coerce_translational(name: str, value: Any) -> Any:
    if name == "model":
        if not isinstance(value, str) or value not in MODELS:
            raise InputError(f"must be one of {', '.join(MODELS)}, got {value!r}", key=name)
        return value
    if name in SUPPORT_STIFFNESS_NAMES:
        if isinstance(value, str):
            if value != "rigid":
                raise InputError(f"expected a stiffness >= 0 or 'rigid', got {value!r}", key=name)
            return value
        v = _tr_number(name, value)
        if v < 0.0:
            raise InputError(f"a support stiffness must be >= 0 (0 = floating) or 'rigid', got {v:g}", key=name)
        return v
    if name in PIN_ERROR_NAMES:
        if not isinstance(value, (list, tuple)):
            raise InputError(f"expected a list of one error per planet (um), got {value!r}", key=name)
        return tuple(_tr_number(f"{name}[{i}]", v) for i, v in enumerate(value))
    v = _tr_number(name, value)
    if name == "damping_ratio_bearing" and not 0.0 <= v < 1.0:
        raise InputError(f"must be >= 0 and < 1, got {v:g}", key=name)
    if name == "operating_pressure_angle_deg" and not 0.0 < v < 60.0:
        raise InputError(f"must be > 0 and < 60, got {v:g}", key=name)
    if name in _TR_POSITIVE and v <= 0.0:
        raise InputError(f"must be > 0, got {v:g}", key=name)
    return v


def _check_translational(values: dict[str, Any], topology: str) -> None:
    """Names of the translational model that the chosen model or topology cannot use."""
    model = values.get("model", "rotational")
    given = [k for k in TRANSLATIONAL_NAMES if k != "model" and values.get(k) is not None]
    # Support stiffnesses default to 'rigid' and travel with every set (to_dict); masses, pin errors and
    # lumped geometry of the other topology are refused.
    for key in sorted(given):
        if key == "damping_ratio_bearing" or key in SUPPORT_STIFFNESS_NAMES:
            continue
        if (key in ("mass_pinion_kg", "mass_gear_kg")) != (topology == "pair"):
            raise InputError(f"not a parameter of topology '{topology}'", key=key)
    if model == "rotational":
        # Support stiffnesses and masses describe the hardware and may sit in a preset unused; pin errors
        # and lumped geometry would change the answer, so they are refused rather than silently ignored.
        for key in PIN_ERROR_NAMES + LUMPED_NAMES:
            if values.get(key) is not None:
                raise InputError("used only by model: translational (the rotational model has rigid pins "
                                 "and the tooth geometry)", key=key)
        return
    n = values.get("n_planets", 3)
    for key in PIN_ERROR_NAMES:
        errs = values.get(key)
        if errs is not None and len(errs) != n:
            raise InputError(f"expected {n} values (one per planet, n_planets), got {len(errs)}", key=key)



def gearset_from_values(data: Mapping[str, Any], *, source: str | None = None,
                        lines: dict | None = None) -> GearSet:
    """A GearSet from a mapping of docs/model.md section 7 names, each value checked on its own.

    Raises :class:`InputError` naming the key for an unknown name (with the nearest valid one), a wrong
    type, a value out of range, a parameter of the other topology or a missing required value. Whether
    the set can be built (tooth geometry, supports) is checked by
    :func:`herringbone.parameters.loading.gearset_from_mapping`.
    """
    try:
        if not isinstance(data, Mapping):
            raise InputError(f"expected a mapping of gear-set parameters, got {type(data).__name__}")
        topology = data.get("topology", "planetary")
        topology = check_value("topology", topology)
        values: dict[str, Any] = {}
        for key, value in data.items():
            if not isinstance(key, str) or key not in PARAMETER_NAMES:
                hint = nearest(str(key), PARAMETER_NAMES)
                raise InputError("unknown parameter" + (f" (did you mean '{hint}'?)" if hint else ""),
                                 key=str(key))
            other = _PAIR_ONLY if topology == "planetary" else _PLANETARY_ONLY
            if key in other and value is not None:
                raise InputError(f"not a parameter of topology '{topology}'", key=key)
            values[key] = check_value(key, value)
        if topology == "pair":
            values.setdefault("n_planets", None)
            values["n_planets"] = None
        for key in _REQUIRED[topology]:
            if values.get(key) is None:
                raise InputError("required parameter is missing", key=key)
        halves = values.get("halves", 2)
        for key in _TWIST[topology]:
            if halves == 2 and values.get(key) is None:
                raise InputError("required for a double-helical set (halves: 2)", key=key)
        _check_translational(values, topology)
        return GearSet(**values)
    except InputError as exc:
        raise exc.located(source=source, lines=lines) from None



__all__ = [
    "GearSet", "PARAMETER_NAMES", "TOPOLOGIES", "WAVEFORMS", "gearset_from_values", "INTEGER_PARAMETERS",
    "check_value",
]

