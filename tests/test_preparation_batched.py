"""Batched preparation gives each variant's own numbers, bit for bit: the modal analysis and reduced
basis called on their LAPACK routines directly against scipy's wrappers, the structural kernel rows of
many structures computed together against structural_row one model at a time, the period test of a
batch against detect_period per variant, and table rows parsed once per family of rows that differ in
plain numbers against each row parsed on its own (gear set and error text)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import eig, eigh, null_space

from herringbone.errors import InputError
from herringbone.integrate.ensemble import kernel_shape_of
from herringbone.integrate.metrics import detect_period, detect_periods
from herringbone.integrate.packing import structural_row, structural_rows
from herringbone.integrate.simulate import _variants
from herringbone.model.assembly import _null_space, assemble
from herringbone.model.geometry import check_gearset
from herringbone.model.modes import _eigh, _eigvals, spectrum
from herringbone.parameters.loading import gearset_from_mapping, load_gearset


def _planetary_designs(n: int, seed: int = 3):
    """Paper sets with their own inertias, helix angle and halves: each a structure of its own."""
    rng = np.random.default_rng(seed)
    g = load_gearset("paper2016")
    out = []
    for _ in range(n):
        out.append(g.replace(helix_angle_deg=float(rng.uniform(12.0, 24.0)),
                             inertia_sun_kgm2=g.inertia_sun_kgm2 * float(rng.uniform(0.5, 2.0)),
                             inertia_planet_kgm2=g.inertia_planet_kgm2 * float(rng.uniform(0.5, 2.0)),
                             halves=int(rng.choice([1, 2]))))
    return out


MODELS = [assemble(g) for g in _planetary_designs(12)] + [
    assemble(load_gearset("pair_helical")), assemble(load_gearset("pair_spur")),
    assemble(load_gearset("paper2016", {"z_sun": 30, "z_planet": 20, "z_ring": 70, "n_planets": 4}))]


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("k", range(len(MODELS)))
def test_modal_lapack_calls_equal_scipys_eigh_and_eig_bit_for_bit(k):
    """The reduced stiffness eigenproblem (dsyevr) and the damped state matrix's eigenvalues (dgeev),
    called with scipy's work sizes, return scipy.linalg.eigh / eig's numbers exactly, and the spectrum's
    damping ratios are those of the nearest-modulus eigenvalue as computed one mode at a time."""
    model = MODELS[k]
    K, C = model.reduced_matrices()
    w0, v0 = eigh(K, check_finite=False)
    w1, v1 = _eigh(K)
    assert _same(w0, w1) and _same(v0, v1)
    n = K.shape[0]
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -K
    A[n:, n:] = -C
    assert _same(eig(A, right=False, check_finite=False), _eigvals(A))
    freqs, zetas, Y = spectrum(model)
    omega = np.sqrt(np.maximum(w0, 0.0))
    ev = eig(A, right=False, check_finite=False)
    ev = ev[np.imag(ev) > 0]
    for j in range(n):
        i = int(np.argmin(np.abs(np.abs(ev) - omega[j])))
        assert zetas[j] == float(-ev[i].real / abs(ev[i]))
    assert _same(freqs, omega / (2.0 * math.pi)) and _same(Y, v0)


def test_reduced_basis_null_space_equals_scipys_bit_for_bit():
    """The basis's null space of the mass-weighted rigid mode (gesdd, full matrices, the rank cut of
    scipy.linalg.null_space) is scipy's, for every model above and for random rows with zeros."""
    rng = np.random.default_rng(11)
    rows = []
    for model in MODELS:
        v = np.sqrt(model.mass) * (model.rigid_mode if hasattr(model, "rigid_mode") else model.rigid_modes[:, 0])
        rows.append(v[None, :] / np.linalg.norm(v))
    for _ in range(200):
        n = int(rng.integers(2, 30))
        v = rng.uniform(0.1, 50.0, n) * (rng.uniform(size=n) > 0.2)
        if not v.any():
            v[0] = 1.0
        rows.append(v[None, :] / np.linalg.norm(v))
    for A in rows:
        assert _same(null_space(A), _null_space(A))


def test_structural_rows_of_many_structures_equal_structural_row_of_each():
    """Masses, G entries, twist springs and dampers, mesh stiffness and damping, delays, waveforms,
    projector weights and time scale of many structures packed together are each model's own row."""
    from herringbone.integrate.kernels.rk4 import param_layout

    groups: dict = {}
    for model in MODELS:
        shape = kernel_shape_of(model, n_terms=4, harmonics=2, subharmonics=2, precision="f64", lyapunov=False)
        groups.setdefault(shape, []).append(model)
    assert max(len(g) for g in groups.values()) >= 5           # several structures share one kernel shape
    for shape, models in groups.items():
        lay = param_layout(shape)
        together = structural_rows(models, shape, lay)
        for model, row in zip(models, together):
            assert _same(row, structural_row(model, shape, lay))


def test_period_of_a_batch_equals_detect_period_of_each_variant():
    """The smallest q with |P_n-m - P_n-m-q| <= tol max|P_n| (docs/model.md (5.10)) over stacked
    Poincare points equals detect_period variant by variant: periodic points of period 1..4 with noise
    around the tolerance, NaN entries, points at rest, per-variant tolerances and largest periods."""
    rng = np.random.default_rng(5)
    found = set()
    for _ in range(60):
        V, n, m = int(rng.integers(1, 16)), int(rng.integers(3, 28)), int(rng.integers(1, 5))
        q = rng.integers(1, 5, V)
        cycle = rng.normal(size=(V, 6, 2 * m))
        pts = np.stack([cycle[v][np.arange(n) % q[v]] for v in range(V)])
        pts += rng.normal(size=pts.shape) * 10.0 ** rng.integers(-9, -2, (V, 1, 1))
        pts[rng.uniform(size=pts.shape) < 0.005] = np.nan
        pts[0] *= rng.integers(0, 2)                                 # sometimes a state at rest
        defl, rate = pts[:, :, :m].copy(), pts[:, :, m:].copy()
        tol = rng.choice([1e-6, 1e-4], V)
        q_max = rng.integers(1, 8, V)
        omega = rng.uniform(100.0, 3000.0, V)
        got = detect_periods(defl, rate, tol, q_max, omega)
        want = [detect_period(defl[v], rate[v], float(tol[v]), int(q_max[v]), omega_m=float(omega[v]))
                for v in range(V)]
        assert got.tolist() == want
        found.update(want)
    assert {0, 1, 2, 3} <= found


def test_rows_differing_in_plain_numbers_parse_as_each_row_alone():
    """A table whose rows differ in inertias, stiffness, angles and phase (a family per topology and
    halves), with out-of-range and mistyped numbers, -0.0 beside 0.0 and integers beside floats, gives
    each row the gear set and error text that parsing and checking that row alone gives."""
    base = load_gearset("paper2016").to_dict()
    rng = np.random.default_rng(2)

    def pick(options, p=None):
        return options[int(rng.choice(len(options), p=p))]

    rows = []
    for i in range(80):
        r = dict(base, inertia_sun_kgm2=base["inertia_sun_kgm2"] * (1.0 + i / 100.0))
        r["inertia_planet_kgm2"] = pick([base["inertia_planet_kgm2"], -1.0, 0.0], [0.9, 0.05, 0.05])
        r["helix_angle_deg"] = pick([20.0, 0.0, -0.0, 17.5, 95.0, 18], [0.3, 0.2, 0.2, 0.2, 0.05, 0.05])
        r["te_phase_deg"] = pick([0.0, -0.0, 30.0])
        r["k_mean_sp_gn_m"] = pick([base["k_mean_sp_gn_m"], "iso", "stiff", 0.0], [0.88, 0.04, 0.04, 0.04])
        r["halves"] = pick([1, 2, 2])
        r["speed_rpm"] = pick([4000.0, 9000.0, -5.0], [0.47, 0.47, 0.06])
        rows.append(r)
    gsets, _, errs = _variants(rows, {})
    n_ok = 0
    for i, (row, gs, err) in enumerate(zip(rows, gsets, errs)):
        try:
            want = gearset_from_mapping(row, source=f"variant {i}", check_physics=False)
            check_gearset(want)
            want_err = ""
        except InputError as exc:
            want, want_err = None, str(exc)
        assert err == want_err, i
        if want is None:
            assert gs is None
            continue
        n_ok += 1
        got, exp = gs.to_dict(), want.to_dict()
        assert got == exp and list(got) == list(exp)
        assert [math.copysign(1.0, v) for v in got.values() if isinstance(v, float)] == \
            [math.copysign(1.0, v) for v in exp.values() if isinstance(v, float)]
    assert 10 < n_ok < len(rows)                                       # both kinds of rows occur
