"""Run settings (start, transient, record, steps) and their resolution per variant (MODEL.md 5)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

from herringbone.errors import InputError, nearest

INITIAL_STATES = ("static", "zero", "previous")
MIN_TRANSIENT_PERIODS = 200        # MODEL.md 5: at least 200 mesh periods ...
DECAY_TIME_CONSTANTS = 20.0        # ... and 20 / min(zeta_j omega_j) seconds
MIN_STEPS_PER_PERIOD = 64
STEPS_PER_FASTEST_MODE = 32        # RK4 steps per period of the highest natural frequency


@dataclass(frozen=True)
class RunSettings:
    """How one variant is run and what is reduced over its record window (MODEL.md 5 and 7)."""

    initial_state: str = "static"
    transient_periods: int | None = None     # None: MODEL.md 5's default from the slowest decay
    record_periods: int = 48
    steps_per_period: int | None = None      # None: from the highest natural frequency
    period_tol: float = 1e-6
    harmonics: int = 8                       # L: orders l = 1..L of l f_m / q
    subharmonics: int = 4                    # Q: q = 1..Q
    period_max: int = 8                      # Q_max of the periodicity test

    def __post_init__(self) -> None:
        if self.initial_state not in INITIAL_STATES:
            raise InputError(f"must be one of {', '.join(INITIAL_STATES)}, got {self.initial_state!r}",
                             key="initial_state")
        for name, lo in (("transient_periods", 0), ("record_periods", 1), ("steps_per_period", 4),
                         ("harmonics", 1), ("subharmonics", 1), ("period_max", 1)):
            v = getattr(self, name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, int):
                raise InputError(f"expected an integer, got {v!r}", key=name)
            if v < lo:
                raise InputError(f"must be >= {lo}, got {v}", key=name)
        if not (isinstance(self.period_tol, (int, float)) and 0.0 < self.period_tol < 1.0):
            raise InputError(f"must be in (0, 1), got {self.period_tol!r}", key="period_tol")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> "RunSettings":
        names = [f.name for f in fields(cls)]
        for key in data:
            if key not in names:
                hint = nearest(str(key), names)
                raise InputError("unknown run setting" + (f" (did you mean '{hint}'?)" if hint else ""),
                                 key=str(key))
        vals = dict(data)
        for k in ("transient_periods", "record_periods", "steps_per_period", "harmonics", "subharmonics",
                  "period_max"):
            if isinstance(vals.get(k), float) and vals[k].is_integer():
                vals[k] = int(vals[k])
        return cls(**vals)


@dataclass(frozen=True)
class ResolvedRun:
    """Concrete numbers for one variant, and notes on what was adjusted."""

    steps_per_period: int
    transient_periods: int
    record_periods: int
    harmonics: int
    subharmonics: int
    period_max: int
    period_tol: float
    initial_state: str
    notes: tuple[str, ...] = ()


def lcm_upto(q: int) -> int:
    out = 1
    for k in range(2, q + 1):
        out = out * k // math.gcd(out, k)
    return out


def auto_steps_per_period(f_max_hz: float, T_m: float) -> int:
    return max(MIN_STEPS_PER_PERIOD, int(math.ceil(STEPS_PER_FASTEST_MODE * f_max_hz * T_m)))


def default_transient_periods(decay_rate: float, T_m: float) -> int:
    return max(MIN_TRANSIENT_PERIODS, int(math.ceil(DECAY_TIME_CONSTANTS / decay_rate / T_m)))


def resolve_run(settings: RunSettings, T_m: float, f_max_hz: float, decay_rate: float) -> ResolvedRun:
    """Apply MODEL.md 5's defaults: transient from the slowest modal decay, record window a multiple
    of lcm(1..Q), steps per period from the highest natural frequency."""
    notes = []
    needed = default_transient_periods(decay_rate, T_m)
    if settings.transient_periods is None:
        transient = needed
    else:
        transient = settings.transient_periods
        if transient < needed:
            notes.append(f"transient_periods {transient} is shorter than the default {needed} "
                         f"(slowest modal decay); the response may not have settled")
    block = lcm_upto(settings.subharmonics)
    record = int(math.ceil(settings.record_periods / block) * block)
    if record != settings.record_periods:
        notes.append(f"record_periods rounded up from {settings.record_periods} to {record} "
                     f"(a multiple of lcm(1..{settings.subharmonics}) = {block})")
    needed_points = settings.period_max + 4
    if record < needed_points:
        notes.append(f"record window of {record} periods is too short to test periods up to "
                     f"{settings.period_max}; period is tested up to {record - 4}")
    steps = settings.steps_per_period or auto_steps_per_period(f_max_hz, T_m)
    return ResolvedRun(steps_per_period=steps, transient_periods=transient, record_periods=record,
                       harmonics=settings.harmonics, subharmonics=settings.subharmonics,
                       period_max=min(settings.period_max, max(record - 4, 1)),
                       period_tol=float(settings.period_tol), initial_state=settings.initial_state,
                       notes=tuple(notes))
