"""Derived quantities of one gear set, under the stable names of docs/model.md section 7 and the README.

Used by ``herringbone inspect`` and by the result tables, so both report the same numbers.
"""

from __future__ import annotations

import math

from herringbone.model.assembly import Model, assemble
from herringbone.model.geometry import mesh_frequency_per_rpm_hz
from herringbone.model.stiffness import default_sinusoid_ratio, tw_extremes, tw_first_harmonic_phase
from herringbone.parameters.gearset import GearSet


def _sfx(kind: str) -> str:
    return f"_{kind}" if kind else ""


def derived_quantities(gs: GearSet | Model) -> dict:
    """Geometry, cases, critical angles, phases, stiffness levels and sizes of one gear set."""
    model = assemble(gs) if isinstance(gs, GearSet) else gs
    gs = model.gearset
    geo = model.geometry
    tr = geo.transverse
    out: dict = {
        "topology": gs.topology,
        "halves": gs.halves,
        "transverse_module_mm": tr.m_t,
        "transverse_pressure_angle_deg": math.degrees(tr.alpha_t),
        "beta_b_deg": math.degrees(tr.beta_b),
        "base_pitch_mm": tr.p_bt,
        "center_distance_mm": geo.center_distance,
        "eps_beta": next(iter(geo.meshes.values())).eps_beta,
    }
    for name, gear in geo.gears.items():
        out[f"pitch_radius_mm_{name}"] = gear.r
        out[f"base_radius_mm_{name}"] = gear.r_b
        out[f"tip_radius_mm_{name}"] = gear.r_a
        out[f"root_radius_mm_{name}"] = gear.r_f
    for k, kind in enumerate(model.kinds):
        mg = geo.meshes[kind]
        s = _sfx(kind)
        out[f"path_of_contact_mm{s}"] = mg.g
        out[f"eps_alpha{s}"] = mg.eps_alpha
        out[f"beta0_deg{s}"] = mg.beta0_deg
        out[f"beta0_paper_deg{s}"] = mg.beta0_paper_deg
        out[f"case{s}"] = mg.case
        km = float(model.k_mean[model.kind_index == k][0])
        lo, hi = tw_extremes(mg.eps_alpha, mg.eps_beta)
        out[f"k_mean{s}_gn_m"] = km / 1e9
        out[f"k_peak{s}_gn_m"] = hi * km / 1e9
        out[f"k_min{s}_gn_m"] = lo * km / 1e9
        out[f"sw_phase_deg{s}"] = math.degrees(tw_first_harmonic_phase(mg.eps_alpha, mg.eps_beta))
        out[f"sinusoid_ratio_default{s}"] = default_sinusoid_ratio(mg.eps_alpha, mg.eps_beta)
        out[f"mesh_damping_n_s_m{s}"] = float(model.c_mesh[model.kind_index == k][0])
        sel = [i for i, kd in enumerate(model.phasing.kinds) if kd == kind and model.phasing.sides[i] == "L"]
        out[f"phase{s}"] = [float(model.delays[i]) for i in sel]
    ph = model.phasing
    if gs.is_planetary:
        out["gamma_s"] = list(ph.gamma_s)
        out["gamma_r"] = list(ph.gamma_r)
        out["gamma_rs"] = ph.gamma_rs
        out["gamma_rs_derived"] = ph.gamma_rs_derived
        out["planet_angles_deg"] = [math.degrees(p) for p in ph.psi_rad]
        out["output_torque_nm"] = model.T1
    else:
        out["output_torque_nm"] = model.T1
    out["stagger"] = ph.stagger
    out["mesh_delays"] = {nm: float(d) for nm, d in zip(ph.names, model.delays)}
    out["mesh_frequency_hz"] = model.omega_m / (2.0 * math.pi)
    out["mesh_period_s"] = model.T_m
    out["mesh_frequency_per_rpm_hz"] = mesh_frequency_per_rpm_hz(gs)
    out["static_force_n"] = model.F0
    out["n_coords"] = model.n_coords
    out["dof"] = model.n_dof
    out["n_meshes"] = model.n_meshes
    out["dof_note"] = (f"{model.n_coords} coordinates less the free rotation of the train (rigid-body mode, "
                       f"G phi = 0): {model.n_dof} vibratory DOF. The paper counts 16 for N = 3 because its "
                       f"12 mesh deflections and 4 twists are not independent.") if gs.is_planetary else (
                       f"{model.n_coords} coordinates less the rigid-body rotation: {model.n_dof} vibratory DOF")
    masses = {nm: float(m) for nm, m in zip(model.coord_names, model.mass)}
    out["equivalent_mass_kg"] = masses
    return out


def summary_columns(model: Model) -> dict:
    """The derived scalar columns of a result row (docs/model.md section 7): the values
    :func:`derived_quantities` gives under the same names, computed alone (a result row needs a dozen of
    its sixty entries, and a study makes one row per variant)."""
    geo = model.geometry
    out = {"beta_b_deg": math.degrees(geo.transverse.beta_b),
           "eps_beta": next(iter(geo.meshes.values())).eps_beta,
           "mesh_frequency_hz": model.omega_m / (2.0 * math.pi)}
    for k, kind in enumerate(model.kinds):
        mg = geo.meshes[kind]
        s = _sfx(kind)
        km = float(model.k_mean[model.kind_index == k][0])
        out[f"eps_alpha{s}"] = mg.eps_alpha
        out[f"beta0_deg{s}"] = mg.beta0_deg
        out[f"beta0_paper_deg{s}"] = mg.beta0_paper_deg
        out[f"case{s}"] = mg.case
        out[f"sw_phase_deg{s}"] = math.degrees(tw_first_harmonic_phase(mg.eps_alpha, mg.eps_beta))
        out[f"k_peak{s}_gn_m"] = tw_extremes(mg.eps_alpha, mg.eps_beta)[1] * km / 1e9
    out["static_force_n"] = model.F0
    out["dof"] = model.n_dof
    return out


