"""Preparation of a batch for the ensemble kernel, proportional to what actually differs between variants.

Most study factors (speed, backlash, torque, TE) leave the mass matrix, G, the twist matrices, the mean
mesh stiffness and damping, and hence the modes, untouched; a speed x backlash grid of 1024 variants
has one structure. Everything derived from a part of the parameters is therefore computed once per
distinct value of a key over exactly the inputs it reads, and shared by the variants that repeat it:

===============================  ==========================================================================
what                             key (the inputs it is a function of)
===============================  ==========================================================================
geometry (docs/model.md section 1)            the gear-set fields of :data:`GEOMETRY_FIELDS`
modal data (docs/model.md section 5)          M, rigid mode, K_t, C_t, G, k_mean, c_mesh (:func:`structure_key`)
default run settings             the run settings, T_m, the highest natural frequency, the slowest decay
static state (docs/model.md section 3)        the structure, F_ext and the half backlash
kernel parameters of a topology  the structure, omega_0, mesh delays, waveforms, damping rule
===============================  ==========================================================================

The keys are the bytes of the inputs themselves, so a shared value is the value each variant would
compute on its own, bit for bit (the same functions on the same numbers). What is per variant (the
dimensionless step, backlash, bounds, TE terms) is computed with numpy over the stacked arrays of the
batch, with the operations of :func:`herringbone.integrate.ensemble.pack_variant` in the same order, so
the parameter rows are identical to the per-variant ones (elementwise IEEE arithmetic does not depend
on vectorisation).
"""

from __future__ import annotations

import dataclasses
import math
import operator
from collections.abc import Sequence

import numpy as np

from herringbone.integrate.jumps import has_jumps
from herringbone.integrate.packing import DIVERGENCE_FACTOR, structural_rows
from herringbone.model.assembly import UM, Model, assemble, mesh_frequency_rad_s, static_solution
from herringbone.model.geometry import check_gearset
from herringbone.model.modes import spectrum
from herringbone.parameters.gearset import GearSet
from herringbone.parameters.run_settings import resolve_run

# The GearSet fields that herringbone.model.geometry reads (tests/test_ensemble.py checks the list by
# recording which attributes check_gearset touches).
GEOMETRY_FIELDS = ("topology", "halves", "n_planets", "planet_angles_deg", "z_sun", "z_planet", "z_ring",
                   "z_pinion", "z_gear", "module_mm", "pressure_angle_deg", "helix_angle_deg", "face_width_mm",
                   "addendum_coef", "stagger")


def geometry_key(gs: GearSet) -> tuple:
    return tuple(getattr(gs, f) for f in GEOMETRY_FIELDS)



def twist_pairs(model: Model) -> tuple[tuple[int, int], ...]:
    """The coordinate pairs (i < j) joined by a twist spring or damper: the off-diagonal pattern of K_t, C_t."""
    n = model.n_coords
    pat = (model.K_t != 0.0) | (model.C_t != 0.0)
    return tuple((i, j) for i in range(n) for j in range(i + 1, n) if pat[i, j])


def is_translational(model) -> bool:
    return getattr(model, "model_kind", "rotational") == "translational"


def _nonzeros(mat: np.ndarray) -> tuple[tuple[int, ...], ...]:
    return tuple(tuple(int(c) for c in np.flatnonzero(r != 0.0)) for r in mat)


def translational_pattern(model) -> tuple:
    """The compile-time structure of a translational model (docs/model.md section 8), in the order of
    the KernelShape fields: coast rows, K_t/C_t entries (i <= j), support rows, bearing pairs, planet
    groups, sun-orbit and axial coordinates, number of rigid-body modes."""
    n = model.n_coords
    pat = (model.K_t != 0.0) | (model.C_t != 0.0)
    k_entries = tuple((i, j) for i in range(n) for j in range(i, n) if pat[i, j])
    return (_nonzeros(model.G_coast), k_entries, _nonzeros(model.support_table[1]),
            tuple((i, j) for _, i, j in model.bearing_pairs), tuple(g for _, g in model.planet_groups),
            tuple(model.orbit_coords), tuple(model.axial_coords), int(model.n_rigid))


def shape_key(model: Model) -> tuple:
    """What the variants of one compiled kernel (ensemble or shooting) must share: the coordinate count,
    the sparsity of G, the twist pairs (the translational model: its whole pattern), the mesh kinds and
    whether steps split at spur stiffness jumps (docs/model.md (5.21)). The one statement of the
    kernel-shape key."""
    pairs = ("translational",) + translational_pattern(model) if is_translational(model) else twist_pairs(model)
    return (model.n_coords, tuple(tuple(np.flatnonzero(r != 0.0)) for r in model.G), pairs,
            tuple(model.kind_index), len(model.kinds), has_jumps(model) and not is_translational(model))

class GeometryCache:
    """check_gearset once per distinct geometry (docs/model.md section 1); an unphysical set raises every time."""

    def __init__(self) -> None:
        self._geo: dict = {}

    def __call__(self, gs: GearSet):
        key = geometry_key(gs)
        geo = self._geo.get(key)
        if geo is None:
            geo = self._geo[key] = check_gearset(gs)
        return geo


# The operating-point fields that enter the assembled model in one place each (herringbone.model.assembly):
# speed only through omega_m, backlash only through b and the length scale b_hat (docs/model.md section 3, P12).
OPERATING_POINT_FIELDS = ("speed_rpm", "backlash_um")
_STRUCTURE_FIELDS = tuple(f.name for f in dataclasses.fields(GearSet) if f.name not in OPERATING_POINT_FIELDS)
_STRUCTURE_OF = operator.attrgetter(*_STRUCTURE_FIELDS)       # the tuple of those fields' values


class ModelCache:
    """Assembled models of a batch, one assembly per gear set up to its speed and backlash.

    Variants that differ only in :data:`OPERATING_POINT_FIELDS` share M, G, K_t, C_t, F_ext and the mesh
    data; their model is the assembled one with omega_m, b and b_hat set as
    :func:`herringbone.model.assembly.assemble` sets them (tests/test_ensemble.py compares every field
    with a fresh assembly, bit for bit)."""

    def __init__(self, geometry: GeometryCache | None = None) -> None:
        self.geometry = geometry or GeometryCache()
        self._base: dict = {}

    def __call__(self, gs: GearSet) -> Model:
        key = _STRUCTURE_OF(gs)
        base = self._base.get(key)
        if base is None:
            model = assemble(gs, self.geometry(gs))
            self._base[key] = model
            return model
        b = gs.backlash_um * UM
        # dataclasses.replace re-runs __init__ over every field; the copy below sets the same values
        # (Model has no __post_init__) and leaves out the base's cached properties.
        names = _MODEL_FIELDS.get(type(base))
        if names is None:
            names = _MODEL_FIELDS[type(base)] = tuple(f.name for f in dataclasses.fields(base))
        d = base.__dict__
        values = {k: d[k] for k in names}
        values.update(gearset=gs, omega_m=mesh_frequency_rad_s(gs), backlash_m=b,
                      length_scale_m=b if b > 0.0 else UM)
        model = object.__new__(type(base))
        model.__dict__.update(values)
        return model


_MODEL_FIELDS: dict = {}          # the dataclass field names of each model class


def assemble_all(items: Sequence[GearSet | Model], models: ModelCache | None = None) -> list[Model]:
    """Models of a batch: GearSets assembled once per gear set up to speed and backlash (:class:`ModelCache`)."""
    models = models or ModelCache()
    return [it if isinstance(it, Model) or is_translational(it) else models(it) for it in items]


def structure_key(model: Model) -> tuple:
    """The inputs of the modal analysis and of the basis: M, the rigid mode, K_t, C_t, G, k_mean, c_mesh."""
    if is_translational(model):
        # with what else the kernel rows and the static state read: coast rows, offsets, supports
        _, A, k, c, s0 = model.support_table
        return (model.M.tobytes(), model.rigid_modes.tobytes(), model.K_t.tobytes(), model.C_t.tobytes(),
                model.G.shape, model.G.tobytes(), model.k_mean.tobytes(), model.c_mesh.tobytes(),
                model.G_coast.tobytes(), model.delta0.tobytes(), A.shape, A.tobytes(), k.tobytes(), c.tobytes(),
                s0.tobytes(), model.rigid_modes.shape)
    return (model.mass.tobytes(), model.rigid_mode.tobytes(), model.K_t.tobytes(), model.C_t.tobytes(),
            model.G.shape, model.G.tobytes(), model.k_mean.tobytes(), model.c_mesh.tobytes())


def _decay_and_fmax(model: Model) -> tuple[float, float]:
    """(highest natural frequency in Hz, slowest modal decay in 1/s) as resolve_for takes them from
    modal_analysis and slowest_decay_rate, without the mode labels."""
    freqs, zetas, _ = spectrum(model)
    f = [float(x) for x in freqs]
    z = [float(x) for x in zetas]
    return max(f), min(zj * 2.0 * math.pi * fj for zj, fj in zip(z, f))


class Preparation:
    """Per-batch caches of everything a variant's kernel row is derived from (see the module text)."""

    def __init__(self, models: Sequence[Model]) -> None:
        self.models = list(models)
        self.skeys = [structure_key(m) for m in self.models]
        self._spectral: dict = {}
        self._resolved: dict = {}
        self._static: dict = {}
        self._projector: dict = {}
        self._group: dict = {}
        self._templates: dict = {}
        self._zero: dict = {}

    # ------------------------------------------------------------------ run settings
    def resolve(self, settings_list) -> list:
        """resolve_for of every variant, one modal analysis per distinct structure."""
        runs = []
        for mdl, sk, st in zip(self.models, self.skeys, settings_list):
            spec = self._spectral.get(sk)
            if spec is None:
                spec = self._spectral[sk] = _decay_and_fmax(mdl)
            f_max, decay = spec
            jumps = has_jumps(mdl)
            key = (st, mdl.T_m, f_max, decay, jumps)
            run = self._resolved.get(key)
            if run is None:
                run = self._resolved[key] = resolve_run(st, mdl.T_m, f_max, decay, jumps)
            runs.append(run)
        return runs

    # ------------------------------------------------------------------ kernel grouping
    def group_key(self, v: int, harmonics: int, subharmonics: int) -> tuple:
        """The kernel-shape key of run_batch (sparsity of G, twist pairs, kinds, L, Q) of variant v."""
        mdl = self.models[v]
        # The waveform (spur jumps or not) is not part of the structure key: it is keyed here. A rotational
        # shape key reads only the zero patterns of G, K_t and C_t: a design that varies the inertias or
        # the helix angle has one pattern over many structures.
        if is_translational(mdl):
            k = (self.skeys[v], mdl.kind_index.tobytes(), len(mdl.kinds), has_jumps(mdl))
        else:
            k = ("rotational", mdl.G.shape, (mdl.G != 0.0).tobytes(),
                 ((mdl.K_t != 0.0) | (mdl.C_t != 0.0)).tobytes(), mdl.kind_index.tobytes(), len(mdl.kinds),
                 has_jumps(mdl))
        base = self._group.get(k)
        if base is None:
            base = self._group[k] = shape_key(mdl)
        return base + (harmonics, subharmonics)

    # ------------------------------------------------------------------ static state and projector
    def static(self, v: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(static q, G q, P q) of variant v (docs/model.md section 3), once per structure, F_ext and backlash."""
        mdl = self.models[v]
        key = (self.skeys[v], mdl.f_ext.tobytes(), mdl.backlash_m)
        out = self._static.get(key)
        if out is None:
            q = static_solution(mdl)
            d = mdl.G @ q + mdl.delta0 if is_translational(mdl) else mdl.G @ q
            out = self._static[key] = (q, d, self.projector(v) @ q)
        return out

    def projector(self, v: int) -> np.ndarray:
        key = (self.skeys[v][0], self.skeys[v][1])
        P = self._projector.get(key)
        if P is None:
            P = self._projector[key] = self.models[v].projector
        return P

    def initial(self, v: int, how: str, previous) -> tuple[np.ndarray, np.ndarray]:
        """(q0, qd0) as ensemble._initial: projected, without rigid-mode content."""
        if previous is not None:
            P = self.projector(v)
            q, qd = (np.asarray(a, dtype=float) for a in previous)
            return P @ q, P @ qd
        if how == "static":
            q0 = self.static(v)[2]
            z = self._zeros(v)
            return q0, z
        if how == "zero":
            z = self._zeros(v)
            return z, z
        raise ValueError("initial_state 'previous' needs initial_states= from a neighbouring run")

    def _zeros(self, v: int) -> np.ndarray:
        key = (self.skeys[v][0], self.skeys[v][1])
        z = self._zero.get(key)
        if z is None:
            z = self._zero[key] = self.projector(v) @ np.zeros(self.models[v].n_coords)
        return z

    # ------------------------------------------------------------------ kernel parameter rows
    def _template_key(self, v: int) -> tuple:
        """What the structural part of variant v's parameter row reads (for one kernel shape)."""
        mdl = self.models[v]
        return (self.skeys[v], mdl.omega_ref, mdl.delays.tobytes(), mdl.damping_always, mdl.kind_index.tobytes(),
                tuple((wf.code, wf.ea, wf.eb, wf.ratio, wf.phase) for wf in mdl.waveforms))

    def _templates_of(self, idx: Sequence[int], shape, lay) -> np.ndarray:
        """The structural parameter rows of variants ``idx`` (structural_row), one per distinct template
        key, the missing ones computed together (:func:`structural_rows`)."""
        templates = self._templates.get(shape)
        if templates is None:
            templates = self._templates[shape] = {}
        keys = [self._template_key(v) for v in idx]
        missing: dict = {}
        for v, k in zip(idx, keys):
            if k not in templates and k not in missing:
                missing[k] = v
        if missing:
            rows = structural_rows([self.models[v] for v in missing.values()], shape, lay)
            templates.update(zip(missing, rows))
        return np.array([templates[k] for k in keys]).reshape(len(idx), lay["_size"][0])

    def pack(self, idx: Sequence[int], runs, shape, prev) -> tuple[np.ndarray, np.ndarray]:
        """(parameter rows, initial scaled states) of variants ``idx``: equal, bit for bit, to
        ``pack_variant`` row by row, with the per-variant columns computed over the whole chunk."""
        from herringbone.integrate.kernels.rk4 import param_layout

        lay = param_layout(shape)
        Vc = len(idx)
        models = [self.models[v] for v in idx]
        pr = self._templates_of(idx, shape, lay)
        n, m = shape.n, shape.m
        L = np.array([mdl.length_scale_m for mdl in models])
        w = np.array([mdl.omega_ref for mdl in models])
        b = np.array([mdl.backlash_m for mdl in models])
        te = np.array([mdl.te_amplitude_m for mdl in models])
        om = np.array([mdl.omega_m for mdl in models])
        T_m = np.array([mdl.T_m for mdl in models])
        steps = np.array([runs[v].steps_per_period for v in idx], dtype=float)
        F0 = np.array([mdl.F0 for mdl in models])
        fext = np.array([mdl.f_ext for mdl in models]).reshape(Vc, n)
        d_static = np.array([self.static(v)[1] for v in idx]).reshape(Vc, m)
        def put(name, val):
            o, ln = lay[name]
            pr[:, o:o + ln] = val.reshape(Vc, ln)

        Lww = L * w * w
        put("fext", fext / Lww[:, None])
        put("b", b / L)
        put("te_a", te / L)
        put("te_r", te * om / (L * w))
        put("te_phi", np.array([mdl.te_phase_rad for mdl in models]))
        put("h", T_m / steps * w)
        put("f0", F0 / Lww)
        bound = DIVERGENCE_FACTOR * (np.abs(d_static).max(axis=1) + b) / L
        put("bound_x", 10.0 * bound)
        put("bound_d", bound)
        put("dstat", d_static / L[:, None])
        if shape.translational:
            put("d0", np.array([mdl.delta0 for mdl in models]).reshape(Vc, m) / L[:, None])
            ns = len(shape.sup_cols)
            put("sup_s0", np.array([mdl.support_table[4] for mdl in models]).reshape(Vc, ns) / L[:, None])
        q0 = np.empty((Vc, n))
        qd0 = np.empty((Vc, n))
        for c, v in enumerate(idx):
            q0[c], qd0[c] = self.initial(v, runs[v].initial_state, prev[v])
        init = np.concatenate([q0 / L[:, None], qd0 / (L * w)[:, None]], axis=1)
        return np.ascontiguousarray(pr), np.ascontiguousarray(init)
