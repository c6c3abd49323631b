"""Packing one variant into the kernel's parameter row (the layout of
:func:`herringbone.integrate.kernels.rk4.param_layout`) and its scaled initial state, in the
dimensionless form of docs/model.md (3.16). The one statement of what each field holds: the structural
part (:func:`structural_row`) is shared with the batched preparation, which computes the same fields
with the same operations for a whole chunk."""

from __future__ import annotations

import numpy as np

from herringbone.model.assembly import Model, static_solution
from herringbone.parameters.run_settings import ResolvedRun

DIVERGENCE_FACTOR = 1e4   # as herringbone.integrate.reference: |delta| beyond 1e4 (max static deflection + b)


def pair_values(model: Model, mat: np.ndarray, pairs) -> np.ndarray:
    vals = np.array([-mat[i, j] for i, j in pairs])
    rebuilt = np.zeros_like(mat)
    for (i, j), k in zip(pairs, vals):
        rebuilt[i, i] += k
        rebuilt[j, j] += k
        rebuilt[i, j] -= k
        rebuilt[j, i] -= k
    # np.allclose(rebuilt, mat, rtol=1e-12, atol=0) for finite matrices, without its per-call overhead
    if not bool(np.all(np.abs(rebuilt - mat) <= 1e-12 * np.abs(mat))):
        raise ValueError("twist matrix is not a sum of two-coordinate springs; the kernel cannot represent it")
    return vals


def initial_state(model: Model, how: str, previous) -> tuple[np.ndarray, np.ndarray]:
    if previous is not None:
        q, qd = (np.asarray(a, dtype=float) for a in previous)
    elif how == "static":
        q, qd = static_solution(model), np.zeros(model.n_coords)
    elif how == "zero":
        q, qd = np.zeros(model.n_coords), np.zeros(model.n_coords)
    else:
        raise ValueError("initial_state 'previous' needs initial_states= from a neighbouring run")
    P = model.projector   # no momentum (and no offset) along the rigid mode (docs/model.md (3.13))
    return P @ q, P @ qd


def structural_row(model: Model, shape, lay: dict) -> np.ndarray:
    """A parameter row with the fields that depend on the model's structure only (masses, G, twist
    pairs, mesh stiffness and damping, delays, waveforms, rigid mode, time scale); the operating point
    (loads, backlash, TE, step, static state, bounds) is filled by :func:`pack_variant` or, for a whole
    chunk at once, by :class:`herringbone.integrate.preparation.Preparation`."""
    row = np.zeros(lay["_size"][0])
    w = model.omega_ref

    def put(name, val):
        o, n = lay[name]
        val = np.atleast_1d(np.asarray(val, dtype=float))
        if val.size != n:
            raise ValueError(f"{name}: expected {n} values, got {val.size}")
        row[o:o + n] = val

    put("minv", 1.0 / model.mass)
    put("gval", np.concatenate([model.G[mi, list(cols)] for mi, cols in enumerate(shape.g_cols)]))
    if shape.translational:
        # docs/model.md (8.11): coast rows, K_t and C_t by entry, the supports' rows for their forces
        put("gcval", np.concatenate([model.G_coast[mi, list(c)] for mi, c in enumerate(shape.gc_cols)]))
        put("ktv", np.array([model.K_t[i, j] for i, j in shape.k_entries]) / (w * w))
        put("ctv", np.array([model.C_t[i, j] for i, j in shape.k_entries]) / w)
        _, A, k, c, _ = model.support_table
        put("sup_g", np.concatenate([A[s, list(cols)] for s, cols in enumerate(shape.sup_cols)] + [np.zeros(0)]))
        put("sup_k", k / (w * w))
        put("sup_c", c / w)
    if shape.pairs:
        put("kt", pair_values(model, model.K_t, shape.pairs) / (w * w))
        put("ct", pair_values(model, model.C_t, shape.pairs) / w)
    put("km", model.k_mean / (w * w))
    put("cm", model.c_mesh / w)
    put("delay", model.delays)
    put("wave_code", [wf.code for wf in model.waveforms])
    put("wave_ea", [wf.ea for wf in model.waveforms])
    put("wave_eb", [wf.eb for wf in model.waveforms])
    put("wave_ratio", [wf.ratio for wf in model.waveforms])
    put("wave_phase", [wf.phase for wf in model.waveforms])
    put("damp_always", 1.0 if model.damping_always else 0.0)
    if shape.translational:
        # P = I - R (R^T M R)^-1 R^T M of docs/model.md (8.12): row k of proj_w gives mode k's content
        R = model.rigid_modes
        MR = model.M @ R
        put("proj_w", np.linalg.solve(R.T @ MR, MR.T).ravel())
        put("phi", R.T.ravel())
    else:
        phi = model.rigid_mode
        put("proj_w", phi * model.mass / float(phi @ (model.mass * phi)))
        put("phi", phi)
    put("t_per_tau", 1.0 / w)
    return row


def structural_rows(models, shape, lay: dict) -> np.ndarray:
    """:func:`structural_row` of each of ``models`` (one kernel shape), as rows of one array: for the
    rotational model every field over the stacked arrays with the same elementwise operations (and the
    same scalar dot product per model), so each row equals its model's structural_row bit for bit."""
    V = len(models)
    size = lay["_size"][0]
    if shape.translational or V < 2:
        return np.array([structural_row(m, shape, lay) for m in models]).reshape(V, size)
    rows = np.zeros((V, size))
    w = np.array([m.omega_ref for m in models])
    ww = w * w

    def put(name, val):
        o, n = lay[name]
        val = np.asarray(val, dtype=float).reshape(V, -1)
        if val.shape[1] != n:
            raise ValueError(f"{name}: expected {n} values, got {val.shape[1]}")
        rows[:, o:o + n] = val

    mass = np.array([m.mass for m in models])
    G = np.array([m.G for m in models])
    put("minv", 1.0 / mass)
    put("gval", np.concatenate([G[:, mi, list(cols)] for mi, cols in enumerate(shape.g_cols)], axis=1))
    if shape.pairs:
        put("kt", _pair_values_stacked(np.array([m.K_t for m in models]), shape.pairs) / ww[:, None])
        put("ct", _pair_values_stacked(np.array([m.C_t for m in models]), shape.pairs) / w[:, None])
    put("km", np.array([m.k_mean for m in models]) / ww[:, None])
    put("cm", np.array([m.c_mesh for m in models]) / w[:, None])
    put("delay", np.array([m.delays for m in models]))
    for f in ("code", "ea", "eb", "ratio", "phase"):
        put(f"wave_{f}", [[getattr(wf, f) for wf in m.waveforms] for m in models])
    put("damp_always", [1.0 if m.damping_always else 0.0 for m in models])
    phi = np.array([m.rigid_mode for m in models])
    den = np.array([float(m.rigid_mode @ (m.mass * m.rigid_mode)) for m in models])
    put("proj_w", phi * mass / den[:, None])
    put("phi", phi)
    put("t_per_tau", 1.0 / w)
    return rows


def _pair_values_stacked(mats: np.ndarray, pairs) -> np.ndarray:
    """:func:`pair_values` of stacked matrices (V, n, n): (V, pairs), the same sums in the same order."""
    ii = [i for i, _ in pairs]
    jj = [j for _, j in pairs]
    vals = -mats[:, ii, jj]
    rebuilt = np.zeros_like(mats)
    for p, (i, j) in enumerate(pairs):
        k = vals[:, p]
        rebuilt[:, i, i] += k
        rebuilt[:, j, j] += k
        rebuilt[:, i, j] -= k
        rebuilt[:, j, i] -= k
    if not bool(np.all(np.abs(rebuilt - mats) <= 1e-12 * np.abs(mats))):
        raise ValueError("twist matrix is not a sum of two-coordinate springs; the kernel cannot represent it")
    return vals


def pack_variant(model: Model, run: ResolvedRun, shape, previous=None) -> tuple[np.ndarray, np.ndarray]:
    """(real parameter row, initial scaled state) of one variant, in the kernel's layout."""
    from herringbone.integrate.kernels.rk4 import param_layout

    lay = param_layout(shape)
    pr = structural_row(model, shape, lay)
    L, w = model.length_scale_m, model.omega_ref

    def put(name, val):
        o, n = lay[name]
        val = np.atleast_1d(np.asarray(val, dtype=float))
        if val.size != n:
            raise ValueError(f"{name}: expected {n} values, got {val.size}")
        pr[o:o + n] = val

    put("fext", model.f_ext / (L * w * w))
    b = model.backlash_m
    put("b", b / L)
    put("te_a", model.te_amplitude_m / L)
    put("te_r", model.te_amplitude_m * model.omega_m / (L * w))
    put("te_phi", model.te_phase_rad)
    put("h", run.step_s(model.T_m) * w)
    put("f0", model.F0 / (L * w * w))
    d_static = model.G @ static_solution(model)
    if shape.translational:
        d_static = d_static + model.delta0
        put("d0", model.delta0 / L)
        put("sup_s0", model.support_table[4] / L)
    bound = DIVERGENCE_FACTOR * (np.abs(d_static).max() + b) / L
    put("bound_x", 10.0 * bound)
    put("bound_d", bound)
    put("dstat", d_static / L)
    q0, qd0 = initial_state(model, run.initial_state, previous)
    return pr, np.concatenate([q0 / L, qd0 / (L * w)])
