"""The mesh-force law of docs/model.md, once for numpy: the dead zone h of (P5), the signed half-mesh
force of the rotational model, and the two-flank force of the translational model (8.10). The kernels'
statement of the same law is :func:`herringbone.integrate.kernels.mechanics.mesh_force_func`, and
tests/test_mesh_force.py checks that the two agree."""

from __future__ import annotations

import numpy as np


def backlash_function(delta, b):
    """The dead zone h(delta) of (P5): delta - b beyond the drive-side gap, delta + b beyond the back
    side, 0 inside |delta| <= b."""
    delta = np.asarray(delta, dtype=float)
    return delta - np.minimum(np.maximum(delta, -b), b)


def mesh_force(delta, rate, k, b, c, damping_always: bool):
    """The signed force of a half-mesh (P5-P7): F = c d' + k h(delta), the damper acting everywhere
    (``mesh_damping: always``, Kelvin-Voigt) or only in contact (|delta| > b). Broadcasts over meshes
    and samples; the one numpy statement of the law (the kernels' is
    :func:`herringbone.integrate.kernels.mechanics.mesh_force_func`)."""
    delta = np.asarray(delta, dtype=float)
    damp = c * np.asarray(rate, dtype=float)
    if not damping_always:
        damp = np.where(np.abs(delta) > b, damp, 0.0)
    return damp + k * backlash_function(delta, b)


def two_flank_mesh_force(d_drive, d_coast, rate_drive, rate_coast, k, b, c, damping_always: bool):
    """(F_drive, F_coast) of a half-mesh whose two flanks see their own deflections (docs/model.md
    (8.10)): drive contact k (d_drive - b) where d_drive > b, coast contact k (d_coast + b) <= 0 where
    d_coast < -b. The damper acts along the drive line at every deflection (``mesh_damping: always``) or
    along the flank in contact. With d_coast = d_drive, F_drive + F_coast is :func:`mesh_force` exactly."""
    d_drive = np.asarray(d_drive, dtype=float)
    d_coast = np.asarray(d_coast, dtype=float)
    f_drive = np.where(d_drive > b, k * (d_drive - b), 0.0)
    f_coast = np.where(d_coast < -b, k * (d_coast + b), 0.0)
    if damping_always:
        return f_drive + c * np.asarray(rate_drive, dtype=float), f_coast
    return (f_drive + np.where(d_drive > b, c * np.asarray(rate_drive, dtype=float), 0.0),
            f_coast + np.where(d_coast < -b, c * np.asarray(rate_coast, dtype=float), 0.0))
