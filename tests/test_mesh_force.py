"""The mesh-force law of docs/model.md (P5-P7), F = c delta' + k h(delta), is stated once for numpy
(herringbone.model.mesh_force.mesh_force) and once for the Taichi kernels
(herringbone.integrate.kernels.mechanics.mesh_force_func); the two must be the same function."""

import numpy as np
import pytest
import taichi as ti

from herringbone.integrate.ensemble import ensure_taichi
from herringbone.integrate.kernels.mechanics import mesh_force_func, two_flank_force_func
from herringbone.model.mesh_force import backlash_function, mesh_force, two_flank_mesh_force

B = 10e-6 / 1e-6             # half backlash 10 um, in the kernels' length unit (1 um)


def _grid():
    """Deflections across the back flank, both gap edges, the gap and the drive flank; rates of both
    signs; every deflection with every rate."""
    d = np.concatenate([np.linspace(-3.0 * B, 3.0 * B, 61), [-B, B, -B * (1 + 1e-12), B * (1 + 1e-12), 0.0]])
    r = np.array([-2.5, -0.3, 0.0, 0.7, 4.0])
    dd, rr = np.meshgrid(d, r, indexing="ij")
    return dd.ravel(), rr.ravel()


@pytest.mark.parametrize("precision", ["f64", "f32"])
@pytest.mark.parametrize("damp_always", [0, 1])
def test_kernel_and_numpy_mesh_force_agree(precision, damp_always):
    """Over a grid of deflections spanning the back-side flank, both gap edges, the gap and the drive
    flank, with rates of both signs, the kernels' ti.func gives the numpy law's force (to rounding of
    the precision, on the inputs rounded to it), for the damper acting always and only in contact."""
    ensure_taichi()
    real = ti.f32 if precision == "f32" else ti.f64
    law = mesh_force_func(real)
    d, r = _grid()
    k, c = 1.7, 0.35

    @ti.kernel
    def run(d_: ti.types.ndarray(dtype=ti.f64, ndim=1), r_: ti.types.ndarray(dtype=ti.f64, ndim=1),
            out: ti.types.ndarray(dtype=ti.f64, ndim=1), da: ti.i32):
        for i in range(d_.shape[0]):
            out[i] = ti.cast(law(ti.cast(d_[i], real), ti.cast(r_[i], real), ti.cast(k, real), ti.cast(B, real),
                                 ti.cast(c, real), da), ti.f64)

    out = np.zeros_like(d)
    run(d, r, out, damp_always)
    # The kernel sees its inputs in its precision (an edge point 1e-12 outside the gap is on it in f32).
    rd = (lambda x: np.float64(np.float32(x))) if precision == "f32" else np.float64
    ref = mesh_force(rd(d), rd(r), rd(k), rd(B), rd(c), bool(damp_always))
    tol = 1e-5 if precision == "f32" else 1e-14
    np.testing.assert_allclose(out, ref, rtol=tol, atol=tol * B * k)


def test_numpy_mesh_force_is_the_dead_zone_law():
    """h(delta) is 0 inside |delta| <= b and delta -+ b beyond, so the force is zero in the gap without
    the damper, k (delta - b) on the drive flank, k (delta + b) (negative) on the back flank, and the
    damper adds c delta' in contact, and in the gap only with mesh_damping: always."""
    d, r = _grid()
    k, c = 2.0, 0.5
    h = backlash_function(d, B)
    assert np.all(h[np.abs(d) <= B] == 0.0)
    np.testing.assert_allclose(h[d > B], d[d > B] - B)
    np.testing.assert_allclose(h[d < -B], d[d < -B] + B)
    contact = mesh_force(d, r, k, B, c, False)
    always = mesh_force(d, r, k, B, c, True)
    gap = np.abs(d) <= B
    assert np.all(contact[gap] == 0.0)
    np.testing.assert_allclose(always[gap], c * r[gap])
    np.testing.assert_allclose(contact[~gap], always[~gap])
    np.testing.assert_allclose(always, c * r + k * h)
    assert np.all(contact[d < -B - 1e-9][r[d < -B - 1e-9] == 0.0] < 0.0)


def test_two_flank_force_with_equal_flank_deflections_is_the_single_line_law():
    """With the centres fixed both flanks see one deflection (docs/model.md (8.10)): drive plus coast
    force is then the signed law of (P5) for either damping mode, and the coast force is never a pull."""
    rng = np.random.default_rng(3)
    B, k, c = 10e-6, 4e8, 2e3
    d = rng.uniform(-4 * B, 4 * B, 2001)
    r = rng.normal(0.0, 0.05, d.size)
    for always in (True, False):
        fd, fc = two_flank_mesh_force(d, d, r, r, k, B, c, always)
        np.testing.assert_allclose(fd + fc, mesh_force(d, r, k, B, c, always), rtol=0, atol=1e-9)
        assert np.all(fc[d >= -B] == 0.0) and np.all(fc[d < -B] - (c * r[d < -B] if not always else 0) <= 0)


@pytest.mark.parametrize("precision", ["f64", "f32"])
@pytest.mark.parametrize("damp_always", [0, 1])
def test_kernel_and_numpy_two_flank_force_agree(precision, damp_always):
    """docs/model.md (8.10): over drive deflections spanning both gap edges and coast deflections
    offset from them by radial approaches of both signs (so that either flank, both or none is in
    contact), with rates of both signs, the kernels' ti.func gives numpy's drive and coast forces."""
    ensure_taichi()
    real = ti.f32 if precision == "f32" else ti.f64
    law = two_flank_force_func(real)
    d, r = _grid()
    shift = np.tile(np.array([-2.5, -0.4, 0.0, 0.3, 1.9]) * B, d.size // 5 + 1)[: d.size]
    dc, rc = d - shift, r[::-1].copy()
    k, c = 1.7, 0.35

    @ti.kernel
    def run(d_: ti.types.ndarray(dtype=ti.f64, ndim=1), dc_: ti.types.ndarray(dtype=ti.f64, ndim=1),
            r_: ti.types.ndarray(dtype=ti.f64, ndim=1), rc_: ti.types.ndarray(dtype=ti.f64, ndim=1),
            out: ti.types.ndarray(dtype=ti.f64, ndim=2), da: ti.i32):
        for i in range(d_.shape[0]):
            fd, fc = law(ti.cast(d_[i], real), ti.cast(dc_[i], real), ti.cast(r_[i], real), ti.cast(rc_[i], real),
                         ti.cast(k, real), ti.cast(B, real), ti.cast(c, real), da)
            out[i, 0] = ti.cast(fd, ti.f64)
            out[i, 1] = ti.cast(fc, ti.f64)

    out = np.zeros((d.size, 2))
    run(d, dc, r, rc, out, damp_always)
    rd = (lambda x: np.float64(np.float32(x))) if precision == "f32" else np.float64
    fd, fc = two_flank_mesh_force(rd(d), rd(dc), rd(r), rd(rc), rd(k), rd(B), rd(c), bool(damp_always))
    assert np.any(fc < 0.0) and np.any(fd > 0.0) and np.any((fd == 0.0) & (fc == 0.0))
    tol = 1e-5 if precision == "f32" else 1e-14
    np.testing.assert_allclose(out[:, 0], fd, rtol=tol, atol=tol * B * k)
    np.testing.assert_allclose(out[:, 1], fc, rtol=tol, atol=tol * B * k)


def test_interpolated_points_find_a_damped_harmonic_force_peak_between_coarse_samples():
    """For delta = d_m + A cos(w t), always in contact, F = k (delta - b) + c delta' peaks at
    k (d_m - b) + A sqrt(k^2 + c^2 w^2). With the peak midway between two samples the samples miss it by
    1 - cos(pi / n) of the amplitude (n samples per period, second order); the interpolated points of
    docs/model.md (5.22) (the force of delta's cubic Hermite interpolant at its stationary points) find
    it at fourth order: the error falls 16-fold per halved step."""
    from herringbone.integrate.metrics import interpolated_force_points

    A, w, k, c, b = 30e-6, 2 * np.pi * 1000.0, 2e8, 4e3, 5e-6
    d_mean = 60e-6
    amp = A * np.hypot(k, c * w)
    exact = k * (d_mean - b) + amp
    t_peak = (2 * np.pi - np.arctan2(c * w, k)) / w
    errors = []
    for n in (16, 32, 64):
        t = t_peak - 0.5e-3 + (np.arange(n + 1) + 0.5) * 1e-3 / n
        d = d_mean + A * np.cos(w * t)
        r = -A * w * np.sin(w * t)
        sampled = (c * r + k * (d - b)).max()
        points = interpolated_force_points(d[:-1], r[:-1], d[1:], r[1:], k, k, t[1] - t[0], b, c, True)
        found = max(sampled, *(F.max() for F, _D in points))
        assert (exact - sampled) / amp == pytest.approx(1 - np.cos(np.pi / n), rel=1e-6)
        errors.append(abs(found - exact) / amp)
    assert errors[0] < 1e-4
    assert errors[0] / errors[1] > 14 and errors[1] / errors[2] > 14


def test_interpolated_points_find_the_contact_side_force_where_the_teeth_separate():
    """With the damper in contact only, a tooth pair that separates (delta falling through b) leaves
    contact with F = c delta' < 0, a value between two samples at a kink of the force. The crossing
    point of docs/model.md (5.22) (the interpolant's crossing of b, one Newton step from the chord's)
    finds that smallest force to 2e-4 of c |delta'| at 16 samples per period, and at third order (the
    interpolant's slope); the samples miss it by more than 5 %."""
    from herringbone.integrate.metrics import interpolated_force_points

    A, w, k, c, b = 10e-6, 2 * np.pi * 1000.0, 2e8, 4e3, 5e-6
    d_mean = 8e-6
    t_cross = np.arccos((b - d_mean) / A) / w               # delta = b, falling
    exact = c * (-A * w * np.sin(w * t_cross))
    errors = []
    for n in (16, 32):
        t = t_cross - 0.37e-3 / n + np.arange(n + 1) * 1e-3 / n   # the crossing inside a step, off its ends
        d = d_mean + A * np.cos(w * t)
        r = -A * w * np.sin(w * t)
        sampled = np.where(np.abs(d) > b, c * r, 0.0) + k * (d - np.clip(d, -b, b))
        points = interpolated_force_points(d[:-1], r[:-1], d[1:], r[1:], k, k, t[1] - t[0], b, c, False)
        found = min(sampled.min(), *(F.min() for F, _D in points))
        assert sampled.min() - exact > 0.05 * abs(exact)
        errors.append(abs(found - exact) / abs(exact))
    assert errors[0] < 2e-4
    assert errors[0] / errors[1] > 6
