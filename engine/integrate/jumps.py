"""Spur stiffness jumps and the RK4 steps that contain them (docs/model.md (5.21)).

A spur mesh's stiffness (docs/model.md (2.4)) is piecewise constant in time: it jumps where a tooth pair
enters or leaves contact. A classical RK4 step across a jump is only first-order accurate, so every
integrator of the project (the ensemble kernel, the numpy reference, the shooting kernel) integrates a
step that contains jumps as consecutive RK4 sub-steps between them, each with the stiffness of its own
plateau. The jump instants are fixed within the mesh period, so they are known before the run.

The kernels compute the same split points in the same floating-point operations as this module, from
the same parameters (the delays gamma_m and the waveform's ea, eb): candidates sorted by repeated
minimum, a split skipped within :data:`JUMP_TOL` of the step's ends or of the previous split.
"""

from __future__ import annotations

import math

import numpy as np

# Splits closer than this (in steps) to a step end or to the previous split are dropped: a sub-step that
# short changes nothing at double precision, and a jump on a grid point is already taken from the right.
JUMP_TOL = 1e-9


def jump_bases(model) -> np.ndarray:
    """Positions in [0, 1) of the mesh period (``base`` = u + gamma_m, docs/model.md (2.9)) where the
    stiffness of some half-mesh jumps, one entry per (half-mesh, jump); empty without spur jumps."""
    out = []
    for mi, kind in enumerate(np.asarray(model.kind_index)):
        for w in model.waveforms[int(kind)].jumps:
            v = float(model.delays[mi]) + w
            out.append(v - math.floor(v))
    return np.asarray(out, dtype=float)


def has_jumps(model) -> bool:
    """Whether any half-mesh of the model has a spur stiffness jump."""
    return any(wf.jumps for wf in model.waveforms)


def step_cuts(bases: np.ndarray, r: int, steps_per_period: int) -> tuple[list[float], bool, bool]:
    """How step r of S meets the jumps at ``bases``: (the sorted split points theta in (0, 1), whether a
    jump sits on the step's end, whether the step must be sub-stepped at all).

    A jump on the step's end (or within JUMP_TOL of it; the end of the last step is the next period's
    start) splits nothing, but the step's last stage must read the plateau it ends on, not the grid
    value after the jump; a jump just after the step's start likewise for its first stage."""
    S = float(steps_per_period)
    pos = np.asarray(bases, dtype=float) * S - float(r)
    out: list[float] = []
    a = 0.0
    while True:
        cand = pos[(pos > a + JUMP_TOL) & (pos < 1.0 - JUMP_TOL)]
        if cand.size == 0:
            break
        a = float(cand.min())
        out.append(a)
    end = bool(np.any(np.abs(pos - 1.0) <= JUMP_TOL) or np.any(np.abs(pos + S - 1.0) <= JUMP_TOL))
    start = bool(np.any((pos > 0.0) & (pos <= JUMP_TOL)))
    return out, end, bool(out) or end or start


def steps_touching_jumps(model, steps_per_period: int) -> np.ndarray:
    """(S, meshes) bool: whether step r of S meets a stiffness jump of that half-mesh, inside it or on
    either end (within :data:`JUMP_TOL`). The force of such a mesh jumps within the step, so the
    interpolated Kv extremes of docs/model.md (5.22) skip it (its one-sided forces at the jump are
    peaks already, (5.21)); the kernels make the same test."""
    S = float(steps_per_period)
    r = np.arange(steps_per_period, dtype=float)[:, None]
    out = np.zeros((steps_per_period, len(model.delays)), dtype=bool)
    for mi, kind in enumerate(np.asarray(model.kind_index)):
        for w in model.waveforms[int(kind)].jumps:
            v = float(model.delays[mi]) + w
            pos = (v - math.floor(v)) * S - r[:, 0]
            for p in (pos, pos + S, pos - S):
                out[:, mi] |= (p >= -JUMP_TOL) & (p <= 1.0 + JUMP_TOL)
    return out
