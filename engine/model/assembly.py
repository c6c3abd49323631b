"""Equations of motion (docs/model.md section 3): M q'' + C_t q' + K_t q + G^T F(t) = F_ext   (3.6).

One code path builds both topologies. Coordinates are u = r_b theta of every helix half (translational
units, SI), planet angles absolute, u_c = a theta_c for the carrier (docs/model.md (3.1)):

    planetary: q = [u_s^L, u_s^R, u_1^L, u_1^R, ..., u_N^L, u_N^R, u_c]      (2N + 3 with two halves)
    pair:      q = [u_1^L, u_1^R, u_2^L, u_2^R]

Each half-mesh m contributes one row of G (its deflection along the normal, P8/P9) and one signed force
F_m = c_m d(delta_m)/dt + k_m(t) h(delta_m) (P5-P7). The train's free rotation (the rigid-body mode
phi, with G phi = 0) is kept out of every linearisation through the reduced basis Phi.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.linalg import get_lapack_funcs, null_space

from herringbone.model.geometry import Geometry, check_gearset, mesh_frequency_rad_s
from herringbone.model.mesh_force import mesh_force
from herringbone.model.phasing import Phasing, mesh_sides, phasing
from herringbone.model.stiffness import Waveform, iso_mesh_stiffness_n_m, make_waveform
from herringbone.model.translational import assemble_translational, static_solution_translational
from herringbone.parameters.gearset import GearSet

MM = 1e-3
UM = 1e-6
GN = 1e9


@dataclass(frozen=True, eq=False)
class Model:
    """The assembled linear parts and the per-mesh nonlinear data of one gear set, in SI units."""

    gearset: GearSet
    geometry: Geometry
    phasing: Phasing
    coord_names: tuple[str, ...]
    mass: np.ndarray            # (n,) kg, translational (I / r_b^2), diagonal of M
    K_t: np.ndarray             # (n, n) N/m, twist springs
    C_t: np.ndarray             # (n, n) N s/m, twist dampers
    G: np.ndarray               # (m, n) mesh deflection rows
    k_mean: np.ndarray          # (m,) N/m, mean stiffness of each half-mesh
    c_mesh: np.ndarray          # (m,) N s/m
    kind_index: np.ndarray      # (m,) index into `kinds`
    delays: np.ndarray          # (m,) mesh periods
    kinds: tuple[str, ...]      # mesh kinds in kind_index order
    waveforms: tuple[Waveform, ...]   # one per kind
    backlash_m: float           # half backlash b
    te_amplitude_m: float
    te_phase_rad: float
    damping_always: bool        # mesh_damping: always (Kelvin-Voigt in the gap too)
    f_ext: np.ndarray           # (n,) N
    F0: float                   # static force of one half-mesh, N
    T1: float                   # output torque balancing the set, N m
    rigid_mode: np.ndarray      # (n,) phi with G phi = 0
    omega_m: float              # rad/s
    length_scale_m: float       # b_hat of the dimensionless form (P12)
    omega_ref: float            # omega_0 of the dimensionless form, rad/s
    base_radius_m: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ sizes and kinematics
    @property
    def n_coords(self) -> int:
        return self.mass.shape[0]

    @property
    def n_dof(self) -> int:
        """Vibratory degrees of freedom: coordinates less the rigid-body rotation."""
        return self.n_coords - 1

    @property
    def n_meshes(self) -> int:
        return self.G.shape[0]

    @property
    def mesh_names(self) -> tuple[str, ...]:
        return self.phasing.names

    @property
    def T_m(self) -> float:
        return 2.0 * math.pi / self.omega_m

    # ------------------------------------------------------------------ rigid mode and reduced basis
    @cached_property
    def M(self) -> np.ndarray:
        return np.diag(self.mass)

    @cached_property
    def projector(self) -> np.ndarray:
        """P = I - phi phi^T M / (phi^T M phi): removes the rigid-mode content of q or q'."""
        phi = self.rigid_mode
        return np.eye(self.n_coords) - np.outer(phi, phi * self.mass) / float(phi @ (self.mass * phi))

    @cached_property
    def basis(self) -> np.ndarray:
        """Phi (n, n-1): Phi^T M Phi = I and Phi^T M phi = 0; q = Phi y + (rigid part)."""
        sq = np.sqrt(self.mass)
        v = sq * self.rigid_mode
        W = _null_space(v[None, :] / np.linalg.norm(v))
        return W / sq[:, None]

    def reduce(self, q: np.ndarray) -> np.ndarray:
        """Reduced coordinates y = Phi^T M q (valid for q with or without rigid content)."""
        return self.basis.T @ (self.mass * q)

    # ------------------------------------------------------------------ linear mean-stiffness system
    @cached_property
    def K_mean(self) -> np.ndarray:
        return self.K_t + self.G.T @ (self.k_mean[:, None] * self.G)

    @cached_property
    def C_mean(self) -> np.ndarray:
        return self.C_t + self.G.T @ (self.c_mesh[:, None] * self.G)

    def reduced_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(K_red, C_red) = Phi^T (K, C) Phi of the mean-stiffness system (mass is the identity)."""
        Phi = self.basis
        return Phi.T @ self.K_mean @ Phi, Phi.T @ self.C_mean @ Phi

    # ------------------------------------------------------------------ time-varying parts
    def mesh_phase(self, t: float | np.ndarray) -> np.ndarray:
        """u_m = t / T_m - gamma_m: position of each half-mesh in its tooth-pair cycle (mesh periods)."""
        t = np.asarray(t, dtype=float)
        return t[..., None] / self.T_m - self.delays

    def stiffness(self, t: float | np.ndarray) -> np.ndarray:
        """k_m(t) of every half-mesh, N/m (shape (..., m))."""
        return self.stiffness_at_phase(np.asarray(t, dtype=float) / self.T_m)

    def stiffness_at_phase(self, base: float | np.ndarray) -> np.ndarray:
        """k_m at ``base`` mesh periods after a period start (u_m = base - gamma_m), N/m (shape (..., m)).

        The integrators carry their clock as (period, position within it) and call this with the exact
        position, so that a spur stiffness jump at a period start is always taken from the right."""
        u = np.asarray(base, dtype=float)[..., None] - self.delays
        out = np.empty(u.shape)
        for k, wf in enumerate(self.waveforms):
            sel = self.kind_index == k
            out[..., sel] = wf(u[..., sel]) * self.k_mean[sel]
        return out

    def transmission_error(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(e, de/dt) of every half-mesh (docs/model.md (4.1)), m and m/s."""
        return self.transmission_error_at_phase(np.asarray(t, dtype=float) / self.T_m)

    def transmission_error_at_phase(self, base: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(e, de/dt) at ``base`` mesh periods after a period start (see :meth:`stiffness_at_phase`)."""
        u = np.asarray(base, dtype=float)[..., None] - self.delays
        arg = 2.0 * np.pi * u + self.te_phase_rad
        return self.te_amplitude_m * np.sin(arg), self.te_amplitude_m * self.omega_m * np.cos(arg)

    def mesh_forces(self, q: np.ndarray, qd: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(delta, F) of every half-mesh at one instant (P5-P9)."""
        return self.mesh_forces_at_phase(q, qd, np.asarray(t, dtype=float) / self.T_m)

    def mesh_forces_at_phase(self, q: np.ndarray, qd: np.ndarray, base,
                             stiffness_base=None) -> tuple[np.ndarray, np.ndarray]:
        """(delta, F) of every half-mesh at ``base`` mesh periods after a period start (P5-P9).

        ``stiffness_base``: where to read the stiffness if not at ``base`` (a sub-step between spur jumps
        reads its plateau at its midpoint, docs/model.md (5.21))."""
        e, ed = self.transmission_error_at_phase(base)
        delta = self.G @ q - e
        rate = self.G @ qd - ed
        k = self.stiffness_at_phase(base if stiffness_base is None else stiffness_base)
        return delta, mesh_force(delta, rate, k, self.backlash_m, self.c_mesh, self.damping_always)

    def acceleration(self, q: np.ndarray, qd: np.ndarray, t: float) -> np.ndarray:
        """q'' from docs/model.md (3.6)."""
        return self.acceleration_at_phase(q, qd, np.asarray(t, dtype=float) / self.T_m)

    def acceleration_at_phase(self, q: np.ndarray, qd: np.ndarray, base, stiffness_base=None) -> np.ndarray:
        """q'' from docs/model.md (3.6) at ``base`` mesh periods after a period start (``stiffness_base``:
        see :meth:`mesh_forces_at_phase`)."""
        _, F = self.mesh_forces_at_phase(q, qd, base, stiffness_base)
        return (self.f_ext - self.C_t @ qd - self.K_t @ q - self.G.T @ F) / self.mass


_GESDD: dict = {}
_EPS = float(np.finfo(np.float64).eps)


def _null_space(A: np.ndarray) -> np.ndarray:
    """scipy.linalg.null_space(A): the same LAPACK routine (gesdd, full matrices) with the same work
    size and rank cut, without the wrapper's per-call overhead, which is most of the cost of the basis
    of a model (tests/test_assembly.py compares the bits)."""
    if A.dtype != np.float64 or A.ndim != 2 or not np.isfinite(A).all():
        return null_space(A)
    key = A.shape
    fn = _GESDD.get(key)
    if fn is None:
        gesdd, gesdd_lwork = get_lapack_funcs(("gesdd", "gesdd_lwork"), (A,), ilp64="preferred")
        work, info = gesdd_lwork(A.shape[0], A.shape[1], compute_uv=1, full_matrices=1)
        if info != 0:
            return null_space(A)
        fn = _GESDD[key] = (gesdd, int(work.real))
    gesdd, lwork = fn
    u, s, vh, info = gesdd(A, compute_uv=1, lwork=lwork, full_matrices=1, overwrite_a=0)
    if info != 0:
        return null_space(A)                      # its error
    # the rank cut of null_space on the few singular values as Python floats (the same comparisons)
    sv = s.tolist()
    tol = max([0.0, *sv]) * (_EPS * max(u.shape[0], vh.shape[1]))
    num = sum(1 for x in sv if x > tol)
    return vh[num:, :].T.conj()


def _twist(n: int, i: int, j: int, value: float, mat: np.ndarray) -> None:
    mat[i, i] += value
    mat[j, j] += value
    mat[i, j] -= value
    mat[j, i] -= value


def assemble(gs: GearSet, geo: Geometry | None = None) -> Model:
    """Assemble M, G, K_t, C_t, F_ext, the mesh data and the rigid mode of a gear set (docs/model.md section 3).

    ``model: translational`` returns a :class:`herringbone.model.translational.TranslationalModel`
    (docs/model.md, "Translational model") with the same kind of data.
    """
    if gs.is_translational:

        return assemble_translational(gs, geo or check_gearset(gs))
    geo = geo or check_gearset(gs)
    ph = phasing(gs, geo)
    tr = geo.transverse
    cb, ca = math.cos(tr.beta_b), math.cos(tr.alpha_t)
    H = gs.halves
    sides = mesh_sides(gs)
    a = geo.center_distance * MM
    planetary = gs.is_planetary

    if planetary:
        N = gs.n_planets
        rb_in, rb_p = geo.gears["sun"].r_b * MM, geo.gears["planet"].r_b * MM
        names = [f"sun_{s}" for s in sides]
        for i in range(N):
            names += [f"p{i + 1}_{s}" for s in sides]
        names.append("carrier")
        n = len(names)
        m_in, m_p = gs.inertia_sun_kgm2 / rb_in ** 2, gs.inertia_planet_kgm2 / rb_p ** 2
        mass = np.array([m_in] * H + [m_p] * (N * H)
                        + [(gs.inertia_carrier_kgm2 + N * gs.mass_planet_kg * a * a) / (a * a)])
        idx_in = {s: k for k, s in enumerate(sides)}
        idx_p = {(i, s): H + i * H + k for i in range(N) for k, s in enumerate(sides)}
        ic = n - 1
        kinds = ("sp", "rp")
        k_spec = {"sp": gs.k_mean_sp_gn_m, "rp": gs.k_mean_rp_gn_m}
        rows, kind_idx = [], []
        for kind in kinds:
            for i in range(N):
                for s in sides:
                    row = np.zeros(n)
                    if kind == "sp":
                        row[idx_in[s]] += cb
                        row[idx_p[(i, s)]] -= cb
                    else:
                        row[idx_p[(i, s)]] += cb
                    row[ic] -= cb * ca
                    rows.append(row)
                    kind_idx.append(kinds.index(kind))
        m_e = {"sp": 1.0 / (1.0 / m_in + 1.0 / m_p), "rp": m_p}
        K_t, C_t = np.zeros((n, n)), np.zeros((n, n))
        if H == 2:
            twist_bodies = {"sun": (rb_in, gs.inertia_sun_kgm2, gs.twist_stiffness_sun_nm_rad),
                            "planet": (rb_p, gs.inertia_planet_kgm2, gs.twist_stiffness_planet_nm_rad)}
            for body, (rb, I, kt) in twist_bodies.items():
                ct = 2.0 * gs.damping_ratio_twist * math.sqrt(kt * I / 2.0)
                pairs = [(0, 1)] if body == "sun" else [(idx_p[(i, "L")], idx_p[(i, "R")]) for i in range(N)]
                for (p0, p1) in pairs:
                    _twist(n, p0, p1, kt / rb ** 2, K_t)
                    _twist(n, p0, p1, ct / rb ** 2, C_t)
        T1 = gs.torque_nm * (1.0 + gs.z_ring / gs.z_sun)
        f_ext = np.zeros(n)
        f_ext[:H] = gs.torque_nm / (H * rb_in)
        f_ext[ic] = -T1 / a
        rigid = np.array([2.0 * ca] * H + [ca] * (N * H) + [1.0])
        F0 = gs.torque_nm / (H * N * rb_in * cb)
        radii = {"sun": rb_in, "planet": rb_p, "carrier": a}
    else:
        rb_in, rb_out = geo.gears["pinion"].r_b * MM, geo.gears["gear"].r_b * MM
        names = [f"pinion_{s}" for s in sides] + [f"gear_{s}" for s in sides]
        n = len(names)
        m_in, m_out = gs.inertia_pinion_kgm2 / rb_in ** 2, gs.inertia_gear_kgm2 / rb_out ** 2
        mass = np.array([m_in] * H + [m_out] * H)
        kinds = ("",)
        k_spec = {"": gs.k_mean_gn_m}
        rows, kind_idx = [], []
        for k, _s in enumerate(sides):
            row = np.zeros(n)
            row[k] = cb
            row[H + k] = -cb
            rows.append(row)
            kind_idx.append(0)
        m_e = {"": 1.0 / (1.0 / m_in + 1.0 / m_out)}
        K_t, C_t = np.zeros((n, n)), np.zeros((n, n))
        if H == 2:
            for off, rb, I, kt in ((0, rb_in, gs.inertia_pinion_kgm2, gs.twist_stiffness_pinion_nm_rad),
                                   (H, rb_out, gs.inertia_gear_kgm2, gs.twist_stiffness_gear_nm_rad)):
                ct = 2.0 * gs.damping_ratio_twist * math.sqrt(kt * I / 2.0)
                _twist(n, off, off + 1, kt / rb ** 2, K_t)
                _twist(n, off, off + 1, ct / rb ** 2, C_t)
        T1 = gs.torque_nm * gs.z_gear / gs.z_pinion
        f_ext = np.zeros(n)
        f_ext[:H] = gs.torque_nm / (H * rb_in)
        f_ext[H:] = -T1 / (H * rb_out)
        rigid = np.ones(n)
        F0 = gs.torque_nm / (H * rb_in * cb)
        radii = {"pinion": rb_in, "gear": rb_out}

    G = np.array(rows)
    kind_index = np.array(kind_idx, dtype=np.int64)
    k_of_kind = {}
    for kind in kinds:
        spec = k_spec[kind]
        mg = geo.meshes[kind]
        k_of_kind[kind] = (iso_mesh_stiffness_n_m(gs, mg.eps_alpha, tr.beta_b) if spec == "iso"
                           else float(spec) * GN)
    k_mean = np.array([k_of_kind[kinds[k]] for k in kind_idx])
    c_kind = {kind: 2.0 * gs.damping_ratio_mesh * math.sqrt(k_of_kind[kind] * m_e[kind]) for kind in kinds}
    c_mesh = np.array([c_kind[kinds[k]] for k in kind_idx])
    ratios = {"sp": gs.sinusoid_ratio_sp, "rp": gs.sinusoid_ratio_rp, "": gs.sinusoid_ratio}
    waveforms = tuple(make_waveform(gs.waveform, geo.meshes[kd].eps_alpha, geo.meshes[kd].eps_beta,
                                    ratios[kd], gs.sinusoid_phase) for kd in kinds)
    b = gs.backlash_um * UM
    k0 = k_of_kind[kinds[0]]
    return Model(
        gearset=gs, geometry=geo, phasing=ph, coord_names=tuple(names), mass=mass, K_t=K_t, C_t=C_t,
        G=G, k_mean=k_mean, c_mesh=c_mesh, kind_index=kind_index, delays=np.array(ph.delays),
        kinds=kinds, waveforms=waveforms, backlash_m=b, te_amplitude_m=gs.te_amplitude_um * UM,
        te_phase_rad=math.radians(gs.te_phase_deg), damping_always=(gs.mesh_damping == "always"),
        f_ext=f_ext, F0=F0, T1=T1, rigid_mode=rigid, omega_m=mesh_frequency_rad_s(gs),
        length_scale_m=b if b > 0.0 else UM, omega_ref=math.sqrt(k0 / m_e[kinds[0]]),
        base_radius_m=radii)


def static_solution(model: Model) -> np.ndarray:
    """Static equilibrium q with mean stiffness and every mesh in drive-side contact (docs/model.md (3.15)).

    (K_t + G^T K_m G) q = F_ext + G^T K_m b, solved in the reduced basis (the full matrix is singular
    along the rigid mode) and returned with no rigid-mode content (Phi^T M phi = 0). A translational
    model adds its pin-error offsets (docs/model.md (8.13)).
    """
    if getattr(model, "model_kind", "rotational") == "translational":

        return static_solution_translational(model)
    Phi = model.basis
    rhs = model.f_ext + model.G.T @ (model.k_mean * model.backlash_m)
    K_red = Phi.T @ model.K_mean @ Phi
    y = np.linalg.solve(K_red, Phi.T @ rhs)
    return Phi @ y
