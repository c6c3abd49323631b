"""Modal analysis of the mean-stiffness linear system and Campbell data (docs/model.md sections 3 and 5).

The rigid-body rotation is removed by working in the reduced basis Phi (Phi^T M Phi = I), so every
mode returned is vibratory: 2N + 2 of them for a double-helical planetary set. Each mode is labelled
``rotational`` (all planets alike, sun and carrier move) or ``planet`` (sun and carrier at rest,
multiplicity N - 1), and ``in_phase`` (halves together) or ``twist`` (halves opposite).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig, eigh, lapack

from herringbone.model.assembly import Model
from herringbone.model.geometry import mesh_frequency_per_rpm_hz

MULTIPLICITY_REL_TOL = 1e-6


@dataclass(frozen=True)
class Mode:
    frequency_hz: float
    damping_ratio: float          # from the complex eigenvalue of the damped mean system
    kind: str                     # rotational | planet
    family: str                   # in_phase | twist
    multiplicity: int
    shape: np.ndarray             # q-shape (physical coordinates), M-normalised
    group: int                    # index of its group of equal frequencies

    def to_dict(self) -> dict:
        return {"frequency_hz": self.frequency_hz, "kind": self.kind, "family": self.family,
                "multiplicity": self.multiplicity, "damping_ratio": self.damping_ratio}


def _coord_groups(model: Model) -> dict[str, list[int]]:
    names = model.coord_names
    groups: dict[str, list[int]] = {"central": [], "halves_L": [], "halves_R": []}
    for i, nm in enumerate(names):
        if nm == "carrier" or nm.startswith("sun_"):
            groups["central"].append(i)
        if nm.endswith("_L"):
            groups["halves_L"].append(i)
        elif nm.endswith("_R"):
            groups["halves_R"].append(i)
    return groups


def _label(model: Model, shape: np.ndarray) -> tuple[str, str]:
    gs = model.gearset
    w = np.sqrt(model.mass) * shape           # mass-weighted: each entry's share of kinetic energy
    total = float(w @ w)
    groups = _coord_groups(model)
    if gs.is_planetary:
        central = float(np.sum(w[groups["central"]] ** 2))
        kind = "planet" if central <= 1e-8 * total else "rotational"
    else:
        kind = "rotational"
    if gs.halves == 2:
        L, R = np.array(groups["halves_L"]), np.array(groups["halves_R"])
        sym = float(np.sum((w[L] + w[R]) ** 2))
        anti = float(np.sum((w[L] - w[R]) ** 2))
        family = "twist" if anti > sym else "in_phase"
    else:
        family = "in_phase"
    return kind, family


# LAPACK work sizes per matrix order, as scipy.linalg asks for them before each call.
_WORK: dict = {}


def _work_sizes(name: str, n: int) -> tuple[int, ...]:
    key = (name, n)
    sizes = _WORK.get(key)
    if sizes is None:
        if name == "syevr":
            *ws, info = lapack.dsyevr_lwork(n, lower=1)
        else:
            *ws, info = lapack.dgeev_lwork(n, compute_vl=0, compute_vr=0)
        if info != 0:
            raise ValueError(f"LAPACK {name} work size query failed ({info})")
        sizes = _WORK[key] = tuple(int(w.real) for w in ws)
    return sizes


def _eigh(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """scipy.linalg.eigh(a, check_finite=False) of a real symmetric matrix: the same LAPACK routine
    (dsyevr, lower triangle) with the same work sizes, without the wrapper's per-call checks, which
    cost several times the decomposition at this size (tests/test_modes.py compares the bits)."""
    lw, liw = _work_sizes("syevr", a.shape[0])
    w, v, _, _, info = lapack.dsyevr(a, compute_v=1, lower=1, lwork=lw, liwork=liw, overwrite_a=0)
    if info != 0:
        return eigh(a, check_finite=False)           # its error message
    return w, v


def _eigvals(a: np.ndarray) -> np.ndarray:
    """scipy.linalg.eig(a, right=False, check_finite=False) of a real matrix (dgeev, no vectors)."""
    (lw,) = _work_sizes("geev", a.shape[0])
    wr, wi, _, _, info = lapack.dgeev(a, compute_vl=0, compute_vr=0, lwork=lw, overwrite_a=0)
    if info != 0:
        return eig(a, right=False, check_finite=False)
    return wr + 1j * wi


def spectrum(model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(natural frequencies in Hz, damping ratios, undamped reduced mode shapes Y), sorted by frequency:
    the numbers of :func:`modal_analysis` without its labels (what the run settings need, docs/model.md section 5)."""
    K_red, C_red = model.reduced_matrices()
    # The matrices are built from checked finite parameters: LAPACK's own result is the same without
    # scipy's finite scan.
    lam, Y = _eigh(K_red)
    lam = np.maximum(lam, 0.0)
    omega = np.sqrt(lam)
    # Damping ratios from the damped state matrix, matched to the undamped modes by frequency.
    n = K_red.shape[0]
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -K_red
    A[n:, n:] = -C_red
    ev = _eigvals(A)
    ev = ev[np.imag(ev) > 0]
    if not ev.size:
        return omega / (2.0 * math.pi), np.zeros(n), Y
    # for each undamped mode the damped eigenvalue of nearest modulus (the first of equals)
    k = np.argmin(np.abs(np.abs(ev)[None, :] - omega[:, None]), axis=1)
    # scalar abs (hypot), as each ratio was always taken: numpy's array abs of complex may use other code
    zetas = np.array([float(-ev[j].real / abs(ev[j])) for j in k.tolist()])
    return omega / (2.0 * math.pi), zetas, Y


def modal_analysis(model: Model) -> list[Mode]:
    """Natural frequencies (Hz), damping ratios, labels and multiplicities, sorted by frequency."""
    if getattr(model, "model_kind", "rotational") == "translational":
        return _modal_analysis_translational(model)
    freqs, zetas, Y = spectrum(model)
    n = freqs.shape[0]
    shapes = model.basis @ Y                  # q = Phi y; M-normalised because Phi^T M Phi = I
    groups = np.zeros(n, dtype=int)
    g = 0
    for j in range(1, n):
        if abs(freqs[j] - freqs[j - 1]) > MULTIPLICITY_REL_TOL * max(freqs[j], 1.0):
            g += 1
        groups[j] = g
    mult = np.bincount(groups)
    modes = []
    for j in range(n):
        kind, family = _label(model, shapes[:, j])
        modes.append(Mode(frequency_hz=float(freqs[j]), damping_ratio=zetas[j], kind=kind, family=family,
                          multiplicity=int(mult[groups[j]]), shape=shapes[:, j], group=int(groups[j])))
    # Within a degenerate group the eigenvectors are an arbitrary basis; label the group by its members.
    for gi in range(g + 1):
        members = [m for m in modes if m.group == gi]
        kinds = {m.kind for m in members}
        fams = {m.family for m in members}
        if len(kinds) > 1 or len(fams) > 1:
            kind = "planet" if "planet" in kinds else members[0].kind
            fam = members[0].family
            modes = [Mode(m.frequency_hz, m.damping_ratio, kind, fam, m.multiplicity, m.shape, m.group)
                     if m.group == gi else m for m in modes]
    return modes


# ------------------------------------------------------------------ translational model (docs/model.md (8.15))
_CENTRAL_LATERAL = ("sun_x", "sun_y", "carrier_x", "carrier_y", "ring_x", "ring_y",
                    "pinion_x", "pinion_y", "gear_x", "gear_y")
_CENTRAL_TURN = ("sun_L", "sun_R", "sun_z", "carrier", "ring_u", "ring_z",
                 "pinion_L", "pinion_R", "pinion_z", "gear_L", "gear_R", "gear_z")
LABEL_REL_TOL = 1e-8


def _reflection(model) -> np.ndarray:
    """S: the mirror that swaps the helix halves (u^L <-> u^R) and reverses every axial z.

    With identical, opposite-handed halves it commutes with M^-1 K; in-phase modes are even under it
    (halves together, no axial motion), twist/axial modes odd.
    """
    names = model.coord_names
    idx = {nm: i for i, nm in enumerate(names)}
    n = len(names)
    S = np.zeros((n, n))
    for i, nm in enumerate(names):
        if nm.endswith("_L") and nm[:-2] + "_R" in idx:
            S[i, idx[nm[:-2] + "_R"]] = 1.0
        elif nm.endswith("_R") and nm[:-2] + "_L" in idx:
            S[i, idx[nm[:-2] + "_L"]] = 1.0
        elif nm.endswith("_z"):
            S[i, i] = -1.0
        else:
            S[i, i] = 1.0
    return S


def _modal_analysis_translational(model) -> list[Mode]:
    """Modes of the translational model, labelled by LP99's structure (docs/model.md (8.15)).

    kind: ``translational`` where the central members (sun, carrier, ring) translate, ``rotational``
    where they only turn (or move axially), ``planet`` where they are at rest; family from the half
    mirror S. A degenerate group is labelled as a whole (its eigenvectors are an arbitrary basis).
    """
    K_red, C_red = model.reduced_matrices()
    lam, Y = eigh(K_red)
    omega = np.sqrt(np.maximum(lam, 0.0))
    shapes = model.basis @ Y
    n = K_red.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K_red, -C_red]])
    ev = eig(A, right=False)
    ev = ev[np.imag(ev) > 0]
    zetas = np.array([float(-ev[k].real / abs(ev[k])) if ev.size else 0.0
                      for k in (np.argmin(np.abs(np.abs(ev) - w)) if ev.size else 0 for w in omega)])
    freqs = omega / (2.0 * math.pi)
    groups = np.zeros(n, dtype=int)
    for j in range(1, n):
        new = abs(freqs[j] - freqs[j - 1]) > MULTIPLICITY_REL_TOL * max(freqs[j], 1.0)
        groups[j] = groups[j - 1] + int(new)
    mult = np.bincount(groups)
    names = model.coord_names
    lat = [i for i, nm in enumerate(names) if nm in _CENTRAL_LATERAL]
    turn = [i for i, nm in enumerate(names) if nm in _CENTRAL_TURN]
    w = np.sqrt(model.mass)[:, None] * shapes
    MS = model.M @ _reflection(model)
    two = model.gearset.halves == 2
    labels = {}
    for gi in range(int(groups.max()) + 1 if n else 0):
        cols = np.flatnonzero(groups == gi)
        total = float(np.sum(w[:, cols] ** 2))
        e_lat = float(np.sum(w[lat][:, cols] ** 2))
        e_turn = float(np.sum(w[turn][:, cols] ** 2))
        if max(e_lat, e_turn) <= LABEL_REL_TOL * total:
            kind = "planet"
        else:
            kind = "translational" if e_lat >= e_turn else "rotational"
        parity = float(np.trace(shapes[:, cols].T @ MS @ shapes[:, cols]))
        labels[gi] = (kind, "twist" if two and parity < 0.0 else "in_phase")
    return [Mode(frequency_hz=float(freqs[j]), damping_ratio=float(zetas[j]), kind=labels[groups[j]][0],
                 family=labels[groups[j]][1], multiplicity=int(mult[groups[j]]), shape=shapes[:, j],
                 group=int(groups[j])) for j in range(n)]


def mode_groups(modes: list[Mode]) -> list[list[Mode]]:
    out: dict[int, list[Mode]] = {}
    for m in modes:
        out.setdefault(m.group, []).append(m)
    return [out[k] for k in sorted(out)]


def slowest_decay_rate(modes: list[Mode]) -> float:
    """min_j zeta_j omega_j (1/s): the slowest modal decay of the mean-stiffness system."""
    return min(m.damping_ratio * 2.0 * math.pi * m.frequency_hz for m in modes)


def harmonic_excites(model: Model, group: list[Mode], order: int, rel_tol: float = 1e-9) -> bool:
    """Whether mesh harmonic ``order`` can excite a mode group, from the mesh phases alone.

    Harmonic l of mesh m carries the phase exp(-2 pi i l gamma_m). For each mesh kind the generalised
    force on the group's eigenspace is sum_m (G psi)_m exp(-2 pi i l gamma_m); the harmonic excites the
    group iff that vector is nonzero for some kind. For equally spaced planets this reproduces docs/model.md
    section 5: rotational modes iff l z_s / N is an integer, planet modes iff not, in-phase iff cos(pi l s) != 0,
    twist iff sin(pi l s) != 0.
    """
    phases = np.exp(-2j * np.pi * order * model.delays)
    psi = np.array([m.shape for m in group]).T          # (n, r)
    proj_rows = model.G @ psi                           # (m, r)
    scale = np.abs(proj_rows).max() or 1.0
    for k in range(len(model.kinds)):
        sel = model.kind_index == k
        f = phases[sel] @ proj_rows[sel]
        if np.abs(f).max() > rel_tol * scale * sel.sum():
            return True
    return False


@dataclass(frozen=True)
class CampbellEntry:
    frequency_hz: float
    kind: str
    family: str
    multiplicity: int
    harmonic: int
    speed_rpm: float
    excited: bool

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def campbell(model: Model, modes: list[Mode] | None = None, harmonics: int = 4) -> list[CampbellEntry]:
    """Resonance speed of every mode group and mesh harmonic l: l f_m(n) = f (docs/model.md (5.14))."""
    modes = modes if modes is not None else modal_analysis(model)
    per_rpm = mesh_frequency_per_rpm_hz(model.gearset)
    out = []
    for group in mode_groups(modes):
        m0 = group[0]
        for l in range(1, harmonics + 1):
            out.append(CampbellEntry(frequency_hz=m0.frequency_hz, kind=m0.kind, family=m0.family,
                                     multiplicity=m0.multiplicity, harmonic=l,
                                     speed_rpm=m0.frequency_hz / (l * per_rpm),
                                     excited=harmonic_excites(model, group, l)))
    return out
