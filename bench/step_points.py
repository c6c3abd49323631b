"""The interpolated Kv points of docs/model.md (5.22) for the numba peers, written as a numba user would.

Within a record step the deflection is delta's cubic Hermite interpolant from the samples' values and
rates; the force (P5)-(P7) at its stationary points (two in contact, the damper's in the gap) and the
contact side's force where it crosses +-b join the Kv extremes, as the engine's kernels do. With
``drive_only`` (the translational model's drive flank) points at or below -b are left out.
"""

from __future__ import annotations

import math


def build_step_extremes():
    """step_extremes(d0, r0, k0, d1, r1, k1, h, b, c, damp_always, drive_only) -> (F_max, F_min) over
    the step's points, as an inlined numba function (the step's start force when no point counts)."""
    import numba as nb

    @nb.njit(inline="always", fastmath=True)
    def law(D, Dt, k, b, c, da):
        damp = c * Dt if (da or abs(D) > b) else 0.0
        return damp + k * (D - min(max(D, -b), b))

    @nb.njit(inline="always", fastmath=True)
    def step_extremes(d0, r0, k0, d1, r1, k1, h, b, c, da, drive_only):
        a1 = h * r0
        a2 = 3.0 * (d1 - d0) - h * (2.0 * r0 + r1)
        a3 = 2.0 * (d0 - d1) + h * (r0 + r1)
        km = 0.5 * (k0 + k1)
        ch = c / h
        A = 3.0 * km * a3
        B = 2.0 * km * a2 + 6.0 * ch * a3
        C = km * a1 + 2.0 * ch * a2
        qq = -0.5 * (B + (1.0 if B >= 0.0 else -1.0) * math.sqrt(max(B * B - 4.0 * A * C, 0.0)))
        f_start = law(d0, r0, k0, b, c, da)
        hi = f_start
        lo = f_start
        for i in range(3):
            if i == 0:
                th = qq / A if A != 0.0 else 0.0
            elif i == 1:
                th = C / qq if qq != 0.0 else 0.0
            else:
                th = -a2 / (3.0 * a3) if a3 != 0.0 else 0.0
            th = min(max(th, 0.0), 1.0)
            D = d0 + th * (a1 + th * (a2 + th * a3))
            if drive_only and D <= -b:
                continue
            F = law(D, (a1 + th * (2.0 * a2 + 3.0 * th * a3)) / h, k0 + (k1 - k0) * th, b, c, da)
            hi = max(hi, F)
            lo = min(lo, F)
        for level in (b, -b):
            if drive_only and level < 0.0:
                continue
            if (d0 - level) * (d1 - level) < 0.0:        # the contact side's force where delta crosses +-b
                th = (level - d0) / (d1 - d0)
                gs = a1 + th * (2.0 * a2 + 3.0 * th * a3)
                if gs != 0.0:
                    th -= (d0 + th * (a1 + th * (a2 + th * a3)) - level) / gs
                th = min(max(th, 0.0), 1.0)
                F = c * (a1 + th * (2.0 * a2 + 3.0 * th * a3)) / h
                hi = max(hi, F)
                lo = min(lo, F)
        return hi, lo

    return step_extremes
