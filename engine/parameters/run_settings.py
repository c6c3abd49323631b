"""Run settings: how a variant is integrated and reduced, and how a study runs (docs/model.md section 5).

:class:`RunSettings` is the one run configuration of the engine: ``simulate``, ``run_batch``, the
shooting and continuation solvers and the study file's ``solver:`` block all take it. Every field
declares its type, bounds, default and place in the study file once, in its :func:`setting` metadata;
construction, :meth:`RunSettings.from_mapping` (the Python API), the study schema and the resolved
``study.yaml`` all read those declarations. Overrides are :func:`dataclasses.replace`.

Adding a setting is one field here (plus the code that reads it and its tests): the study schema
validates and writes it, ``simulate`` accepts it, the fingerprint of a study covers it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

from herringbone.errors import InputError, brief, nearest

INITIAL_STATES = ("static", "zero", "previous")
METHODS = ("integrate", "shooting", "continuation")   # shooting, continuation: herringbone.orbits
PRECISIONS = ("f64", "f32")
MIN_TRANSIENT_PERIODS = 200        # docs/model.md (5.2): at least 200 mesh periods ...
DECAY_TIME_CONSTANTS = 20.0        # ... and 20 / min(zeta_j omega_j) seconds
MIN_STEPS_PER_PERIOD = 64
MIN_STEPS_PER_PERIOD_SPUR = 128    # sets whose mesh stiffness jumps (spur teeth): docs/model.md (5.1)
STEPS_PER_FASTEST_MODE = 32        # RK4 steps per period of the highest natural frequency
# One default for every entry point (simulate, run_batch, studies): a chunk of 1 GB of kernel arrays
# keeps a few thousand planetary variants in flight, and a study's chunk plan depends on it, so it is
# the value studies have always used.
DEFAULT_MEMORY_BUDGET_MB = 1024.0


@dataclass(frozen=True)
class Spec:
    """The declaration of one setting: type, bounds, choices and where it lives in a study file."""

    kind: type                               # int | float | str | bool
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False                    # lo itself excluded
    choices: tuple[str, ...] = ()
    auto: bool = False                       # None allowed, written 'auto' in a study
    section: str = "solver"                  # study block holding it: solver | outputs
    scope: str = "run"                       # run: every integration; study: the study runner only
    methods: tuple[str, ...] = ()            # written in study.yaml only for these solver methods
    factor: bool = False                     # may be a study factor (varied per variant)


def setting(default: Any, kind: type, **spec: Any):
    return field(default=default, metadata={"setting": Spec(kind=kind, **spec)})


@dataclass(frozen=True)
class RunSettings:
    """How variants are run, reduced and (in a study) scheduled; docs/model.md section 5."""

    method: str = setting("integrate", str, choices=METHODS, scope="study")
    initial_state: str = setting("static", str, choices=INITIAL_STATES)
    transient_periods: int | None = setting(None, int, lo=0, hi=10_000_000, auto=True)  # None: from the slowest decay
    record_periods: int = setting(48, int, lo=1, hi=1_000_000)
    steps_per_period: int | None = setting(None, int, lo=8, hi=1_000_000, auto=True, factor=True)  # None: from f_max
    precision: str = setting("f64", str, choices=PRECISIONS)
    period_tol: float = setting(1e-6, float, lo=0.0, hi=0.5, lo_open=True)
    period_max: int = setting(8, int, lo=1, hi=64)                  # Q_max of the periodicity test
    harmonics: int = setting(8, int, lo=1, hi=256, section="outputs")    # L: orders l = 1..L of l f_m / q
    subharmonics: int = setting(4, int, lo=1, hi=12, section="outputs")  # Q: q = 1..Q
    lyapunov: bool = setting(False, bool)
    memory_budget_mb: float = setting(DEFAULT_MEMORY_BUDGET_MB, float, lo=0.0, lo_open=True)
    convergence_check: bool = setting(False, bool, scope="study")
    chunk_variants: int | None = setting(None, int, lo=1, hi=10_000_000, auto=True, scope="study")
    period_q: int = setting(1, int, lo=1, hi=4, scope="study", methods=("shooting", "continuation"))
    continuation_step_rpm: float = setting(100.0, float, lo=0.0, lo_open=True, scope="study",
                                           methods=("shooting", "continuation"))
    # Newton's stopping rule for periodic orbits, |P^q(u) - u|_inf <= orbit_tol (1 + |u|_inf)
    orbit_tol: float = setting(1e-10, float, lo=0.0, hi=1e-3, lo_open=True, scope="study",
                               methods=("shooting", "continuation"))

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, coerce_setting(f.name, getattr(self, f.name)))

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, scopes: tuple[str, ...] = ("run", "study")) -> RunSettings:
        """Settings from a mapping of names to values; unknown names (and names outside ``scopes``) are
        an InputError naming the key."""
        if not isinstance(data, Mapping):
            raise InputError(f"expected a mapping of run settings, got {type(data).__name__}")
        names = setting_names(scopes)
        for key in data:
            if key not in names:
                if key in SPECS:
                    raise InputError("a study setting: it applies to a study run only", key=str(key))
                hint = nearest(str(key), names)
                raise InputError("unknown run setting" + (f" (did you mean '{hint}'?)" if hint else "")
                                 + f"; valid settings: {', '.join(names)}", key=str(key))
        out = cls(**dict(data))
        check_methods(out, data)
        return out

    def to_study(self, section: str) -> dict:
        """The settings of one study block as written in a resolved study.yaml ('auto' for None)."""
        out = {}
        for f in fields(self):
            sp = SPECS[f.name]
            if sp.section != section or (sp.methods and self.method not in sp.methods):
                continue
            v = getattr(self, f.name)
            out[f.name] = "auto" if v is None else v
        return out


SPECS: dict[str, Spec] = {f.name: f.metadata["setting"] for f in fields(RunSettings)}
INTEGER_SETTINGS: tuple[str, ...] = tuple(n for n, s in SPECS.items() if s.kind is int)
FACTOR_SETTINGS: tuple[str, ...] = tuple(n for n, s in SPECS.items() if s.factor)


def check_methods(settings: RunSettings, given) -> None:
    """A setting given for a solver method that never reads it is an InputError naming it (it would
    otherwise be dropped without a word)."""
    for key in given:
        methods = SPECS[key].methods if key in SPECS else ()
        if methods and settings.method not in methods:
            raise InputError(f"applies to method {' | '.join(methods)} only, not {settings.method}", key=str(key))


def setting_names(scopes: tuple[str, ...] = ("run", "study"), section: str | None = None) -> tuple[str, ...]:
    return tuple(n for n, s in SPECS.items() if s.scope in scopes and (section is None or s.section == section))


def _fmt(x: float) -> str:
    return f"{x:g}"


def coerce_setting(name: str, value: Any) -> Any:
    """The value of setting ``name`` checked against its declaration (an integral float becomes an int,
    'auto' becomes None where allowed); InputError with the key otherwise."""
    sp = SPECS[name]
    if sp.auto and (value is None or value == "auto"):
        return None
    if sp.kind is bool:
        if not isinstance(value, bool):
            raise InputError(f"expected true or false, got {brief(value)}", key=name)
        return value
    if sp.kind is str:
        if not isinstance(value, str) or value not in sp.choices:
            hint = nearest(value, sp.choices) if isinstance(value, str) else None
            raise InputError(f"must be one of {', '.join(sp.choices)}, got {brief(value)}"
                             + (f" (did you mean '{hint}'?)" if hint else ""), key=name)
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        what = "an integer" if sp.kind is int else "a number"
        raise InputError(f"expected {what}{' or auto' if sp.auto else ''}, got {brief(value)}", key=name)
    if not math.isfinite(value):
        raise InputError(f"expected a finite number, got {brief(value)}", key=name)
    if sp.kind is int:
        if isinstance(value, float) and not value.is_integer():
            raise InputError(f"expected an integer, got {brief(value)}", key=name)
        value = int(value)
    else:
        value = float(value)
    if sp.lo is not None and (value < sp.lo or (sp.lo_open and value == sp.lo)):
        raise InputError(f"must be {'>' if sp.lo_open else '>='} {_fmt(sp.lo)}, got {_fmt(value)}", key=name)
    if sp.hi is not None and value > sp.hi:
        raise InputError(f"must be <= {_fmt(sp.hi)}, got {_fmt(value)}", key=name)
    return value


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
    precision: str = "f64"
    lyapunov: bool = False
    notes: tuple[str, ...] = ()

    def step_s(self, mesh_period_s: float) -> float:
        """The RK4 step h = T_m / S (docs/model.md section 5): the one place the step follows from S."""
        return mesh_period_s / self.steps_per_period


def lcm_upto(q: int) -> int:
    out = 1
    for k in range(2, q + 1):
        out = out * k // math.gcd(out, k)
    return out


def auto_steps_per_period(f_max_hz: float, T_m: float, stiffness_jumps: bool = False) -> int:
    """docs/model.md (5.1): 32 steps per period of the highest mode, at least 64 per mesh period, or 128
    where a mesh stiffness jumps (spur teeth), whose impacts' kinks need the finer step."""
    floor = MIN_STEPS_PER_PERIOD_SPUR if stiffness_jumps else MIN_STEPS_PER_PERIOD
    return max(floor, int(math.ceil(STEPS_PER_FASTEST_MODE * f_max_hz * T_m)))


def default_transient_periods(decay_rate: float, T_m: float) -> int:
    return max(MIN_TRANSIENT_PERIODS, int(math.ceil(DECAY_TIME_CONSTANTS / decay_rate / T_m)))


def resolve_run(settings: RunSettings, T_m: float, f_max_hz: float, decay_rate: float,
                stiffness_jumps: bool = False) -> ResolvedRun:
    """Apply the defaults of docs/model.md (5.1)-(5.3): transient from the slowest modal decay, record window a multiple
    of lcm(1..Q), steps per period from the highest natural frequency (and whether a mesh stiffness jumps)."""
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
    steps = settings.steps_per_period or auto_steps_per_period(f_max_hz, T_m, stiffness_jumps)
    return ResolvedRun(steps_per_period=steps, transient_periods=transient, record_periods=record,
                       harmonics=settings.harmonics, subharmonics=settings.subharmonics,
                       period_max=min(settings.period_max, max(record - 4, 1)),
                       period_tol=float(settings.period_tol), initial_state=settings.initial_state,
                       precision=settings.precision, lyapunov=settings.lyapunov, notes=tuple(notes))
