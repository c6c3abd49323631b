"""Translational-rotational model of a planetary set (docs/model.md, "Translational model", (8.1)-(8.14)).

The rotational model (docs/model.md section 3) holds every centre fixed. Here the sun, the carrier and
the ring may translate in their plane (x, y), each planet moves radially and tangentially on its pin
(zeta, eta, in the frame rotating with the carrier), every helical body has one axial coordinate z, and
each helix half of the sun and of each planet keeps its own u = r_b theta, as in section 3. Lin & Parker
(1999) is the spur, one-half special case.

Every support is a spring (stiffness > 0), floating (0: no spring) or ``rigid``: a rigid support removes
its coordinate as an exact constraint, q_full = T q + q0 (8.1), never a stiff spring. A rigid pin ties the
planet's zeta, eta to the carrier (and to the pin position error, which goes into q0). So the model keeps
the data the rotational one gives, with a mass matrix M = T^T M_full T (diagonal unless rigid pins sit on
a floating carrier with unequally spaced planets), mesh rows G = G_full T with up to ten nonzeros, and a
constant mesh offset ``delta0`` = G_full q0 from rigid-pin errors (8.9).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.linalg import cholesky, null_space, solve_triangular

from herringbone.errors import InputError
from herringbone.model.geometry import Geometry, geometry, mesh_frequency_rad_s
from herringbone.model.mesh_force import two_flank_mesh_force
from herringbone.model.phasing import Phasing, mesh_sides, phasing
from herringbone.model.stiffness import Waveform, iso_mesh_stiffness_n_m, make_waveform
from herringbone.parameters.gearset import GearSet

MM = 1e-3
UM = 1e-6
GN = 1e9
RIGID = "rigid"
# A candidate rigid-body mode is accepted when every constraint row annihilates it to this relative size.
NULL_TOL = 1e-10


# ------------------------------------------------------------------------------ lumped geometry
@dataclass(frozen=True)
class Lumped:
    """The five numbers the translational equations use from the geometry, SI (8.3)."""

    r_bs: float        # base radius of the sun, m
    r_bp: float        # base radius of the planet, m
    r_br: float        # base radius of the ring, m
    r_c: float         # carrier radius (centre distance), m
    alpha: float       # transverse operating pressure angle, rad (both meshes)


def lumped_geometry(gs: GearSet, geo: Geometry) -> Lumped:
    """Derived base radii, carrier radius and pressure angle, each replaced by its override if given."""
    def pick(override, derived_mm):
        return (override if override is not None else derived_mm) * MM

    alpha = (math.radians(gs.operating_pressure_angle_deg) if gs.operating_pressure_angle_deg is not None
             else geo.transverse.alpha_t)
    return Lumped(r_bs=pick(gs.base_radius_sun_mm, geo.gears["sun"].r_b),
                  r_bp=pick(gs.base_radius_planet_mm, geo.gears["planet"].r_b),
                  r_br=pick(gs.base_radius_ring_mm, geo.gears["ring"].r_b),
                  r_c=pick(gs.carrier_radius_mm, geo.center_distance), alpha=alpha)


def _is_rigid(value) -> bool:
    return isinstance(value, str) and value == RIGID


def _free(value) -> bool:
    """The support leaves its coordinate in the model (a spring or floating)."""
    return not _is_rigid(value)


def _k(value) -> float:
    return 0.0 if _is_rigid(value) else float(value)


def check_translational(gs: GearSet) -> None:
    """Physics checks of a translational gear set that need its geometry (docs/model.md, (8.3), (8.12)).

    Lumped overrides that contradict each other (or the derived values they replace), a missing mass of
    a body that can move, and single-helical bodies left axially floating (their thrust has nothing to
    react it: the body screws along its helix, a mechanism) are InputErrors naming the key.
    """
    if not gs.is_planetary:
        _check_pair(gs)
        return
    geo = geometry(gs)
    lp = lumped_geometry(gs, geo)
    given = {k: getattr(gs, k) is not None for k in
             ("base_radius_sun_mm", "base_radius_planet_mm", "base_radius_ring_mm", "carrier_radius_mm")}

    def key_of(*names):
        for n in names:
            if given[n]:
                return n
        return names[0]

    mm = lambda v: f"{v / MM:.4g} mm"  # noqa: E731
    order = [
        (lp.r_bs < lp.r_c, ("base_radius_sun_mm", "carrier_radius_mm"),
         f"the sun base radius {mm(lp.r_bs)} must be below the carrier radius {mm(lp.r_c)} "
         f"(base_radius_sun_mm, carrier_radius_mm)"),
        (lp.r_bp < lp.r_c, ("base_radius_planet_mm", "carrier_radius_mm"),
         f"the planet base radius {mm(lp.r_bp)} must be below the carrier radius {mm(lp.r_c)} "
         f"(base_radius_planet_mm, carrier_radius_mm)"),
        (lp.r_br > lp.r_bs and lp.r_br > lp.r_bp,
         ("base_radius_ring_mm", "base_radius_sun_mm", "base_radius_planet_mm"),
         f"the ring base radius {mm(lp.r_br)} must exceed the sun's {mm(lp.r_bs)} and the planet's "
         f"{mm(lp.r_bp)} (base_radius_ring_mm, base_radius_sun_mm, base_radius_planet_mm)"),
        (lp.r_br - lp.r_bp < lp.r_c, ("base_radius_ring_mm", "base_radius_planet_mm", "carrier_radius_mm"),
         f"ring minus planet base radius {mm(lp.r_br - lp.r_bp)} must be below the carrier radius "
         f"{mm(lp.r_c)} (internal mesh: r_br - r_bp = r_c cos(alpha); base_radius_ring_mm, "
         f"base_radius_planet_mm, carrier_radius_mm)"),
    ]
    for ok, keys, what in order:
        if not ok:
            raise InputError(what, key=key_of(*keys))
    helical = gs.helix_angle_deg > 0.0
    sun_moves = _free(gs.bearing_stiffness_sun_n_m) or (helical and _free(gs.axial_stiffness_sun_n_m))
    if sun_moves and gs.mass_sun_kg is None:
        raise InputError("required: the sun can translate (a bearing or axial support is not rigid)",
                         key="mass_sun_kg")
    if _free(gs.bearing_stiffness_carrier_n_m) and gs.mass_carrier_kg is None:
        raise InputError("required: the carrier can translate (bearing_stiffness_carrier_n_m is not rigid)",
                         key="mass_carrier_kg")
    ring_moves = _free(gs.bearing_stiffness_ring_n_m) or (helical and _free(gs.axial_stiffness_ring_n_m))
    if ring_moves and gs.mass_ring_kg is None:
        raise InputError("required: the ring can translate (a bearing or axial support is not rigid)",
                         key="mass_ring_kg")
    if _free(gs.torsional_stiffness_ring_nm_rad) and gs.inertia_ring_kgm2 is None:
        raise InputError("required: the ring can rotate (torsional_stiffness_ring_nm_rad is not rigid)",
                         key="inertia_ring_kgm2")
    planet_moves = _free(gs.bearing_stiffness_planet_n_m) or (helical and _free(gs.axial_stiffness_planet_n_m))
    if planet_moves and not gs.mass_planet_kg:
        raise InputError("must be > 0: the planets can translate on their pins", key="mass_planet_kg")
    # Each planet's two meshes hold the central members' relative lateral position through first
    # harmonics of psi_n only (rank <= 2 for any N), so two laterally floating central members leave two
    # zero-stiffness mechanisms (their relative translation, planets rolling). At most one may float.
    floating = [k for k in ("bearing_stiffness_sun_n_m", "bearing_stiffness_carrier_n_m", "bearing_stiffness_ring_n_m")
                if not _is_rigid(getattr(gs, k)) and _k(getattr(gs, k)) == 0.0]
    if len(floating) > 1:
        raise InputError(f"only one central member may float laterally ({', '.join(floating)} are 0): two "
                         f"floating members leave their relative translation unheld (two mechanisms)",
                         key=floating[-1])
    if helical and gs.halves == 1:
        for key, body in (("axial_stiffness_sun_n_m", "sun"), ("axial_stiffness_planet_n_m", "planet"),
                          ("axial_stiffness_ring_n_m", "ring")):
            if not _is_rigid(getattr(gs, key)) and float(getattr(gs, key)) == 0.0:
                raise InputError(f"a single-helical {body} cannot float axially: nothing reacts its thrust "
                                 f"(it would screw along its helix); give an axial stiffness or 'rigid'", key=key)


def _check_pair(gs: GearSet) -> None:
    """Checks of a translational pair (docs/model.md, "The translational pair")."""
    helical = gs.helix_angle_deg > 0.0
    for body in ("pinion", "gear"):
        bearing = getattr(gs, f"bearing_stiffness_{body}_n_m")
        axial = getattr(gs, f"axial_stiffness_{body}_n_m")
        if not _is_rigid(bearing) and float(bearing) == 0.0:
            # one mesh line holds a gear's centre in one direction only: it would slide across it
            raise InputError(f"the {body} of a pair cannot float laterally (it would slide across the line "
                             f"of action); give a bearing stiffness or 'rigid'", key=f"bearing_stiffness_{body}_n_m")
        if (_free(bearing) or (helical and _free(axial))) and getattr(gs, f"mass_{body}_kg") is None:
            raise InputError(f"required: the {body} can translate", key=f"mass_{body}_kg")
        if helical and gs.halves == 1 and not _is_rigid(axial) and float(axial) == 0.0:
            raise InputError(f"a single-helical {body} cannot float axially: nothing reacts its thrust; give "
                             f"an axial stiffness or 'rigid'", key=f"axial_stiffness_{body}_n_m")


# ------------------------------------------------------------------------------ the model
@dataclass(frozen=True, eq=False)
class TranslationalModel:
    """Assembled translational model of one planetary set, SI units (docs/model.md (8.1)-(8.14)).

    The same kind of data as the rotational :class:`herringbone.model.assembly.Model`: M (``M``, with
    ``mass`` its diagonal), the support and twist springs and dampers (``K_t``, ``C_t``), the mesh rows
    (``G`` for the drive flank, ``G_coast`` for the coast flank), per-mesh stiffness, damping and delays,
    F_ext, the rigid-body modes (``rigid_modes``, one column each) and the reduced basis. ``delta0`` is
    the constant mesh deflection of rigid-pin position errors: delta = G q + delta0 - e(t).
    """

    gearset: GearSet
    geometry: Geometry
    phasing: Phasing
    lumped: Lumped | None       # None for a pair
    coord_names: tuple[str, ...]
    M: np.ndarray               # (n, n) kg
    K_t: np.ndarray             # (n, n) N/m: supports and twist springs (everything but the meshes)
    C_t: np.ndarray             # (n, n) N s/m: support and twist dampers
    G: np.ndarray               # (m, n) drive-flank mesh rows
    G_coast: np.ndarray         # (m, n) coast-flank mesh rows (same sign convention: contact at < -b)
    delta0: np.ndarray          # (m,) m, constant mesh deflection from rigid-pin errors
    k_mean: np.ndarray
    c_mesh: np.ndarray
    kind_index: np.ndarray
    delays: np.ndarray
    kinds: tuple[str, ...]
    waveforms: tuple[Waveform, ...]
    backlash_m: float
    te_amplitude_m: float
    te_phase_rad: float
    damping_always: bool
    f_ext: np.ndarray           # (n,) N: torques and the pin-spring forces of pin errors
    F0: float                   # static force of one half-mesh with equal sharing, N
    T1: float                   # carrier torque balancing the set, N m
    rigid_modes: np.ndarray     # (n, r)
    rigid_mode_names: tuple[str, ...]
    omega_m: float
    length_scale_m: float
    omega_ref: float
    full_names: tuple[str, ...]
    T: np.ndarray               # (n_full, n): q_full = T q + q0
    q0: np.ndarray              # (n_full,)
    G_full: np.ndarray          # (m, n_full)
    supports: tuple = ()        # (name, row over full coordinates, k, c, offset) per support spring
    base_radius_m: dict = field(default_factory=dict)

    model_kind = "translational"

    # ------------------------------------------------------------------ sizes
    @property
    def n_coords(self) -> int:
        return self.M.shape[0]

    @property
    def n_rigid(self) -> int:
        return self.rigid_modes.shape[1]

    @property
    def n_dof(self) -> int:
        """Vibratory degrees of freedom: coordinates less every rigid-body mode."""
        return self.n_coords - self.n_rigid

    @property
    def n_meshes(self) -> int:
        return self.G.shape[0]

    @property
    def mesh_names(self) -> tuple[str, ...]:
        return self.phasing.names

    @property
    def T_m(self) -> float:
        return 2.0 * math.pi / self.omega_m

    @cached_property
    def mass(self) -> np.ndarray:
        """Diagonal of M (M itself is diagonal iff ``mass_is_diagonal``)."""
        return np.diag(self.M).copy()

    @cached_property
    def mass_is_diagonal(self) -> bool:
        off = self.M - np.diag(self.mass)
        return bool(np.abs(off).max() <= 1e-14 * np.abs(self.mass).max())

    @property
    def rigid_mode(self) -> np.ndarray:
        """Refused: code written for the rotational model's one rigid mode (shooting, continuation)
        reads neither ``delta0`` nor ``G_coast`` nor a full M, so it must not run this model; the
        integrators that do (engine.simulate, run_batch, the reference) use ``rigid_modes``."""
        raise InputError("shooting and continuation are not available for model 'translational' (time "
                         "integration, inspect and modes are); they would ignore its pin errors, coast flank "
                         "and further rigid modes", key="model")

    # ------------------------------------------------------------------ rigid modes and reduced basis
    @cached_property
    def projector(self) -> np.ndarray:
        """P = I - R (R^T M R)^-1 R^T M: removes all rigid-mode content of q or q' (8.12)."""
        R = self.rigid_modes
        MR = self.M @ R
        return np.eye(self.n_coords) - R @ np.linalg.solve(R.T @ MR, MR.T)

    @cached_property
    def basis(self) -> np.ndarray:
        """Phi (n, n - r): Phi^T M Phi = I, Phi^T M R = 0."""
        W = null_space((self.M @ self.rigid_modes).T)
        L = cholesky(W.T @ self.M @ W, lower=True)
        return solve_triangular(L, W.T, lower=True).T

    def reduce(self, q: np.ndarray) -> np.ndarray:
        return self.basis.T @ (self.M @ q)

    # ------------------------------------------------------------------ linear mean-stiffness system
    @cached_property
    def K_mean(self) -> np.ndarray:
        return self.K_t + self.G.T @ (self.k_mean[:, None] * self.G)

    @cached_property
    def C_mean(self) -> np.ndarray:
        return self.C_t + self.G.T @ (self.c_mesh[:, None] * self.G)

    def reduced_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        Phi = self.basis
        return Phi.T @ self.K_mean @ Phi, Phi.T @ self.C_mean @ Phi

    # ------------------------------------------------------------------ time-varying parts
    def mesh_phase(self, t):
        t = np.asarray(t, dtype=float)
        return t[..., None] / self.T_m - self.delays

    def stiffness(self, t):
        return self.stiffness_at_phase(np.asarray(t, dtype=float) / self.T_m)

    def stiffness_at_phase(self, base):
        """k_m at ``base`` mesh periods after a period start (as the rotational model's), N/m."""
        u = np.asarray(base, dtype=float)[..., None] - self.delays
        out = np.empty(u.shape)
        for k, wf in enumerate(self.waveforms):
            sel = self.kind_index == k
            out[..., sel] = wf(u[..., sel]) * self.k_mean[sel]
        return out

    def transmission_error(self, t):
        return self.transmission_error_at_phase(np.asarray(t, dtype=float) / self.T_m)

    def transmission_error_at_phase(self, base):
        u = np.asarray(base, dtype=float)[..., None] - self.delays
        arg = 2.0 * np.pi * u + self.te_phase_rad
        return self.te_amplitude_m * np.sin(arg), self.te_amplitude_m * self.omega_m * np.cos(arg)

    def flank_forces(self, q, qd, t):
        """(d_drive, d_coast, F_drive, F_coast) of every half-mesh (8.10): each flank along its own line.

        Drive contact where d_drive > b, coast contact where d_coast < -b (F_coast <= 0). The mesh damper
        acts along the drive line at every deflection (``mesh_damping: always``), or along the flank in
        contact (``contact``); with fixed centres G_coast = G and this is (P5) exactly.
        """
        return self.flank_forces_at_phase(q, qd, np.asarray(t, dtype=float) / self.T_m)

    def flank_forces_at_phase(self, q, qd, base, stiffness_base=None):
        """:meth:`flank_forces` at ``base`` mesh periods after a period start (the integrators' clock).
        ``q``, ``qd`` may be (n,) or (samples, n) with ``base`` (samples,); the stiffness read at
        ``stiffness_base`` if given (as :meth:`herringbone.model.assembly.Model.mesh_forces_at_phase`)."""
        e, ed = self.transmission_error_at_phase(base)
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        d = q @ self.G.T + self.delta0 - e
        dc = q @ self.G_coast.T + self.delta0 - e
        rate, rate_c = qd @ self.G.T - ed, qd @ self.G_coast.T - ed
        k = self.stiffness_at_phase(base if stiffness_base is None else stiffness_base)
        Fd, Fc = two_flank_mesh_force(d, dc, rate, rate_c, k, self.backlash_m, self.c_mesh, self.damping_always)
        return d, dc, Fd, Fc

    def acceleration(self, q, qd, t):
        """q'' of (8.11)."""
        return self.acceleration_at_phase(q, qd, np.asarray(t, dtype=float) / self.T_m)

    def acceleration_at_phase(self, q, qd, base, stiffness_base=None):
        """q'' of (8.11) at ``base`` mesh periods after a period start."""
        _, _, Fd, Fc = self.flank_forces_at_phase(q, qd, base, stiffness_base)
        rhs = self.f_ext - self.C_t @ qd - self.K_t @ q - self.G.T @ Fd - self.G_coast.T @ Fc
        return np.linalg.solve(self.M, rhs) if not self.mass_is_diagonal else rhs / self.mass

    # ------------------------------------------------------------------ support forces
    def support_forces(self, q: np.ndarray) -> dict[str, float]:
        """Spring force of every elastic support at state q, N (N m / r_b for the ring's torsion)."""
        qf = self.T @ q + self.q0
        return {name: float(k * (row @ qf + off)) for name, row, k, c, off in self.supports}


    # ------------------------------------------------------------------ what the integrators reduce
    @cached_property
    def support_table(self) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(names, rows A (s, n) over q, k (s,), c (s,), constant stretch s0 (s,)) of the elastic supports:
        the force a support carries is F_s = k_s (A_s q + s0_s) + c_s A_s q' (8.7), (8.19), N."""
        names = tuple(nm for nm, *_ in self.supports)
        n = self.n_coords
        A = np.array([row @ self.T for _, row, *_ in self.supports]).reshape(len(names), n)
        k = np.array([sp[2] for sp in self.supports], dtype=float)
        c = np.array([sp[3] for sp in self.supports], dtype=float)
        s0 = np.array([row @ self.q0 + off for _, row, _, _, off in self.supports], dtype=float)
        return names, A, k, c, s0

    @cached_property
    def bearing_pairs(self) -> tuple[tuple[str, int, int], ...]:
        """(body, i, j): the two lateral supports of a body (x and y, or a pin's radial and tangential)
        whose resultant is the body's radial bearing load (8.20)."""
        names = self.support_table[0]
        idx = {nm: i for i, nm in enumerate(names)}
        out = []
        bodies = ["sun", "carrier", "ring", "pinion", "gear"]
        for b in bodies:
            if f"{b}_x" in idx and f"{b}_y" in idx:
                out.append((b, idx[f"{b}_x"], idx[f"{b}_y"]))
        for nm in names:
            if nm.endswith("_radial") and nm.replace("_radial", "_tangential") in idx:
                out.append((nm[: -len("_radial")], idx[nm], idx[nm.replace("_radial", "_tangential")]))
        return tuple(out)

    @cached_property
    def planet_groups(self) -> tuple[tuple[str, tuple[int, ...]], ...]:
        """(kind, mesh indices) per mesh kind and planet, planets in order: the half-meshes whose forces
        sum to F_n of (8.14). Empty for a pair (no load sharing)."""
        if self.lumped is None:
            return ()
        ph = self.phasing
        N = self.gearset.n_planets
        out = []
        for kind in self.kinds:
            for p in range(1, N + 1):
                out.append((kind, tuple(m for m, (kd, pl) in enumerate(zip(ph.kinds, ph.planets))
                                        if kd == kind and pl == p)))
        return tuple(out)

    @cached_property
    def orbit_coords(self) -> tuple[int, ...]:
        """Indices of the sun's x, y (pair: none) when the sun can move laterally; else ()."""
        cn = self.coord_names
        return (cn.index("sun_x"), cn.index("sun_y")) if "sun_x" in cn and "sun_y" in cn else ()

    @cached_property
    def axial_coords(self) -> tuple[int, ...]:
        """Indices of the axial coordinates z the supports leave."""
        return tuple(i for i, nm in enumerate(self.coord_names) if nm.endswith("_z"))


# h^j: +1 for a right-hand sun (or pinion) half, -1 for left; the L half is right-hand (8.6).
HANDS = {"L": +1, "R": -1}


def assemble_translational(gs: GearSet, geo: Geometry | None = None) -> TranslationalModel:
    """Assemble the translational model of a planetary set (docs/model.md (8.1)-(8.12))."""
    if not gs.is_planetary:
        return assemble_pair_translational(gs, geo)
    geo = geo or geometry(gs)
    ph = phasing(gs, geo)
    lp = lumped_geometry(gs, geo)
    tr = geo.transverse
    bb = tr.beta_b
    cb, sb = math.cos(bb), math.sin(bb)
    helical = bb > 0.0
    H = gs.halves
    sides = mesh_sides(gs)
    hand = HANDS
    N = gs.n_planets
    psi = ph.psi_rad
    a = lp.alpha
    sa, ca = math.sin(a), math.cos(a)

    # ---- full coordinate set and which supports remove which coordinates (8.1)
    full: list[str] = []
    mass_full: list[float] = []
    ms = gs.mass_sun_kg or 0.0
    mp = gs.mass_planet_kg or 0.0
    mc = gs.mass_carrier_kg or 0.0
    mr = gs.mass_ring_kg or 0.0
    m_s_half = gs.inertia_sun_kgm2 / lp.r_bs ** 2
    m_p_half = gs.inertia_planet_kgm2 / lp.r_bp ** 2

    def add(name, m):
        full.append(name)
        mass_full.append(m)

    add("sun_x", ms); add("sun_y", ms)  # noqa: E702
    if helical:
        add("sun_z", ms)
    for s in sides:
        add(f"sun_{s}", m_s_half)
    for i in range(N):
        add(f"p{i + 1}_zeta", mp); add(f"p{i + 1}_eta", mp)  # noqa: E702
        if helical:
            add(f"p{i + 1}_z", mp)
        for s in sides:
            add(f"p{i + 1}_{s}", m_p_half)
    add("carrier_x", mc); add("carrier_y", mc)  # noqa: E702
    add("carrier", gs.inertia_carrier_kgm2 / lp.r_c ** 2)
    add("ring_x", mr); add("ring_y", mr)  # noqa: E702
    if helical:
        add("ring_z", mr)
    add("ring_u", (gs.inertia_ring_kgm2 or 0.0) / lp.r_br ** 2)
    fi = {nm: k for k, nm in enumerate(full)}
    nf = len(full)

    support_of = {"sun_x": gs.bearing_stiffness_sun_n_m, "sun_y": gs.bearing_stiffness_sun_n_m,
                  "sun_z": gs.axial_stiffness_sun_n_m,
                  "carrier_x": gs.bearing_stiffness_carrier_n_m, "carrier_y": gs.bearing_stiffness_carrier_n_m,
                  "ring_x": gs.bearing_stiffness_ring_n_m, "ring_y": gs.bearing_stiffness_ring_n_m,
                  "ring_z": gs.axial_stiffness_ring_n_m, "ring_u": gs.torsional_stiffness_ring_nm_rad}
    for i in range(N):
        support_of[f"p{i + 1}_zeta"] = gs.bearing_stiffness_planet_n_m
        support_of[f"p{i + 1}_eta"] = gs.bearing_stiffness_planet_n_m
        support_of[f"p{i + 1}_z"] = gs.axial_stiffness_planet_n_m
    kept = [nm for nm in full if not _is_rigid(support_of.get(nm, 0.0))]
    col = {nm: k for k, nm in enumerate(kept)}
    n = len(kept)
    T = np.zeros((nf, n))
    q0 = np.zeros(nf)
    for nm in kept:
        T[fi[nm], col[nm]] = 1.0
    e_r = np.array(gs.planet_pin_error_radial_um or [0.0] * N) * UM
    e_t = np.array(gs.planet_pin_error_tangential_um or [0.0] * N) * UM
    pins_rigid = _is_rigid(gs.bearing_stiffness_planet_n_m)
    if pins_rigid:
        # A rigid pin carries the planet with the carrier: zeta = x_c cos psi + y_c sin psi + e_r,
        # eta = -x_c sin psi + y_c cos psi + u_c + e_t (8.2).
        for i in range(N):
            z_, e_ = fi[f"p{i + 1}_zeta"], fi[f"p{i + 1}_eta"]
            c, s_ = math.cos(psi[i]), math.sin(psi[i])
            if "carrier_x" in col:
                T[z_, col["carrier_x"]] = c
                T[e_, col["carrier_x"]] = -s_
                T[z_, col["carrier_y"]] = s_
                T[e_, col["carrier_y"]] = c
            T[e_, col["carrier"]] = 1.0
            q0[z_], q0[e_] = e_r[i], e_t[i]

    # ---- support springs and dampers over the full coordinates (8.7)
    zb = gs.damping_ratio_bearing
    supports = []

    def unit(nm):
        r = np.zeros(nf)
        r[fi[nm]] = 1.0
        return r

    def spring(name, row, k, m_body, offset=0.0):
        if k > 0.0:
            supports.append((name, row, k, 2.0 * zb * math.sqrt(k * m_body), offset))

    for nm, body_m in (("sun_x", ms), ("sun_y", ms), ("sun_z", ms), ("carrier_x", mc), ("carrier_y", mc),
                       ("ring_x", mr), ("ring_y", mr), ("ring_z", mr)):
        if nm in col:
            spring(nm, unit(nm), _k(support_of[nm]), body_m)
    if "ring_u" in col:
        kt = _k(gs.torsional_stiffness_ring_nm_rad) / lp.r_br ** 2
        spring("ring_u", unit("ring_u"), kt, mass_full[fi["ring_u"]])
    for i in range(N):
        p = f"p{i + 1}"
        if not pins_rigid:
            c, s_ = math.cos(psi[i]), math.sin(psi[i])
            rad = -unit(f"{p}_zeta")
            tan = -unit(f"{p}_eta") + unit("carrier")
            rad[fi["carrier_x"]] += c
            rad[fi["carrier_y"]] += s_
            tan[fi["carrier_x"]] -= s_
            tan[fi["carrier_y"]] += c
            kp = _k(gs.bearing_stiffness_planet_n_m)
            spring(f"{p}_radial", rad, kp, mp, e_r[i])
            spring(f"{p}_tangential", tan, kp, mp, e_t[i])
        if f"{p}_z" in col:
            spring(f"{p}_z", unit(f"{p}_z"), _k(gs.axial_stiffness_planet_n_m), mp)
    # Twist springs of section 3 between the halves of the sun and of each planet.
    twists = []
    if H == 2:
        for body, rb, I, kt in (("sun", lp.r_bs, gs.inertia_sun_kgm2, gs.twist_stiffness_sun_nm_rad),
                                ("planet", lp.r_bp, gs.inertia_planet_kgm2, gs.twist_stiffness_planet_nm_rad)):
            ct = 2.0 * gs.damping_ratio_twist * math.sqrt(kt * I / 2.0)
            names = ["sun"] if body == "sun" else [f"p{i + 1}" for i in range(N)]
            for b_ in names:
                row = unit(f"{b_}_L") - unit(f"{b_}_R")
                twists.append((f"{b_}_twist", row, kt / rb ** 2, ct / rb ** 2, 0.0))

    # ---- mesh rows, drive and coast flank (8.4)-(8.6)
    rows, rows_c, kind_idx = [], [], []
    kinds = ("sp", "rp")
    for kind in kinds:
        for i in range(N):
            p = f"p{i + 1}"
            for s in sides:
                chi = -hand[s] if kind == "sp" else hand[s]
                r, rc = np.zeros(nf), np.zeros(nf)
                c_ = "sun" if kind == "sp" else "ring"
                sgn = -1.0 if kind == "sp" else 1.0     # psi_sn = psi - alpha, psi_rn = psi + alpha
                for row, flank in ((r, 1.0), (rc, -1.0)):
                    ang = psi[i] + sgn * flank * a
                    row[fi[f"{c_}_x"]] = -cb * math.sin(ang)
                    row[fi[f"{c_}_y"]] = cb * math.cos(ang)
                    row[fi[f"{p}_zeta"]] = sgn * flank * cb * sa
                    row[fi[f"{p}_eta"]] = -cb * ca
                    if kind == "sp":
                        row[fi[f"sun_{s}"]] = cb
                        row[fi[f"{p}_{s}"]] = -cb
                    else:
                        row[fi["ring_u"]] = cb
                        row[fi[f"{p}_{s}"]] = cb
                    if helical:
                        row[fi[f"{c_}_z"]] = chi * sb
                        row[fi[f"{p}_z"]] = -chi * sb
                rows.append(r)
                rows_c.append(rc)
                kind_idx.append(kinds.index(kind))
    G_full = np.array(rows)
    G = G_full @ T
    G_coast = np.array(rows_c) @ T
    delta0 = G_full @ q0
    delta0[np.abs(delta0) < 1e-300] = 0.0

    K_t, C_t = np.zeros((n, n)), np.zeros((n, n))
    f_ext = np.zeros(n)
    for _name, row, k, c, off in supports + twists:
        rt = row @ T
        K_t += k * np.outer(rt, rt)
        C_t += c * np.outer(rt, rt)
        f_ext -= k * rt * (row @ q0 + off)
    M = T.T @ (np.array(mass_full)[:, None] * T)

    # ---- external torques (8.8): T_1 from the rigid rotation, F_ext . phi = 0
    T0 = gs.torque_nm
    T1 = 2.0 * T0 * lp.r_c * ca / lp.r_bs
    f_full = np.zeros(nf)
    for s in sides:
        f_full[fi[f"sun_{s}"]] = T0 / (H * lp.r_bs)
    f_full[fi["carrier"]] = -T1 / lp.r_c
    f_ext += T.T @ f_full

    # ---- mesh stiffness and damping as in section 3
    k_spec = {"sp": gs.k_mean_sp_gn_m, "rp": gs.k_mean_rp_gn_m}
    k_of_kind = {kd: (iso_mesh_stiffness_n_m(gs, geo.meshes[kd].eps_alpha, bb) if k_spec[kd] == "iso"
                      else float(k_spec[kd]) * GN) for kd in kinds}
    kind_index = np.array(kind_idx, dtype=np.int64)
    k_mean = np.array([k_of_kind[kinds[k]] for k in kind_idx])
    m_e = {"sp": 1.0 / (1.0 / m_s_half + 1.0 / m_p_half), "rp": m_p_half}
    c_kind = {kd: 2.0 * gs.damping_ratio_mesh * math.sqrt(k_of_kind[kd] * m_e[kd]) for kd in kinds}
    c_mesh = np.array([c_kind[kinds[k]] for k in kind_idx])
    ratios = {"sp": gs.sinusoid_ratio_sp, "rp": gs.sinusoid_ratio_rp}
    waveforms = tuple(make_waveform(gs.waveform, geo.meshes[kd].eps_alpha, geo.meshes[kd].eps_beta,
                                    ratios[kd], gs.sinusoid_phase) for kd in kinds)

    # ---- rigid-body modes (8.12): analytic candidates, checked against the numerical null space
    constraint_rows = [G] + [np.sqrt(k) * (row @ T)[None, :] for _, row, k, _, _ in supports + twists]
    A = np.vstack(constraint_rows)
    A = A / np.maximum(np.abs(A).max(axis=1, keepdims=True), 1e-300)
    cands = {}
    rot = np.zeros(nf)
    for s in sides:
        rot[fi[f"sun_{s}"]] = 2.0 * ca
    for i in range(N):
        rot[fi[f"p{i + 1}_eta"]] = 1.0
        for s in sides:
            rot[fi[f"p{i + 1}_{s}"]] = ca
    rot[fi["carrier"]] = 1.0
    cands["rotation"] = rot
    if helical:
        ax = np.zeros(nf)
        for nm in full:
            if nm.endswith("_z"):
                ax[fi[nm]] = 1.0
        cands["axial"] = ax
    accepted, names_ok = [], []
    sel = np.array([fi[nm] for nm in kept])
    for lab, v in cands.items():
        qv = v[sel]
        if np.abs(T @ qv - v).max() > 1e-12:
            continue                    # it would move a coordinate a rigid support holds
        if np.abs(A @ qv).max() <= NULL_TOL * np.abs(qv).max():
            accepted.append(qv)
            names_ok.append(lab)
    sv = np.linalg.svd(A, compute_uv=False)
    nullity = n - int(np.sum(sv > NULL_TOL * sv.max() * max(A.shape)))
    if nullity != len(accepted):
        raise InputError(f"the supports leave {nullity - len(accepted)} mechanism(s) besides the rigid-body "
                         f"modes ({', '.join(names_ok) or 'none'}): a body floats with nothing to hold it; "
                         f"give it a support stiffness", key="model")
    R = np.array(accepted).T if accepted else np.zeros((n, 0))
    if "rotation" not in names_ok:
        raise InputError("the train cannot turn: a torsional support holds it (no rigid rotation)", key="model")

    b = gs.backlash_um * UM
    return TranslationalModel(
        gearset=gs, geometry=geo, phasing=ph, lumped=lp, coord_names=tuple(kept), M=M, K_t=K_t, C_t=C_t,
        G=G, G_coast=G_coast, delta0=delta0, k_mean=k_mean, c_mesh=c_mesh, kind_index=kind_index,
        delays=np.array(ph.delays), kinds=kinds, waveforms=waveforms, backlash_m=b,
        te_amplitude_m=gs.te_amplitude_um * UM, te_phase_rad=math.radians(gs.te_phase_deg),
        damping_always=(gs.mesh_damping == "always"), f_ext=f_ext, F0=T0 / (H * N * lp.r_bs * cb), T1=T1,
        rigid_modes=R, rigid_mode_names=tuple(names_ok), omega_m=mesh_frequency_rad_s(gs),
        length_scale_m=b if b > 0.0 else UM, omega_ref=math.sqrt(k_of_kind["sp"] / m_e["sp"]),
        full_names=tuple(full), T=T, q0=q0, G_full=G_full, supports=tuple(supports),
        base_radius_m={"sun": lp.r_bs, "planet": lp.r_bp, "ring": lp.r_br, "carrier": lp.r_c})


def assemble_pair_translational(gs: GearSet, geo: Geometry | None = None) -> TranslationalModel:
    """The translational gear pair (docs/model.md (8.17)): pinion at the origin, gear at +x.

    Coordinates per body x, y, z (helical) and u of each half; per half j, with n = (sin alpha,
    cos alpha) the drive line of action: delta^j = cos(beta_b) ((r_1 - r_2) . n + u_1^j - u_2^j)
    - h^j sin(beta_b) (z_1 - z_2) - e^j(t); the coast line mirrors n (alpha -> -alpha).
    """
    geo = geo or geometry(gs)
    ph = phasing(gs, geo)
    tr = geo.transverse
    bb = tr.beta_b
    cb, sb = math.cos(bb), math.sin(bb)
    helical = bb > 0.0
    H = gs.halves
    sides = mesh_sides(gs)
    hand = HANDS
    a = tr.alpha_t
    r1, r2 = geo.gears["pinion"].r_b * MM, geo.gears["gear"].r_b * MM
    bodies = {"pinion": (r1, gs.inertia_pinion_kgm2, gs.mass_pinion_kg or 0.0, gs.bearing_stiffness_pinion_n_m,
                         gs.axial_stiffness_pinion_n_m, gs.twist_stiffness_pinion_nm_rad),
              "gear": (r2, gs.inertia_gear_kgm2, gs.mass_gear_kg or 0.0, gs.bearing_stiffness_gear_n_m,
                       gs.axial_stiffness_gear_n_m, gs.twist_stiffness_gear_nm_rad)}
    full, mass_full, support_of = [], [], {}
    for b_, (rb, I, m, kb, kz, _) in bodies.items():
        for c in ("x", "y") + (("z",) if helical else ()):
            full.append(f"{b_}_{c}")
            mass_full.append(m)
            support_of[f"{b_}_{c}"] = kz if c == "z" else kb
        for s_ in sides:
            full.append(f"{b_}_{s_}")
            mass_full.append(I / rb ** 2)
    fi = {nm: k for k, nm in enumerate(full)}
    nf = len(full)
    kept = [nm for nm in full if not _is_rigid(support_of.get(nm, 0.0))]
    col = {nm: k for k, nm in enumerate(kept)}
    n = len(kept)
    T = np.zeros((nf, n))
    for nm in kept:
        T[fi[nm], col[nm]] = 1.0
    q0 = np.zeros(nf)

    def unit(nm):
        r = np.zeros(nf)
        r[fi[nm]] = 1.0
        return r

    zb = gs.damping_ratio_bearing
    supports, twists = [], []
    for b_, (rb, I, m, _kb, _kz, kt) in bodies.items():
        for c in ("x", "y", "z"):
            nm = f"{b_}_{c}"
            if nm in col and _k(support_of[nm]) > 0.0:
                k = _k(support_of[nm])
                supports.append((nm, unit(nm), k, 2.0 * zb * math.sqrt(k * m), 0.0))
        if H == 2:
            ct = 2.0 * gs.damping_ratio_twist * math.sqrt(kt * I / 2.0)
            twists.append((f"{b_}_twist", unit(f"{b_}_L") - unit(f"{b_}_R"), kt / rb ** 2, ct / rb ** 2, 0.0))
    rows, rows_c = [], []
    for s_ in sides:
        for flank, out in ((1.0, rows), (-1.0, rows_c)):
            r = np.zeros(nf)
            sa = math.sin(flank * a)
            for b_, sgn in (("pinion", 1.0), ("gear", -1.0)):
                r[fi[f"{b_}_x"]] = sgn * cb * sa
                r[fi[f"{b_}_y"]] = sgn * cb * math.cos(a)
                r[fi[f"{b_}_{s_}"]] = sgn * cb
                if helical:
                    r[fi[f"{b_}_z"]] = -sgn * hand[s_] * sb
            out.append(r)
    G_full = np.array(rows)
    G, G_coast = G_full @ T, np.array(rows_c) @ T
    K_t, C_t = np.zeros((n, n)), np.zeros((n, n))
    for _, row, k, c, _ in supports + twists:
        rt = row @ T
        K_t += k * np.outer(rt, rt)
        C_t += c * np.outer(rt, rt)
    M = T.T @ (np.array(mass_full)[:, None] * T)
    T0 = gs.torque_nm
    T1 = T0 * gs.z_gear / gs.z_pinion
    f_full = np.zeros(nf)
    for s_ in sides:
        f_full[fi[f"pinion_{s_}"]] = T0 / (H * r1)
        f_full[fi[f"gear_{s_}"]] = -T1 / (H * r2)
    f_ext = T.T @ f_full
    k0 = (iso_mesh_stiffness_n_m(gs, geo.meshes[""].eps_alpha, bb) if gs.k_mean_gn_m == "iso"
          else float(gs.k_mean_gn_m) * GN)
    m_e = 1.0 / (1.0 / (gs.inertia_pinion_kgm2 / r1 ** 2) + 1.0 / (gs.inertia_gear_kgm2 / r2 ** 2))
    m_rows = len(rows)
    k_mean = np.full(m_rows, k0)
    c_mesh = np.full(m_rows, 2.0 * gs.damping_ratio_mesh * math.sqrt(k0 * m_e))
    waveforms = (make_waveform(gs.waveform, geo.meshes[""].eps_alpha, geo.meshes[""].eps_beta,
                               gs.sinusoid_ratio, gs.sinusoid_phase),)
    # rigid modes: the pair's rotation (every u = 1) and, with no axial support, the axial shift
    A = np.vstack([G] + [np.sqrt(k) * (row @ T)[None, :] for _, row, k, _, _ in supports + twists])
    A = A / np.maximum(np.abs(A).max(axis=1, keepdims=True), 1e-300)
    cands = {"rotation": np.array([1.0 if nm[-2:] in ("_L", "_R") else 0.0 for nm in full])}
    if helical:
        cands["axial"] = np.array([1.0 if nm.endswith("_z") else 0.0 for nm in full])
    sel = np.array([fi[nm] for nm in kept])
    accepted, names_ok = [], []
    for lab, v in cands.items():
        qv = v[sel]
        if np.abs(T @ qv - v).max() <= 1e-12 and np.abs(A @ qv).max() <= NULL_TOL * np.abs(qv).max():
            accepted.append(qv)
            names_ok.append(lab)
    sv = np.linalg.svd(A, compute_uv=False)
    nullity = n - int(np.sum(sv > NULL_TOL * sv.max() * max(A.shape)))
    if nullity != len(accepted) or "rotation" not in names_ok:
        raise InputError(f"the supports leave {nullity - len(accepted)} mechanism(s) besides the rigid-body "
                         f"modes ({', '.join(names_ok) or 'none'})", key="model")
    b = gs.backlash_um * UM
    return TranslationalModel(
        gearset=gs, geometry=geo, phasing=ph, lumped=None, coord_names=tuple(kept), M=M, K_t=K_t, C_t=C_t,
        G=G, G_coast=G_coast, delta0=np.zeros(m_rows), k_mean=k_mean, c_mesh=c_mesh,
        kind_index=np.zeros(m_rows, dtype=np.int64), delays=np.array(ph.delays), kinds=("",),
        waveforms=waveforms, backlash_m=b, te_amplitude_m=gs.te_amplitude_um * UM,
        te_phase_rad=math.radians(gs.te_phase_deg), damping_always=(gs.mesh_damping == "always"),
        f_ext=f_ext, F0=T0 / (H * r1 * cb), T1=T1, rigid_modes=np.array(accepted).T,
        rigid_mode_names=tuple(names_ok), omega_m=mesh_frequency_rad_s(gs), length_scale_m=b if b > 0.0 else UM,
        omega_ref=math.sqrt(k0 / m_e), full_names=tuple(full), T=T, q0=q0, G_full=G_full,
        supports=tuple(supports), base_radius_m={"pinion": r1, "gear": r2})


# ------------------------------------------------------------------------------ static state, load sharing
def static_solution_translational(model: TranslationalModel) -> np.ndarray:
    """Static q with mean stiffness, every mesh in drive-side contact, pin errors included (8.13).

    (K_t + G^T K_m G) q = F_ext + G^T K_m (b - delta0), solved in the reduced basis, no rigid content.
    """
    Phi = model.basis
    rhs = model.f_ext + model.G.T @ (model.k_mean * (model.backlash_m - model.delta0))
    K_red = Phi.T @ model.K_mean @ Phi
    return Phi @ np.linalg.solve(K_red, Phi.T @ rhs)


def static_mesh_forces(model: TranslationalModel, q: np.ndarray | None = None) -> np.ndarray:
    """Drive-flank force of every half-mesh in the static state q (default: docs/model.md (8.13), mean
    stiffness, in contact), N."""
    q = static_solution_translational(model) if q is None else q
    d0 = getattr(model, "delta0", 0.0)
    return model.k_mean * (model.G @ q + d0 - model.backlash_m)


def _planet_sums(model, forces: np.ndarray, kind: str) -> np.ndarray:
    """(..., N): per planet, the forces of ``kind`` summed over the helix halves."""
    ph = model.phasing
    N = model.gearset.n_planets
    out = np.zeros(forces.shape[:-1] + (N,))
    for m, (kd, p) in enumerate(zip(ph.kinds, ph.planets)):
        if kd == kind:
            out[..., p - 1] += forces[..., m]
    return out


def load_sharing_factor(model, forces: np.ndarray, kind: str = "sp") -> float:
    """k_gamma (8.14): N times the largest planet's share of the time-mean total force of ``kind``.

    ``forces`` is (m,) (one state, e.g. the static one) or (n_t, m) (a record window, time-averaged
    first). 1 = equal sharing; AGMA 6123 / ISO 6336-1's K_gamma.
    """
    f = np.asarray(forces, dtype=float)
    mean = f.mean(axis=0) if f.ndim == 2 else f
    per = _planet_sums(model, mean, kind)
    return float(per.size * per.max() / per.sum())


def dynamic_load_sharing_factor(model, forces: np.ndarray, kind: str = "sp") -> float:
    """k_gamma_dyn (8.14): max over planets and time of N F_n(t) / sum_n mean(F_n), forces (n_t, m)."""
    f = np.atleast_2d(np.asarray(forces, dtype=float))
    per = _planet_sums(model, f, kind)
    return float(per.shape[-1] * per.max() / per.mean(axis=0).sum())


def static_load_sharing(model) -> dict[str, float]:
    """k_gamma of both mesh kinds in the static state (mean stiffness)."""
    F = static_mesh_forces(model)
    return {kind: load_sharing_factor(model, F, kind) for kind in model.kinds}


# ------------------------------------------------------------------------------ rotating-frame terms
def rotating_frame_matrices(model: TranslationalModel, carrier_speed_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(G_gyro, K_centripetal) of the carrier frame, neglected by the model (docs/model.md (8.16)).

    Every lateral pair (x, y) of the sun, carrier and ring, and (zeta, eta) of each planet, is measured in
    the frame turning at Omega_c: m (x'' - 2 Omega y' - Omega^2 x), m (y'' + 2 Omega x' - Omega^2 y). So
    M q'' + (C + G_gyro) q' + (K + K_centripetal) q = ... with G_gyro skew and K_centripetal = -Omega^2
    m on the lateral coordinates, both mapped through T. Used to state the size of what is neglected.
    """
    names = model.full_names
    idx = {nm: i for i, nm in enumerate(names)}
    nf = len(names)
    mf = np.zeros(nf)
    # Masses of the full lateral coordinates: T^T diag(m) T gives back M, so read them from the
    # assembled model's parts by rebuilding from the gear set.
    gs = model.gearset
    body_mass = {"sun": gs.mass_sun_kg or 0.0, "carrier": gs.mass_carrier_kg or 0.0,
                 "ring": gs.mass_ring_kg or 0.0}
    pairs = []
    for b in ("sun", "carrier", "ring"):
        pairs.append((idx[f"{b}_x"], idx[f"{b}_y"], body_mass[b]))
    for n in range(1, gs.n_planets + 1):
        pairs.append((idx[f"p{n}_zeta"], idx[f"p{n}_eta"], gs.mass_planet_kg or 0.0))
    Gf = np.zeros((nf, nf))
    for i, j, m in pairs:
        Gf[i, j] -= 2.0 * m * carrier_speed_rad_s
        Gf[j, i] += 2.0 * m * carrier_speed_rad_s
        mf[i] = mf[j] = m
    T = model.T
    return T.T @ Gf @ T, -carrier_speed_rad_s ** 2 * (T.T @ (mf[:, None] * T))


def rotating_frame_frequencies_hz(model: TranslationalModel, carrier_speed_rad_s: float) -> np.ndarray:
    """Undamped natural frequencies with the carrier-frame terms included (sorted, Hz)."""
    Gg, Kc = rotating_frame_matrices(model, carrier_speed_rad_s)
    Phi = model.basis
    K = Phi.T @ (model.K_mean + Kc) @ Phi
    G = Phi.T @ Gg @ Phi
    n = K.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -G]])
    ev = np.linalg.eigvals(A)
    return np.sort(np.abs(ev[ev.imag > 0].imag)) / (2.0 * math.pi)


# ------------------------------------------------------------------------------ result columns
def translational_columns(model: TranslationalModel, group_max_kv: np.ndarray, kv_mean: np.ndarray,
                          support_max_n: np.ndarray, bearing_max_n: np.ndarray, orbit_max_m: float,
                          axial_max_m: np.ndarray, axial_min_m: np.ndarray) -> dict[str, float]:
    """The translational result columns of one variant (docs/model.md (8.14), (8.18)-(8.22)) from the
    record window's running reductions, which every integrator computes the same way.

    group_max_kv: per :attr:`TranslationalModel.planet_groups` entry, the maximum over the record window
    of the group's summed Kv; kv_mean: (m,) time-mean Kv per half-mesh; support_max_n: per support the
    maximum of |F_s|; bearing_max_n: per :attr:`~TranslationalModel.bearing_pairs` the maximum of the
    resultant; orbit_max_m: the largest distance of the sun centre from its bearing axis (NaN if the
    sun cannot move); axial_max_m, axial_min_m: extremes of every axial coordinate.
    """
    out: dict[str, float] = {}
    if model.planet_groups:
        for kind, value in static_load_sharing(model).items():
            out[f"k_gamma_{kind}"] = float(value)
        for kind in model.kinds:
            sel = [g for g, (kd, _) in enumerate(model.planet_groups) if kd == kind]
            means = np.array([kv_mean[list(model.planet_groups[g][1])].sum() for g in sel])
            out[f"k_gamma_dyn_{kind}"] = float(len(sel) * np.max(group_max_kv[sel]) / means.sum())
    names = model.support_table[0]
    for nm, val in zip(names, support_max_n):
        out[f"support_force_max_n_{nm}"] = float(val)
    for (body, _, _), val in zip(model.bearing_pairs, bearing_max_n):
        out[f"bearing_force_max_n_{body}"] = float(val)
    if model.orbit_coords:
        out["sun_orbit_um"] = float(orbit_max_m / UM)
    for k, i in enumerate(model.axial_coords):
        out[f"axial_pp_um_{model.coord_names[i][: -len('_z')]}"] = float((axial_max_m[k] - axial_min_m[k]) / UM)
    return out


def translational_column_names(model: TranslationalModel) -> tuple[str, ...]:
    """The names :func:`translational_columns` gives for this model (NaN-filled where a run failed)."""
    n_g = len(model.planet_groups)
    return tuple(translational_columns(model, np.ones(n_g), np.ones(model.n_meshes),
                                       np.zeros(len(model.support_table[0])), np.zeros(len(model.bearing_pairs)),
                                       0.0, np.zeros(len(model.axial_coords)), np.zeros(len(model.axial_coords))))


def record_reductions(model: TranslationalModel, q: np.ndarray, qd: np.ndarray, kv: np.ndarray) -> dict:
    """The running reductions of :func:`translational_columns` over record samples q, qd (samples, n)
    and Kv (samples, m), SI units (the numpy statement of what the kernel accumulates)."""
    _, A, k, c, s0 = model.support_table
    F = (q @ A.T + s0) * k + (qd @ A.T) * c                    # (samples, supports), N
    group = np.array([kv[:, list(g)].sum(axis=1).max() for _, g in model.planet_groups])
    bear = np.array([np.sqrt(F[:, i] ** 2 + F[:, j] ** 2).max() for _, i, j in model.bearing_pairs])
    orbit = (float(np.sqrt(q[:, model.orbit_coords[0]] ** 2 + q[:, model.orbit_coords[1]] ** 2).max())
             if model.orbit_coords else math.nan)
    ax = list(model.axial_coords)
    return dict(group_max_kv=group, kv_mean=kv.mean(axis=0),
                support_max_n=np.abs(F).max(axis=0) if F.size else np.zeros(0), bearing_max_n=bear,
                orbit_max_m=orbit, axial_max_m=q[:, ax].max(axis=0), axial_min_m=q[:, ax].min(axis=0))
