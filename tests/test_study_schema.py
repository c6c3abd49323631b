"""Study files (schema 1): validation at load, through the real console script.

Every malformed study must give exit status 2 and exactly one line on stderr naming the file (and its
line where the YAML has one), the key path and the problem, with no traceback, and must write nothing:
the ``--out`` directory does not exist afterwards.
"""

from __future__ import annotations

import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from conftest import herringbone_exe

from herringbone.errors import InputError
from herringbone.study.designs import count_variants
from herringbone.study.schema import LARGE_DESIGN, load_study, study_from_mapping

DATA = Path(__file__).parent / "data" / "studies"

# A valid study, block style so that every key has its own line.
GOOD = """\
schema: 1
name: probe
gearset: paper2016
factors:
  speed_rpm: [4000, 6000]
solver:
  steps_per_period: 64
  transient_periods: 20
  record_periods: 12
"""


def _sub(old: str, new: str, text: str = GOOD) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


# (id, study text, key path the message must name, text of the line it must point at or None)
BAD: list[tuple[str, str, str, str | None]] = [
    ("yaml_syntax", "schema: 1\nname: a: b\ngearset: paper2016\n", "invalid YAML", "name: a: b"),
    ("yaml_unclosed_flow", "schema: 1\nname: x\nfactors: {speed_rpm: [1, 2\n", "invalid YAML", None),
    ("yaml_tab_indent", "schema: 1\nname: x\nfactors:\n\tspeed_rpm: [1]\n", "invalid YAML", "speed_rpm"),
    ("missing_schema", "name: x\ngearset: paper2016\n", "schema", None),
    ("wrong_schema_version", "schema: 2\nname: x\ngearset: paper2016\n", "schema", "schema: 2"),
    ("missing_name", "schema: 1\ngearset: paper2016\n", "name", None),
    ("empty_file", "", "empty", None),
    ("not_a_mapping", "- 1\n- 2\n", "study", None),
    ("unknown_top_key", GOOD + "factor: {torque_nm: [1]}\n", "factor: unknown key (did you mean 'factors'?)",
     "factor:"),
    ("unknown_solver_key", _sub("record_periods: 12", "record_period: 12"),
     "solver.record_period: unknown key (did you mean 'record_periods'?)", "record_period:"),
    ("wrong_type_record_periods", _sub("record_periods: 12", 'record_periods: "many"'),
     "solver.record_periods: expected an integer", "record_periods"),
    ("steps_per_period_2", _sub("steps_per_period: 64", "steps_per_period: 2"),
     "solver.steps_per_period: must be >= 8", "steps_per_period"),
    ("record_periods_0", _sub("record_periods: 12", "record_periods: 0"),
     "solver.record_periods: must be >= 1", "record_periods"),
    ("precision_unknown", _sub("record_periods: 12", "record_periods: 12\n  precision: f16"),
     "solver.precision", "precision"),
    ("unknown_factor", _sub("speed_rpm: [4000, 6000]", "sped_rpm: [4000, 6000]"),
     "factors.sped_rpm: unknown factor: not a gear-set parameter (did you mean 'speed_rpm'?)", "sped_rpm"),
    ("unknown_preset", _sub("gearset: paper2016", "gearset: paper2017"), "gearset: unknown preset",
     "gearset:"),
    ("gearset_file_not_found", _sub("gearset: paper2016", "gearset: no_such_gearset.yaml"),
     "gearset: gear-set file not found", "gearset:"),
    ("inline_gearset_unknown_param",
     _sub("gearset: paper2016", "gearset:\n  topology: pair\n  z_pinion: 25\n  z_gearr: 40"),
     "gearset.z_gearr: unknown parameter", "z_gearr"),
    ("set_unknown_param", GOOD + "set:\n  torqe_nm: 800\n", "set.torqe_nm: unknown parameter", "torqe_nm"),
    ("set_z_ring_not_concentric", GOOD + "set:\n  z_ring: 110\n", "set.z_ring: tooth numbers are not concentric",
     "z_ring"),
    ("factor_helix_95", _sub("speed_rpm: [4000, 6000]", "helix_angle_deg: [16, 95]"),
     "factors.helix_angle_deg[1]: must be < 90", "helix_angle_deg"),
    ("factor_n_planets_unspaceable", _sub("speed_rpm: [4000, 6000]", "n_planets: [3, 5]"),
     "factors.n_planets: variant 1 (n_planets=5) is not a valid gear set: 5 planets cannot be equally spaced",
     "n_planets"),
    ("factor_combination_unphysical",
     _sub("speed_rpm: [4000, 6000]", "z_sun: [23, 25]\n  z_ring: [109, 111]"),
     "factors.z_ring: variant 1 (z_sun=23, z_ring=111) is not a valid gear set", "z_ring"),
    ("empty_factor_list", _sub("speed_rpm: [4000, 6000]", "speed_rpm: []"),
     "factors.speed_rpm: empty list of levels", "speed_rpm"),
    ("zip_unequal_lengths", _sub("speed_rpm: [4000, 6000]", "speed_rpm: [4000, 6000]\n  backlash_um: [0, 5, 10]")
     + "design: zip\n", "design: zip needs lists of equal length", "design:"),
    ("continuous_with_full_factorial", _sub("[4000, 6000]", "{uniform: [4000, 6000]}"),
     "factors.speed_rpm: a continuous range needs a sampling design", "speed_rpm"),
    ("lhs_without_n", GOOD + "design:\n  lhs: {seed: 1}\n", "design.lhs: missing n", "lhs:"),
    ("unknown_design", GOOD + "design: factorial\n", "design: must be one of", "design:"),
    ("unknown_level_generator", _sub("[4000, 6000]", "{linspaced: [4000, 6000, 3]}"),
     "factors.speed_rpm.linspaced: unknown level generator (did you mean 'linspace'?)", "speed_rpm"),
    ("sweep_over_non_factor", GOOD + "sweep: {factor: torque_nm, direction: up}\n",
     "sweep.factor: 'torque_nm' is not one of the factors", "sweep:"),
    ("sweep_direction_invalid", GOOD + "sweep:\n  factor: speed_rpm\n  direction: sideways\n",
     "sweep.direction: must be one of up, down, both", "direction:"),
    ("named_helix_unknown", _sub("speed_rpm: [4000, 6000]", "helix_angle_deg:\n    - 16\n    - beta0_xx"),
     "factors.helix_angle_deg[1]: unknown named helix angle 'beta0_xx'", "beta0_xx"),
    ("time_series_row_beyond_design", GOOD + "outputs:\n  time_series:\n    rows: [0, 2]\n",
     "outputs.time_series.rows[1]: row 2 does not exist", "rows:"),
    ("design_1e9_without_confirm",
     _sub("speed_rpm: [4000, 6000]", "speed_rpm: {linspace: [1000, 16000, 1000]}\n"
          "  torque_nm: {linspace: [100, 2000, 1000]}\n  backlash_um: {linspace: [0, 20, 1000]}"),
     "design: 1,000,000,000 variants; a design beyond 1,000,000 needs 'confirm_large: true'", None),
    ("factor_also_set", GOOD + "set:\n  speed_rpm: 5000\n",
     "factors.speed_rpm: also fixed under 'set'", "speed_rpm: [4000"),
    ("sensitivity_output_unknown",
     _sub("[4000, 6000]", "{uniform: [4000, 6000]}") + "design:\n  sensitivity: {n: 8, outputs: [kv_maxx_sp]}\n",
     "design.sensitivity.outputs[0]: unknown result column 'kv_maxx_sp'", "sensitivity:"),
    ("negative_backlash_level", _sub("speed_rpm: [4000, 6000]", "backlash_um: [0, -5]"),
     "factors.backlash_um[1]: must be >= 0", "backlash_um"),
    ("confirm_large_not_bool", GOOD + "confirm_large: yes please\n", "confirm_large: expected true or false",
     "confirm_large"),
]


def _expected_line(text: str, marker: str | None) -> int | None:
    if marker is None:
        return None
    for n, line in enumerate(text.splitlines(), 1):
        if marker in line:
            return n
    raise AssertionError(f"marker {marker!r} not in the study text")


def test_table_is_large_enough():
    assert len(BAD) >= 25
    assert len({c[0] for c in BAD}) == len(BAD)


def _run_bad(case, root: Path):
    cid, text, _, _ = case
    d = root / cid
    d.mkdir()
    study = d / "bad.yaml"
    study.write_text(text)
    out = d / "out"
    proc = subprocess.run([herringbone_exe(), "run", str(study), "--out", str(out)], capture_output=True,
                          text=True, timeout=120, cwd=d)
    return study, out, proc


@pytest.fixture(scope="module")
def bad_runs(tmp_path_factory):
    """All malformed studies through the console script, two at a time (the checks are per test)."""
    root = tmp_path_factory.mktemp("bad_studies")
    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = list(pool.map(lambda c: _run_bad(c, root), BAD))
    return {c[0]: r for c, r in zip(BAD, runs)}


@pytest.mark.slow
@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_malformed_study_exit_2_one_line_nothing_written(case, bad_runs):
    cid, text, key, marker = case
    study, out, proc = bad_runs[cid]
    err = proc.stderr
    assert proc.returncode == 2, (proc.returncode, err)
    assert "Traceback" not in err and "Traceback" not in proc.stdout
    lines = err.splitlines()
    assert len(lines) == 1, err
    line = lines[0]
    line_no = _expected_line(text, marker)
    where = f"{study}:{line_no}:" if line_no is not None else f"{study}:"
    assert where in line, (where, line)
    assert key in line, (key, line)
    assert not out.exists(), f"{out} was written"
    assert not (study.parent / "results").exists()


@pytest.mark.slow
def test_error_inside_a_gearset_file_names_that_file_and_line(tmp_path):
    study = tmp_path / "s.yaml"
    study.write_text(_sub("gearset: paper2016", f"gearset: {DATA / 'bad_gearset.yaml'}")
                     .replace("speed_rpm: [4000, 6000]", "speed_rpm: [1000, 2000]"))
    out = tmp_path / "out"
    proc = subprocess.run([herringbone_exe(), "run", str(study), "--out", str(out)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [proc.stderr.strip()]
    assert f"{DATA / 'bad_gearset.yaml'}:6: modul_mm: unknown parameter (did you mean 'module_mm'?)" in proc.stderr
    assert not out.exists()


def test_huge_design_fails_fast_without_materialising(tmp_path, monkeypatch):
    """10^9 variants: the count comes from the factor sizes; design_table is never called and nothing of
    the table's size is allocated (a bound on memory, not on time: it holds on any host)."""
    import herringbone.study.designs as designs

    def boom(*a, **k):
        raise AssertionError("design_table called while validating")

    monkeypatch.setattr(designs, "design_table", boom)
    text = dict(BAD_BY_ID["design_1e9_without_confirm"])
    p = tmp_path / "huge.yaml"
    p.write_text(text["text"])
    import tracemalloc

    tracing = tracemalloc.is_tracing()
    if tracing:
        tracemalloc.reset_peak()
    else:
        tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        with pytest.raises(InputError) as ei:
            load_study(p)
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        if not tracing:
            tracemalloc.stop()
    # 10^9 rows would take gigabytes; reading and validating the file takes well under a megabyte
    assert peak < 16 * 2**20, f"validating the 10^9-variant study allocated {peak / 2**20:.1f} MB at peak"
    assert "1,000,000,000 variants" in str(ei.value)
    # with the confirmation it loads (still without building the table) and counts 10^9
    p.write_text(text["text"] + "confirm_large: true\n")
    s = load_study(p)
    assert count_variants(s) == 10 ** 9 > LARGE_DESIGN


BAD_BY_ID = {c[0]: {"text": c[1], "key": c[2]} for c in BAD}


# ------------------------------------------------------------------------------ valid studies, in process
def test_resolved_study_has_every_default(tmp_path):
    p = tmp_path / "ok.yaml"
    p.write_text(GOOD)
    s = load_study(p)
    r = s.resolved()
    assert r["schema"] == 1 and r["name"] == "probe"
    assert r["design"] == "full_factorial"
    assert r["solver"]["steps_per_period"] == 64 and r["solver"]["record_periods"] == 12
    assert r["solver"]["precision"] == "f64" and r["solver"]["initial_state"] == "static"
    assert r["solver"]["chunk_variants"] == "auto"
    assert r["outputs"]["harmonics"] == 8 and r["outputs"]["subharmonics"] == 4
    assert r["base_parameters"]["z_ring"] == 109
    assert r["factors"] == {"speed_rpm": [4000, 6000]}
    assert count_variants(s) == 2


def test_fingerprint_ignores_description_but_not_results_relevant_keys():
    import yaml

    base = yaml.safe_load(GOOD)
    a = study_from_mapping(base)
    b = study_from_mapping({**base, "description": "other words"})
    c = study_from_mapping({**base, "solver": {**base["solver"], "record_periods": 24}})
    assert a.fingerprint() == b.fingerprint()
    assert a.fingerprint() != c.fingerprint()


def test_generators_give_the_documented_levels():
    import yaml

    base = yaml.safe_load(GOOD)
    s = study_from_mapping({**base, "factors": {"speed_rpm": {"linspace": [1000, 3000, 3]},
                                                "torque_nm": {"logspace": [10, 1000, 3]},
                                                "backlash_um": {"range": [0, 10, 5]}}})
    f = {x.name: x.levels for x in s.factors}
    assert f["speed_rpm"] == (1000.0, 2000.0, 3000.0)
    assert f["torque_nm"] == pytest.approx((10.0, 100.0, 1000.0))
    assert f["backlash_um"] == (0.0, 5.0, 10.0)
    assert count_variants(s) == 27


def test_gearset_file_relative_to_the_study(tmp_path):
    import shutil

    shutil.copy(DATA / "pair_spur_gearset.yaml", tmp_path / "gs.yaml")
    p = tmp_path / "s.yaml"
    p.write_text("schema: 1\nname: f\ngearset: gs.yaml\nfactors: {speed_rpm: [1000, 2000]}\n")
    s = load_study(p)
    assert s.base["z_gear"] == 50 and s.base["topology"] == "pair"


@pytest.mark.parametrize("name",
                         sorted(p.name for p in (Path(__file__).resolve().parents[1] / "studies").glob("*.yaml")))
def test_resolved_study_loads_back_to_the_same_study(name, tmp_path):
    """The study.yaml a run writes (every default filled in, the base gear set's full parameter list) is
    itself a valid study with the same fingerprint: a results directory documents exactly what ran and
    can be run again."""
    import yaml

    from herringbone.study.schema import load_study

    study = load_study(Path(__file__).resolve().parents[1] / "studies" / name)
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(study.resolved(), sort_keys=False))
    again = load_study(p)
    assert again.fingerprint() == study.fingerprint()
    assert again.resolved() == study.resolved()


def test_resolved_sampling_design_keeps_continuous_ranges(tmp_path):
    """A linspace factor of a Latin-hypercube design is a continuous range; written back as its generator
    it samples the same values, not the linspace levels as categories."""
    import yaml

    from herringbone.study.designs import design_table
    from herringbone.study.schema import load_study, study_from_mapping

    study = study_from_mapping({"schema": 1, "name": "lhs-rt", "gearset": "paper2016",
                                "factors": {"speed_rpm": {"linspace": [2000, 16000, 5]},
                                            "backlash_um": {"uniform": [0, 40]}},
                                "design": {"lhs": {"n": 16, "seed": 3}}})
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(study.resolved(), sort_keys=False))
    assert design_table(load_study(p)) == design_table(study)
