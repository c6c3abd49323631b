"""Time-varying mesh stiffness: trapezoid waveform from contact-line length, and the sinusoid (docs/model.md section 2).

Everything is written in base pitches: u = x / p_bt is the position of a tooth pair along the line of
action, and one mesh period is u in [0, 1). With ea = eps_alpha and eb = eps_beta the contact-line
length of one tooth pair (docs/model.md (2.1)) is

    l(u) = p_bt / sin(beta_b) * max(0, min(u, eb, ea, ea + eb - u))     (beta_b > 0)
    l(u) = B  for 0 <= u < ea, else 0                                   (spur)

and its mean over a pitch is L_m = ea B / cos(beta_b), so that the stiffness k = xi L with
xi = k_m / L_m (P16) becomes, per unit mean stiffness,

    k(u) / k_m = sum_n max(0, min(u+n, eb, ea, ea+eb-u-n)) / (ea eb)     (helical)
    k(u) / k_m = #{n : 0 <= u+n < ea} / ea                               (spur)

which needs only (ea, eb): the same shape function serves numpy here and the Taichi kernels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from herringbone.parameters.gearset import GearSet

SPUR_EPS_BETA = 1e-12  # below this overlap ratio the helical formula is replaced by its spur limit


def pair_shape(u: np.ndarray, ea: float, eb: float) -> np.ndarray:
    """Contact-line length of one tooth pair at position u (base pitches), over p_bt / sin(beta_b).

    For helical teeth this is min(u, eb, ea, ea+eb-u) clipped at 0: a trapezoid (case 1 and 3) or a
    triangle (case 2, eb = ea). In the spur limit (eb -> 0) it returns the indicator [0 <= u < ea]
    (the limit of min(...) / eb), which :func:`stiffness_ratio` then divides by ea alone.
    """
    u = np.asarray(u, dtype=float)
    if eb <= SPUR_EPS_BETA:
        return np.where((u >= 0.0) & (u < ea), 1.0, 0.0)
    return np.maximum(0.0, np.minimum(np.minimum(u, eb), np.minimum(ea, ea + eb - u)))


def n_pair_terms(ea: float, eb: float) -> int:
    """How many tooth pairs can touch at once: terms of the sum L(u) = sum_n l(u + n)."""
    return int(math.ceil(ea + eb)) + 1


def stiffness_ratio(u: np.ndarray, ea: float, eb: float) -> np.ndarray:
    """Trapezoid-waveform k(u) / k_m at positions u (any real; periodic with period 1)."""
    u = np.asarray(u, dtype=float)
    w = u - np.floor(u)
    total = np.zeros_like(w)
    spur = eb <= SPUR_EPS_BETA
    for n in range(n_pair_terms(ea, eb)):
        total = total + pair_shape(w + n, ea, eb)
    return total / ea if spur else total / (ea * eb)


def single_pair_ratio(u: np.ndarray, ea: float, eb: float) -> np.ndarray:
    """One tooth pair's share k_1(u) / k_m, u in [0, ea + eb] from first to last contact (Fig. 5)."""
    spur = eb <= SPUR_EPS_BETA
    s = pair_shape(u, ea, eb)
    return s / ea if spur else s / (ea * eb)


def pairs_in_contact(u: np.ndarray, ea: float, eb: float) -> np.ndarray:
    """Number of tooth pairs with a contact line of non-zero length at u."""
    u = np.asarray(u, dtype=float)
    w = u - np.floor(u)
    count = np.zeros(w.shape, dtype=int)
    for n in range(n_pair_terms(ea, eb)):
        v = w + n
        if eb <= SPUR_EPS_BETA:
            count += ((v >= 0.0) & (v < ea)).astype(int)
        else:
            count += ((v > 0.0) & (v < ea + eb)).astype(int)
    return count


def breakpoints(ea: float, eb: float) -> np.ndarray:
    """Positions in [0, 1) where the piecewise-linear k(u) changes slope (or jumps, for spur)."""
    edges = [0.0, ea] if eb <= SPUR_EPS_BETA else [0.0, eb, ea, ea + eb]
    # one pair's corner at u + n = e lies at u = e mod 1 within the period
    pts = sorted({e % 1.0 for e in edges} | {0.0})
    return np.array(pts)


def harmonic_coefficients(ea: float, eb: float, orders: np.ndarray) -> np.ndarray:
    """Complex Fourier coefficients c_l of k(u)/k_m = sum_l c_l exp(2 pi i l u), exactly.

    One pair's contact length is the convolution of two boxes of widths ea and eb (a box of width ea
    for spur), so its Fourier transform is a product of box transforms and the periodised sum has
    c_l = transform at 2 pi l, over the mean.
    """
    orders = np.asarray(orders, dtype=float)
    out = np.empty(orders.shape, dtype=complex)

    def box(w: float, lw: np.ndarray) -> np.ndarray:
        # integral_0^w exp(-2 pi i l u) du / w
        with np.errstate(invalid="ignore", divide="ignore"):
            val = (1.0 - np.exp(-2j * np.pi * lw * w)) / (2j * np.pi * lw * w)
        return np.where(lw == 0.0, 1.0 + 0j, val)

    out[:] = box(ea, orders)
    if eb > SPUR_EPS_BETA:
        out *= box(eb, orders)
    return out


@dataclass(frozen=True)
class Waveform:
    """The stiffness waveform of one mesh kind, per unit mean stiffness, in mesh periods.

    ``code``: 0 trapezoid, 1 sinusoid, 2 constant. For the sinusoid, k/k_m = 1 + ratio cos(2 pi u - phase)
    with ``phase`` the first-harmonic phase of the trapezoid (aligned) or pi/2 (``sine``).
    """

    ea: float
    eb: float
    code: int
    ratio: float
    phase: float

    @property
    def jumps(self) -> tuple[float, ...]:
        """Positions w in [0, 1) of the mesh period where k(w) jumps: the spur trapezoid changes its count
        of tooth pairs at w = 0 and w = ea - floor(ea) (docs/model.md (2.4)); none if that count is
        constant (integer ea) and none for helical, sinusoidal or constant stiffness."""
        frac = self.ea - math.floor(self.ea)
        if self.code != 0 or self.eb > SPUR_EPS_BETA or frac <= 0.0:
            return ()
        return (0.0, frac)

    def __call__(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if self.code == 0:
            return stiffness_ratio(u, self.ea, self.eb)
        if self.code == 1:
            return 1.0 + self.ratio * np.cos(2.0 * np.pi * u - self.phase)
        return np.ones_like(u)


@lru_cache(maxsize=4096)
def tw_extremes(ea: float, eb: float) -> tuple[float, float]:
    """Exact min and max of the trapezoid k/k_m: it is piecewise linear, so they sit at breakpoints
    (cached: a function of two numbers that the derived columns, the default sinusoid and the report
    ask for again)."""
    bp = breakpoints(ea, eb)
    eps = 1e-12
    pts = np.concatenate([bp, (bp + eps) % 1.0, (bp - eps) % 1.0])
    vals = stiffness_ratio(pts, ea, eb)
    return float(vals.min()), float(vals.max())


@lru_cache(maxsize=4096)
def tw_first_harmonic_phase(ea: float, eb: float) -> float:
    """phi_1 in radians, in [0, 2 pi): TW = k_m (1 + a_1 cos(2 pi u - phi_1) + ...) (cached)."""
    c1 = harmonic_coefficients(ea, eb, np.array([1.0]))[0]
    return float((-np.angle(c1)) % (2.0 * np.pi))


def default_sinusoid_ratio(ea: float, eb: float) -> float:
    """Half the peak-to-peak of the trapezoid waveform over its mean (docs/model.md section 2)."""
    lo, hi = tw_extremes(ea, eb)
    return 0.5 * (hi - lo)


def make_waveform(waveform: str, ea: float, eb: float, ratio: float | None, sinusoid_phase: str) -> Waveform:
    if waveform == "trapezoid":
        return Waveform(ea, eb, 0, 0.0, 0.0)
    if waveform == "constant":
        return Waveform(ea, eb, 2, 0.0, 0.0)
    r = default_sinusoid_ratio(ea, eb) if ratio is None else float(ratio)
    phase = tw_first_harmonic_phase(ea, eb) if sinusoid_phase == "aligned" else 0.5 * np.pi
    return Waveform(ea, eb, 1, r, phase)


def iso_mesh_stiffness_n_m(gs: GearSet, eps_alpha: float, beta_b: float) -> float:
    """ISO 6336-1 estimate of the mean stiffness of one half-mesh, along the normal (N/m).

    c_gamma_alpha = c' (0.75 eps_alpha + 0.25) in N/(mm um) per unit face width refers to the
    transverse plane (force and deflection along the transverse line of action). The model's forces
    and deflections are along the normal (delta = cos(beta_b) (...)), so k_n = k_t / cos^2(beta_b).
    """
    c_gamma = gs.iso_single_stiffness_n_mm_um * (0.75 * eps_alpha + 0.25)
    k_t = c_gamma * gs.face_width_mm * 1e6   # N/um -> N/m
    return k_t / math.cos(beta_b) ** 2
