"""Running an optimisation study: rounds of Optuna trials, every round's inner batches in one ensemble call.

A round asks the sampler for ``trials_per_round`` trials at once (Optuna's ask/tell interface), builds
the inner batch of every trial (the evaluation grid times the noise samples drawn for that trial),
integrates all of them in one :func:`herringbone.integrate.ensemble.run_batch` call (so every core
works), reduces each trial's batch to its objectives and constraints and tells Optuna.

Reproducible and resumable (even after SIGKILL):

- the sampler of round r is built afresh, seeded from (seed, r), and asks in a scratch in-memory study
  holding exactly the trials of rounds 0..r-1: what it asks is a function of the seed, the round and the
  committed trials, never of the process's history;
- the noise of trial n is drawn from (seed, n);
- a round is written to the results directory first (its chunk, atomic, with the trial table) and then
  committed to Optuna's storage (DIR/optuna.db, SQLite); the storage never holds a running trial. A
  run killed inside a round re-asks that round identically on ``--resume``; one killed while committing
  takes the round's values from its chunk and commits the trials still missing.

So a resumed run asks, evaluates and stores the same trials, bit for bit, as an uninterrupted one.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from herringbone.errors import InputError, RunFailure
from herringbone.integrate.ensemble import run_batch
from herringbone.model.derived import summary_columns
from herringbone.results.store import ResultsDir, new_manifest
from herringbone.study.designs import from_unit, resolve_row
from herringbone.study.optimize_spec import OptimizeSpec
from herringbone.study.schema import Study
from herringbone.study.session import RUN_FILES, Progress, StopFlag, refuse_foreign_dir, reuse_results_dir

STORAGE_NAME = "optuna.db"
TRIALS_TABLE = "trials"
EXIT_INTERRUPTED = 130
_OWN_FILES = RUN_FILES | {STORAGE_NAME, f"{STORAGE_NAME}-journal"}


def _optuna():
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def round_seed(seed: int, r: int) -> int:
    return int(np.random.SeedSequence([int(seed), int(r)]).generate_state(1)[0])


def _constraints_of(trial) -> list[float]:
    return list(trial.user_attrs.get("constraints", []))


def make_sampler(spec: OptimizeSpec, r: int):
    """The sampler of round r: its kind, seeded from (seed, r)."""
    optuna = _optuna()
    s = spec.sampler
    seed = round_seed(s.seed, r)
    cf = _constraints_of if spec.constraints else None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # experimental options (multivariate, constant liar)
        if s.kind == "tpe":
            kw = {} if s.startup_trials is None else {"n_startup_trials": s.startup_trials}
            # constant_liar: the trials asked together in a round see each other, so they spread out
            return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True,
                                              constraints_func=cf, **kw)
        if s.kind == "cmaes":
            kw = {} if s.startup_trials is None else {"n_startup_trials": s.startup_trials}
            return optuna.samplers.CmaEsSampler(seed=seed, popsize=max(spec.trials_per_round, 2),
                                                independent_sampler=optuna.samplers.RandomSampler(seed=seed),
                                                warn_independent_sampling=False, **kw)
        if s.kind == "nsga2":
            return optuna.samplers.NSGAIISampler(seed=seed, population_size=spec.trials_per_round,
                                                 constraints_func=cf)
        return optuna.samplers.RandomSampler(seed=seed)


def open_storage(out_dir: Path, study: Study):
    optuna = _optuna()
    storage = optuna.storages.RDBStorage(f"sqlite:///{(out_dir / STORAGE_NAME).resolve()}")
    return optuna.create_study(storage=storage, study_name=study.name, directions=study.optimize.directions,
                               load_if_exists=True)


# ------------------------------------------------------------------------------------------ one round
def _noise_rows(study: Study, trial_number: int) -> list[dict]:
    spec = study.optimize
    if not spec.noise:
        return [{}]
    rng = np.random.default_rng([spec.sampler.seed, int(trial_number)])
    cols = {f.name: from_unit(f, rng.random(spec.noise_samples)) for f in spec.noise}
    return [{k: v[i] for k, v in cols.items()} | {"noise_sample": i} for i in range(spec.noise_samples)]


def thread_cpu_s() -> dict[int, float]:
    """CPU seconds (user + system) of each thread of this process, from /proc (empty where there is none)."""
    out: dict[int, float] = {}
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    try:
        tasks = os.listdir("/proc/self/task")
    except OSError:
        return out
    for tid in tasks:
        try:
            with open(f"/proc/self/task/{tid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            out[int(tid)] = (int(fields[11]) + int(fields[12])) / tick
        except (OSError, IndexError, ValueError):
            continue
    return out


def _reduce(values: np.ndarray, red) -> float:
    if red.kind == "max":
        return float(np.max(values))
    if red.kind == "min":
        return float(np.min(values))
    if red.kind == "mean":
        return float(np.mean(values))
    return float(np.quantile(values, red.q))


def integrate_inner(gearsets: list, settings) -> dict:
    """One ensemble call in this process: the result columns of every variant (docs/results.md), and the
    process and per-thread CPU seconds it took."""

    c0, th0 = time.process_time(), thread_cpu_s()
    res = run_batch(gearsets, settings)
    rows = res.rows()
    records = [{**summary_columns(res.models[k]), **rows[k], "diverged_at_s": float(res.diverged_at_s[k])}
               for k in range(len(gearsets))]
    cpu = time.process_time() - c0
    th1 = thread_cpu_s()
    busy = sorted((th1[k] - th0.get(k, 0.0) for k in th1), reverse=True)
    # CPU seconds of the threads that worked: on a machine shared with other jobs the process's CPU /
    # wall ratio says how much of the machine it got, these that every core's thread had its share
    return {"records": records, "cpu_s": cpu,
            "thread_cpu_s": [round(x, 4) for x in busy if x > 0.05 * max(cpu, 1e-9)]}


def _integrate_on_dask(pool, gearsets: list, settings, r: int) -> list[dict]:
    """A round's inner variants split into one contiguous part per worker (the ensemble gives the same
    bits whatever the split), integrated there, returned in order."""
    from herringbone.study.distributed import batch_task

    client, n_workers = pool
    bounds = np.linspace(0, len(gearsets), min(n_workers, len(gearsets)) + 1).round().astype(int)
    futures = [client.submit(batch_task, integrate_inner, gearsets[a:b], settings, pure=False)
               for a, b in zip(bounds[:-1], bounds[1:])]
    try:
        return [f.result() for f in futures]
    except Exception as exc:             # a worker lost, or the part raised there: not the input
        raise RunFailure(f"round {r} failed on a Dask worker ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else 'no message'}); the rounds finished "
                         f"are kept: run again with --resume") from None


def evaluate_round(study: Study, r: int, trials: list[tuple[int, dict]],
                   pool=None) -> tuple[pd.DataFrame, pd.DataFrame, dict]:
    """Integrate the inner batches of the trials [(number, params)] of round r in one ensemble call (or,
    with a Dask ``pool`` (client, workers), one call per worker).

    Returns the inner rows (one per inner variant), the trial rows (objectives, constraints, feasibility,
    the inner batch's summary) and the round's timing (wall and CPU seconds of the integration).
    """

    spec = study.optimize
    grid = spec.grid_rows()
    size = spec.inner_size()
    gearsets, meta, invalid = [], [], {}
    for number, params in trials:
        built = []
        try:
            for g in grid:
                for noise in _noise_rows(study, number):
                    index = number * size + len(built)
                    row = {**params, **g, **{k: v for k, v in noise.items() if k != "noise_sample"}}
                    gs, cols = resolve_row(study, row, index)
                    built.append((gs, {"variant": index, "trial": number, "round": r, **cols,
                                       **({"noise_sample": noise["noise_sample"]} if noise else {})}))
        except InputError as exc:
            invalid[number] = exc.problem
            continue
        for gs, cols in built:
            gearsets.append(gs)
            meta.append(cols)
    t0 = time.perf_counter()
    parts = []
    if gearsets and pool is None:
        parts = [integrate_inner(gearsets, study.solver)]
    elif gearsets:
        parts = _integrate_on_dask(pool, gearsets, study.solver, r)
    timing = {"round": r, "trials": len(trials), "variants": len(gearsets), "wall_s": time.perf_counter() - t0,
              "cpu_s": sum(p["cpu_s"] for p in parts),
              "thread_cpu_s": [x for p in parts for x in p["thread_cpu_s"]]}
    if pool is not None:
        timing["workers"] = len(parts)
    records = [{**cols, **rec} for cols, rec in zip(meta, (x for p in parts for x in p["records"]))]
    # a round whose designs are all invalid has no inner rows, but keeps the columns the merge sorts by
    inner = pd.DataFrame.from_records(records) if records else pd.DataFrame(
        {"variant": pd.Series(dtype="int64"), "trial": pd.Series(dtype="int64"),
         "round": pd.Series(dtype="int64"), "status": pd.Series(dtype=object)})
    trial_rows = [_trial_row(study, r, slot, number, params, inner, invalid.get(number))
                  for slot, (number, params) in enumerate(trials)]
    return inner, pd.DataFrame.from_records(trial_rows), timing


def _trial_row(study: Study, r: int, slot: int, number: int, params: dict, inner: pd.DataFrame,
               invalid: str | None) -> dict:
    spec = study.optimize
    row: dict = {"trial": number, "round": r, "slot": slot, **params}
    sub = inner[inner["trial"] == number] if len(inner) else inner
    row["n_inner"] = int(len(sub))
    row["n_ok"] = int((sub["status"] == "ok").sum()) if len(sub) else 0
    detail = invalid or ""
    if not detail and row["n_ok"] < len(sub):
        bad = sub["status"].value_counts().to_dict()
        detail = f"{len(sub) - row['n_ok']} of {len(sub)} inner variants not ok ({bad})"
    stats = {}
    for col in spec.columns():
        v = sub[col].to_numpy(dtype=float) if (len(sub) and col in sub) else np.array([])
        if not detail and (v.size == 0 or not np.all(np.isfinite(v))):
            detail = f"result column {col} is missing or not finite for this design"
        ok = v[np.isfinite(v)]
        stats[f"{col}_min"] = float(ok.min()) if ok.size else math.nan
        stats[f"{col}_mean"] = float(ok.mean()) if ok.size else math.nan
        stats[f"{col}_max"] = float(ok.max()) if ok.size else math.nan
        if ok.size and "speed_rpm" in sub and "speed_rpm" not in params:
            stats[f"speed_rpm_at_max_{col}"] = float(sub["speed_rpm"].to_numpy(dtype=float)[np.nanargmax(v)])
    for o in spec.objectives:
        row[o.name] = math.nan if detail else _reduce(sub[o.column].to_numpy(dtype=float), o.reduce)
    for c in spec.constraints:
        val = math.nan if detail else _reduce(sub[c.column].to_numpy(dtype=float), c.reduce)
        row[c.name] = val - c.bound if c.sense == "le" else c.bound - val
    row["state"] = "FAIL" if detail else "COMPLETE"
    row["feasible"] = (not detail) and all(row[c.name] <= 0.0 for c in spec.constraints)
    row["detail"] = detail
    row.update(stats)
    return row


# ------------------------------------------------------------------------------------------ the run
def _prepare(study: Study, out_dir: Path, *, resume: bool, restart: bool, study_text: str):
    store = ResultsDir(out_dir)
    manifest = reuse_results_dir(store, study, out_dir, resume=resume, restart=restart)
    if manifest is not None:
        return store, manifest
    # a start that died before its first manifest: its storage may hold committed rounds of nothing
    # that the directory records, so it starts over
    for name in (STORAGE_NAME, f"{STORAGE_NAME}-journal"):
        if (out_dir / name).exists():
            (out_dir / name).unlink()
    spec = study.optimize
    out_dir.mkdir(parents=True, exist_ok=True)
    store.write_text("study.yaml", "# resolved study: every default filled in\n"
                     + yaml.safe_dump(study.resolved(), sort_keys=False))
    store.write_text("study.source.yaml", study_text)
    manifest = new_manifest(study, spec.trials * spec.inner_size(), spec.n_rounds)
    manifest.update({"kind": "optimize", "design": f"optimize ({spec.sampler.kind})", "seed": spec.sampler.seed,
                     "n_trials": spec.trials, "rounds": []})
    store.write_manifest(manifest)
    return store, manifest


def run_optimize(study: Study, out_dir: str | Path, *, resume: bool = False, restart: bool = False,
                 stream=None, study_text: str = "", workers: int | None = None, scheduler: str | None = None) -> int:
    """Run (or resume) an optimisation study into ``out_dir``; 0 when done, 130 if stopped by Ctrl-C."""

    out_dir = Path(out_dir)
    refuse_foreign_dir(out_dir, _OWN_FILES, study.path)
    _optuna()
    with ResultsDir(out_dir).lock():
        store, manifest = _prepare(study, out_dir, resume=resume, restart=restart, study_text=study_text)
        spec = study.optimize
        db = open_storage(out_dir, study)
        committed = _committed(db, spec)
        done_rounds = len(committed) // spec.trials_per_round
        progress = Progress(spec.trials * spec.inner_size(), done_rounds * spec.trials_per_round * spec.inner_size(),
                            stream=stream)
        if resume and committed:
            progress.message(f"resuming: {len(committed)} of {spec.trials} trials committed")
        t_wall0 = time.monotonic()
        stopped = False
        todo = range(len(committed) // spec.trials_per_round, spec.n_rounds)
        if workers or scheduler:
            from herringbone.study.distributed import dask_client  # imports dask

            pool_cm = dask_client(workers, scheduler) if len(todo) else contextlib.nullcontext(None)
        else:
            pool_cm = contextlib.nullcontext(None)
        with StopFlag() as stop, pool_cm as pool:
            for r in todo:
                if stop.requested:
                    stopped = True
                    break
                committed = _run_round(study, store, db, manifest, r, committed, progress, pool)
        manifest["timings"]["wall_s"] = manifest["timings"].get("wall_s", 0.0) + (time.monotonic() - t_wall0)
        if stopped or len(committed) < spec.trials:
            store.write_manifest(manifest)
            progress.message(f"stopped: {len(committed)} of {spec.trials} trials done in {out_dir}; continue "
                             f"with: herringbone run {study.path} --out {out_dir} --resume")
            return EXIT_INTERRUPTED
        finalize_optimize(study, store, manifest, db)
        best = manifest["optimum"]
        progress.message(f"done: {spec.trials} trials ({manifest['trial_counts']['COMPLETE']} complete, "
                         f"{manifest['trial_counts']['feasible']} feasible) in {manifest['timings']['wall_s']:.1f} s "
                         f"-> {out_dir}")
        for line in best_lines(study, best):
            progress.message(line)
    return 0


def _committed(db, spec: OptimizeSpec) -> list:
    trials = sorted(db.get_trials(deepcopy=False), key=lambda t: t.number)
    for t in trials:
        expect = (t.number // spec.trials_per_round, t.number % spec.trials_per_round)
        if (t.user_attrs.get("round"), t.user_attrs.get("slot")) != expect or t.state.name == "RUNNING":
            raise RunFailure(f"the optimiser storage {STORAGE_NAME} holds trial {t.number} out of its round; "
                             f"start over with --restart")
    return trials


def _run_round(study: Study, store: ResultsDir, db, manifest: dict, r: int, committed: list, progress,
               pool=None) -> list:
    optuna = _optuna()
    from optuna.trial import TrialState

    spec = study.optimize
    numbers = spec.round_trials(r)
    prior = [t for t in committed if t.number < numbers.start]
    mem = optuna.create_study(storage=optuna.storages.InMemoryStorage(), sampler=make_sampler(spec, r),
                              directions=spec.directions)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mem.add_trials(prior)
        dists = {v.name: v.distribution() for v in study.optimize.variables}
        asked = [mem.ask(fixed_distributions=dists) for _ in numbers]
    if [t.number for t in asked] != list(numbers):
        raise RunFailure(f"round {r}: the optimiser numbered its trials {[t.number for t in asked]}, "
                         f"expected {list(numbers)}; start over with --restart")
    params = [(t.number, dict(t.params)) for t in asked]
    if store.chunk_done(r):
        # evaluated and written before a kill that came before (or during) its commit
        trial_table = store.merge_table(TRIALS_TABLE, [r]).sort_values("trial")
        _check_same(r, params, trial_table)
        timing = None
    else:
        inner, trial_table, timing = evaluate_round(study, r, params, pool)
        arrays = {"variant": inner["variant"].to_numpy(dtype=np.int64) if len(inner) else np.zeros(0, np.int64)}
        store.write_chunk(r, _parquet_safe(inner), arrays, tables={TRIALS_TABLE: _parquet_safe(trial_table)})
    by_number = {int(row["trial"]): row for row in trial_table.to_dict(orient="records")}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for slot, t in enumerate(asked):
            row = by_number[t.number]
            t.set_user_attr("round", r)
            t.set_user_attr("slot", slot)
            t.set_user_attr("constraints", [float(row[c.name]) for c in spec.constraints])
            t.set_user_attr("detail", str(row["detail"]))
            if row["state"] == "COMPLETE":
                mem.tell(t, [float(row[o.name]) for o in spec.objectives])
            else:
                mem.tell(t, state=TrialState.FAIL)
        done = {t.number: t for t in mem.get_trials(deepcopy=True)}
        have = {t.number for t in committed}
        for t in committed:
            if t.number in numbers and dict(t.params) != done[t.number].params:
                raise RunFailure(f"round {r}: trial {t.number} in {STORAGE_NAME} differs from the one asked "
                                 f"again; start over with --restart")
        db.add_trials([done[n] for n in numbers if n not in have])
    if timing is not None:
        manifest["rounds"].append(timing)
        manifest["timings"]["compute_s"] = manifest["timings"].get("compute_s", 0.0) + timing["wall_s"]
    manifest["chunks_done"] = r + 1
    store.write_manifest(manifest)
    bad = int((trial_table["state"] != "COMPLETE").sum())
    progress.update(len(numbers) * spec.inner_size(),
                    note=f"(round {r + 1} of {spec.n_rounds}{f', {bad} trials failed' if bad else ''})")
    return _committed(db, spec)


def _check_same(r: int, params: list[tuple[int, dict]], table: pd.DataFrame) -> None:
    rows = {int(x["trial"]): x for x in table.to_dict(orient="records")}
    for number, p in params:
        row = rows.get(number)
        if row is None or any(str(row[k]) != str(v) for k, v in p.items()):
            raise RunFailure(f"round {r}: trial {number} asked again differs from the one written in chunks/; "
                             f"start over with --restart")


def _parquet_safe(frame: pd.DataFrame) -> pd.DataFrame:
    """Columns mixing numbers and text (categorical levels such as helix angle 16 or beta0_sp) as text."""
    frame = frame.copy()
    for c in frame.columns:
        if frame[c].dtype == object and frame[c].map(type).nunique() > 1:
            frame[c] = frame[c].map(lambda v: v if v is None or isinstance(v, str) else str(v))
    return frame


# ------------------------------------------------------------------------------------------ results
def pareto_mask(values: np.ndarray, directions: list[str]) -> np.ndarray:
    """Non-dominated rows of ``values`` (trials x objectives), each objective in its own direction."""
    v = np.asarray(values, dtype=float) * np.array([1.0 if d == "minimize" else -1.0 for d in directions])
    keep = np.ones(len(v), dtype=bool)
    for i in range(len(v)):
        dominated = np.all(v <= v[i], axis=1) & np.any(v < v[i], axis=1)
        keep[i] = not dominated.any()
    return keep


def optimum(study: Study, trials: pd.DataFrame) -> dict:
    """The best feasible trial (one objective) or the Pareto front of the feasible trials (several)."""
    spec = study.optimize
    names = [o.name for o in spec.objectives]
    ok = trials[(trials["state"] == "COMPLETE") & trials["feasible"].astype(bool)]
    if ok.empty:
        return {"kind": "none", "trials": [], "note": "no complete feasible trial"}
    vals = ok[names].to_numpy(dtype=float)
    if len(names) == 1:
        sign = 1.0 if spec.objectives[0].direction == "minimize" else -1.0
        pick = ok.iloc[[int(np.argmin(sign * vals[:, 0]))]]
        kind = "best"
    else:
        pick = ok[pareto_mask(vals, spec.directions)].sort_values(names[0])
        kind = "pareto"
    var_names = [v.name for v in spec.variables]
    out = []
    for rec in pick.to_dict(orient="records"):
        out.append({"trial": int(rec["trial"]), "params": {k: _plain(rec[k]) for k in var_names},
                    "values": {k: float(rec[k]) for k in names}})
    return {"kind": kind, "trials": out}


def _plain(v):
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    return v


def importances(study: Study, db) -> dict:
    """PED-ANOVA importance of each design variable per objective (Optuna's, without scikit-learn)."""
    optuna = _optuna()
    from optuna.importance import PedAnovaImportanceEvaluator

    out: dict = {}
    complete = [t for t in db.get_trials(deepcopy=False) if t.state.name == "COMPLETE"]
    if len(study.optimize.variables) < 2 or len(complete) < 4:
        return out
    for i, o in enumerate(study.optimize.objectives):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                imp = optuna.importance.get_param_importances(
                    db, evaluator=PedAnovaImportanceEvaluator(), target=lambda t, i=i: t.values[i],
                    normalize=True)
            out[o.name] = {k: float(v) for k, v in imp.items()}
        except (ValueError, RuntimeError, ZeroDivisionError) as exc:
            out[o.name] = {"_note": f"not computed: {exc}"}
    return out


def finalize_optimize(study: Study, store: ResultsDir, manifest: dict, db) -> None:
    spec = study.optimize
    indices = list(range(spec.n_rounds))
    merged = store.merge_chunks(indices)
    trials = store.merge_table(TRIALS_TABLE, indices).sort_values("trial", kind="stable").reset_index(drop=True)
    store.write_final(merged, {TRIALS_TABLE: trials})
    s = merged.summary
    counts = s["status"].value_counts().to_dict() if len(s) else {}
    manifest["counts"] = {"ok": int(counts.get("ok", 0)), "diverged": int(counts.get("diverged", 0)),
                          "failed": int(counts.get("failed", 0))}
    manifest["trial_counts"] = {"COMPLETE": int((trials["state"] == "COMPLETE").sum()),
                                "FAIL": int((trials["state"] != "COMPLETE").sum()),
                                "feasible": int(trials["feasible"].astype(bool).sum())}
    manifest["optimum"] = optimum(study, trials)
    manifest["importances"] = importances(study, db)
    rounds = manifest.get("rounds") or []
    wall = sum(x["wall_s"] for x in rounds)
    if wall > 0:
        manifest["cpu_wall_ratio"] = sum(x["cpu_s"] for x in rounds) / wall
    notes = sorted({d for d in trials["detail"].dropna() if d})
    manifest["notes"] = notes[:20]
    manifest["complete"] = True
    manifest["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    store.write_manifest(manifest)


def set_overrides(study: Study, params: dict) -> dict:
    """The gear-set parameters that make a trial's design from the study's gear set: ``set`` and the
    trial's values (for ``herringbone view GEARSET --set KEY=VALUE``)."""
    return {**study.overrides, **params}


def best_lines(study: Study, best: dict) -> list[str]:
    """One line per best design: its trial, objectives and the command that opens it in the viewer."""
    if not best.get("trials"):
        return [f"optimum: {best.get('note', 'none')}"]
    gearset = study.gearset_spec if isinstance(study.gearset_spec, str) else "GEARSET.yaml"
    lines = []
    label = "best" if best["kind"] == "best" else "Pareto front"
    for t in best["trials"][:12]:
        vals = ", ".join(f"{k} = {v:.6g}" for k, v in t["values"].items())
        sets = " ".join(f"--set {k}={_fmt(v)}" for k, v in set_overrides(study, t["params"]).items())
        lines.append(f"{label}: trial {t['trial']}: {vals}; herringbone view {gearset} {sets}")
    return lines


def _fmt(v) -> str:
    return f"{v:.10g}" if isinstance(v, float) else str(v)
