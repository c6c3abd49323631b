"""Gear sets from presets, YAML files, mappings and command-line overrides, validated whole.

:mod:`herringbone.parameters.gearset` owns the parameter object and checks each value on its own; this
module reads the sources (the presets shipped in ``herringbone/parameters/presets``, a YAML file, a
mapping) and checks that the set can be built: its tooth geometry (docs/model.md section 1) and, for
``model: translational``, its supports (docs/model.md section 8).
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from herringbone.errors import InputError, brief, nearest
from herringbone.model.geometry import check_gearset
from herringbone.model.translational import check_translational
from herringbone.parameters.gearset import PARAMETER_NAMES, GearSet, gearset_from_values
from herringbone.parameters.yamlio import load_yaml_file, load_yaml_text, parse_scalar


def gearset_from_mapping(data: Mapping[str, Any], *, source: str | None = None,
                         lines: dict | None = None, check_physics: bool = True) -> GearSet:
    """Build and validate a GearSet from a mapping of docs/model.md section 7 names.

    Raises :class:`InputError` naming the key for an unknown name (with the nearest valid one), a wrong
    type, a value out of range, a parameter of the other topology, a missing required value, or (with
    ``check_physics``) an unphysical set (:func:`herringbone.model.geometry.check_gearset`,
    :func:`herringbone.model.translational.check_translational`).
    """
    gs = gearset_from_values(data, source=source, lines=lines)
    if check_physics:
        try:
            check_gearset(gs)
            if gs.is_translational:
                check_translational(gs)
        except InputError as exc:
            raise exc.located(source=source, lines=lines) from None
    return gs


# ---------------------------------------------------------------------------------------- presets
def preset_names() -> list[str]:
    folder = resources.files("herringbone.parameters") / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def _preset_path(name: str):
    return resources.files("herringbone.parameters") / "presets" / f"{name}.yaml"


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` from the command line; the value is read as YAML (numbers, lists, strings)."""
    if "=" not in text:
        raise InputError(f"expected key=value, got {brief(text)}", source="--set")
    key, raw = text.split("=", 1)
    key = key.strip()
    try:
        value = parse_scalar(raw) if raw.strip() else None
    except yaml.YAMLError:
        value = raw
    return key, value


def gearset_mapping(spec: str | Mapping[str, Any]) -> tuple[dict[str, Any], str, dict]:
    """The raw parameter mapping of a preset name, a YAML file or an inline mapping, with its source."""
    if isinstance(spec, Mapping):
        return dict(spec), "<inline>", {}
    path = Path(spec)
    if spec.endswith((".yaml", ".yml")) or path.exists():
        data, lines = load_yaml_file(path)
        src = str(spec)
    else:
        res = _preset_path(spec)
        if not res.is_file():
            hint = nearest(spec, preset_names())
            raise InputError(f"unknown preset or file '{spec}'"
                             + (f" (did you mean '{hint}'?)" if hint else "")
                             + f"; presets: {', '.join(preset_names())}", source="GEARSET")
        text = res.read_text(encoding="utf-8")
        data, lines = load_yaml_text(text, f"preset {spec}")
        src = f"preset {spec}"
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise InputError("expected a mapping of gear-set parameters", source=src)
    return dict(data), src, lines


def load_gearset(spec: str | Mapping[str, Any], overrides: Mapping[str, Any] | None = None,
                 *, override_source: str = "--set") -> GearSet:
    """A validated GearSet from a preset name, a YAML path or a mapping, with overrides applied."""
    data, src, lines = gearset_mapping(spec)
    base = gearset_from_mapping(data, source=src, lines=lines)
    if not overrides:
        return base
    merged = base.to_dict()
    for key, value in overrides.items():
        if key not in PARAMETER_NAMES:
            hint = nearest(str(key), PARAMETER_NAMES)
            raise InputError("unknown parameter" + (f" (did you mean '{hint}'?)" if hint else ""),
                             source=override_source, key=str(key))
        merged[key] = value
    return gearset_from_mapping(merged, source=f"{src} with {override_source}")


