"""The ensemble kernel takes a step's interpolated points (docs/model.md (5.22)) only where they can move
a Kv extreme.

Within a step the Hermite interpolant's deflection, rate and stiffness are bounded by its coefficients,
so the force at any of its points is bounded too; where that bound lies strictly inside the running
extremes, the points' updates would change nothing, and the kernel leaves them out. The results must
therefore be those of a kernel that takes the points at every record step, bit for bit, in every
contact regime (no impact, single- and double-sided), with spur jumps and in the translational model.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from herringbone.integrate import ensemble
from herringbone.integrate.ensemble import run_batch
from herringbone.integrate.kernels import rk4
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings


def _run(gearsets, settings, monkeypatch, *, every_point: bool):
    """run_batch with the kernel of each shape as built (or with every_point), and the share of the
    record steps whose points the kernel evaluated (from its STAT_POINT_STEPS counts)."""
    built = rk4.get_kernel
    counted = {"done": 0.0, "possible": 0}
    integrate = ensemble.integrate_rows

    def get_kernel(shape):
        return built(dataclasses.replace(shape, every_point=every_point))

    def integrate_rows(kernel, shape, pr, pint, init, **kw):
        raw = integrate(kernel, shape, pr, pint, init, **kw)
        counted["done"] += float(raw["stats"][:, :, rk4.STAT_POINT_STEPS].sum())
        counted["possible"] += int(shape.m * (pint[:, rk4.PI_RECORD] * pint[:, rk4.PI_STEPS] - 1).sum())
        return raw

    with monkeypatch.context() as mp:
        mp.setattr(rk4, "get_kernel", get_kernel)
        mp.setattr(ensemble, "integrate_rows", integrate_rows)
        res = run_batch(gearsets, settings)
    return res, counted["done"] / max(counted["possible"], 1)


def _assert_identical(a, b):
    ra, rb = a.rows(), b.rows()
    assert len(ra) == len(rb)
    for x, y in zip(ra, rb):
        assert x.keys() == y.keys()
        for k in x:
            vx, vy = x[k], y[k]
            if isinstance(vx, float):
                assert np.array_equal(np.float64(vx), np.float64(vy), equal_nan=True), k
            else:
                assert vx == vy, k
    for name in ("harmonics_um", "poincare_defl_um", "poincare_rate_mm_s", "final_q_m", "final_qd_m_s"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    for name, arr in a.per_mesh.items():
        assert np.array_equal(arr, b.per_mesh[name], equal_nan=True), name


def test_skipped_points_change_no_bit_in_any_contact_regime(monkeypatch):
    """The paper's set at 600 N m over speeds below, in and above its single-sided impact range and
    backlash 0 (double-sided impacts there) to 60 um: every output equal bit for bit to the kernel that
    takes every point, and the kernel skipped most of the points' work."""
    base = load_gearset("paper2016").replace(torque_nm=600.0)
    gsets = [base.replace(speed_rpm=s, backlash_um=b) for s in (9000.0, 10930.0, 11500.0, 14000.0)
             for b in (0.0, 2.0, 20.0, 60.0)]
    st = RunSettings(transient_periods=150, record_periods=24)
    fast, share = _run(gsets, st, monkeypatch, every_point=False)
    full, share_full = _run(gsets, st, monkeypatch, every_point=True)
    _assert_identical(fast, full)
    regimes = {r["regime"] for r in fast.rows()}
    assert {"no_impact", "single_sided", "double_sided"} <= regimes, regimes
    assert share_full > 0.99
    assert 0.0 < share < 0.5, share


@pytest.mark.parametrize("case", ["spur_pair", "translational"])
def test_skipped_points_change_no_bit_with_spur_jumps_or_in_the_translational_model(case, monkeypatch):
    """A spur pair across its contact regimes (split steps, points left out after a jump) and the
    translational paper set (the drive flank's law, two flanks): equal bit for bit to taking every point."""
    if case == "spur_pair":
        base = load_gearset("pair_spur")
        gsets = [base.replace(speed_rpm=s, backlash_um=b) for s in (4000.0, 6000.0, 9000.0) for b in (0.0, 10.0)]
        st = RunSettings(steps_per_period=64, transient_periods=60, record_periods=12)
    else:
        base = load_gearset("paper2016").replace(model="translational", torque_nm=600.0)
        gsets = [base.replace(speed_rpm=s, backlash_um=b) for s in (9000.0, 11500.0) for b in (0.0, 20.0)]
        st = RunSettings(steps_per_period=64, transient_periods=20, record_periods=12)
    fast, share = _run(gsets, st, monkeypatch, every_point=False)
    full, _ = _run(gsets, st, monkeypatch, every_point=True)
    _assert_identical(fast, full)
    assert share < 1.0
