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
