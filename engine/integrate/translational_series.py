"""Time series of the translational model's bodies (docs/model.md section 8): the centres' translations
and the support forces at the recorded samples, from the samples' state (q, q').

Both integrators store the state of every recorded sample and form these series here, so the support
law has one statement (:attr:`~herringbone.model.translational.TranslationalModel.support_table`, the
same rows the on-the-fly maxima (8.19), (8.20) reduce) and the kernel only copies its state.

Keys (each (samples,), beside the mesh series 't_s', 'delta_um', 'kv', 'force_n'):

    translation_um_<body>_<direction>   a body's translation, um, in the carrier frame of section 8:
                                        sun_x, sun_y, sun_z, carrier_x, carrier_y, ring_x, ring_y, ring_z,
                                        p1_radial (zeta_1), p1_tangential (eta_1), p1_z, ...; the pair's
                                        pinion_x, pinion_y, pinion_z, gear_...
    rotation_um_<coordinate>            the turning coordinates u = r_b theta of section 8 (sun_L, sun_R,
                                        p1_L, ..., carrier (u_c = r_c theta_c), ring_u), um, without
                                        rigid-body content: with the translations, the whole state q
    support_force_n_<support>           F_s of (8.19), N (the ring's torsion in N m / r_br): sun_x,
                                        p1_radial, p1_tangential, p1_z, ring_u, ...
    bearing_force_n_<body>              the radial bearing load sqrt(F_a^2 + F_b^2) of (8.20), N

Only the coordinates the supports leave exist (a rigid support removes its coordinate).
"""

from __future__ import annotations

import numpy as np

UM = 1e-6
TRANSLATION_PREFIX = "translation_um_"
ROTATION_PREFIX = "rotation_um_"
SUPPORT_PREFIX = "support_force_n_"
BEARING_PREFIX = "bearing_force_n_"
# planet coordinates of docs/model.md section 8 and the names the series give them
_PLANET_DIRECTIONS = {"zeta": "radial", "eta": "tangential"}


def translation_coords(model) -> tuple[tuple[str, int], ...]:
    """(series name, coordinate index) of every translational coordinate of the model (x, y, z of the
    sun, carrier, ring, pinion, gear; radial, tangential and z of each planet)."""
    out = []
    for i, nm in enumerate(model.coord_names):
        body, _, direction = nm.rpartition("_")
        if direction in ("x", "y", "z"):
            out.append((f"{body}_{direction}", i))
        elif direction in _PLANET_DIRECTIONS:
            out.append((f"{body}_{_PLANET_DIRECTIONS[direction]}", i))
    return tuple(out)


def translational_series(model, q: np.ndarray, qd: np.ndarray) -> dict[str, np.ndarray]:
    """The series of the module docstring from the states q (samples, n) in m and qd (samples, n) in
    m/s of the recorded samples."""
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    out: dict[str, np.ndarray] = {}
    for name, i in translation_coords(model):
        out[TRANSLATION_PREFIX + name] = q[:, i] / UM
    moved = {i for _, i in translation_coords(model)}
    for i, nm in enumerate(model.coord_names):
        if i not in moved:
            out[ROTATION_PREFIX + nm] = q[:, i] / UM
    names, A, k, c, s0 = model.support_table
    # the expression of herringbone.model.translational.record_reductions, (8.19)
    F = (q @ A.T + s0) * k + (qd @ A.T) * c
    for s, nm in enumerate(names):
        out[SUPPORT_PREFIX + nm] = F[:, s]
    for body, i, j in model.bearing_pairs:
        out[BEARING_PREFIX + body] = np.sqrt(F[:, i] ** 2 + F[:, j] ** 2)
    return out


def state_from_series(model, series: dict) -> np.ndarray | None:
    """The coordinates q (samples, n) in m of a stored translational series (None if it lacks any)."""
    names = dict(translation_coords(model))
    cols = []
    for i, nm in enumerate(model.coord_names):
        key = next((TRANSLATION_PREFIX + t for t, j in names.items() if j == i), ROTATION_PREFIX + nm)
        if key not in series:
            return None
        cols.append(np.asarray(series[key], dtype=float) * UM)
    return np.stack(cols, axis=1)


def series_group(series: dict, prefix: str) -> dict[str, np.ndarray]:
    """The entries of a stored series (of any source: run_batch, the reference, a results directory)
    whose key starts with ``prefix``, keyed by the rest of the name; {} for a rotational row."""
    return {k[len(prefix):]: np.asarray(v) for k, v in series.items() if k.startswith(prefix)}
