"""Fuzzing the study loader: thousands of random mutations of the committed studies (studies/*.yaml;
1000 studies of 1 to 3 mutations each and 400 byte-damaged files, HERRINGBONE_FUZZ_EXAMPLES raises the
first count): deleted and renamed keys, wrong types, out-of-range and non-finite numbers, unknown
names, deep nesting, huge lists, non-UTF-8 bytes. Every one loads as a valid study or is refused with an
InputError of one line; no other exception escapes. A handful of the refused ones go through the real console script:
exit status 2, one line on stderr, nothing written."""

from __future__ import annotations

import math
import os
import random
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from study_helpers import cli, one_line

from herringbone.errors import InputError
from herringbone.study.schema import Study, load_study

pytestmark = pytest.mark.slow

STUDIES = sorted((Path(__file__).resolve().parents[1] / "studies").glob("*.yaml"))
ORIGINALS = [yaml.safe_load(p.read_text()) for p in STUDIES]
FUZZ = settings(max_examples=int(os.environ.get("HERRINGBONE_FUZZ_EXAMPLES", "1000")), deadline=None, derandomize=True,
                database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])

EDGE_NUMBERS = [0, -1, 1, 2, 7, 8, 64, 0.5, -0.0, 1e-300, 1e300, -1e300, 2 ** 63, -(2 ** 63), 10 ** 30,
                math.nan, math.inf, -math.inf]
NAMES = ["speed_rpm", "waveform", "helix_angle_deg", "steps_per_period", "beta0_sp", "z_sun", "linspace",
         "uniform", "full_factorial", "sobol", "sensitivity", "auto", "record_periods", "paper2016", "pair_spur",
         "no_such_thing", "", "connect=bad", "previous", "f16", "both", "rows"]
text = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=12)
scalar = st.one_of(st.none(), st.booleans(), st.sampled_from(EDGE_NUMBERS), st.sampled_from(NAMES),
                   st.integers(-10 ** 6, 10 ** 6), st.floats(allow_nan=True, allow_infinity=True), text)
value = st.recursive(scalar, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                     st.dictionaries(st.one_of(text, st.sampled_from(NAMES)),
                                                                     inner, max_size=3)), max_leaves=8)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def _parent(data, path):
    node = data
    for k in path[:-1]:
        node = node[k]
    return node


def _copy(node):
    if isinstance(node, dict):
        return {k: _copy(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_copy(v) for v in node]
    return node


MARK = "__raw_value__"


def mutate(draw, data):
    """One random mutation of the study mapping ``data`` in place (MARK: a raw YAML value set later)."""
    paths = [p for p in _paths(data) if p]
    path = paths[draw(st.integers(0, len(paths) - 1))]
    parent, key = _parent(data, path), path[-1]
    op = draw(st.sampled_from(["delete", "replace", "replace", "unknown_key", "rename", "huge_list", "deep"]))
    if op == "delete":
        del parent[key]
    elif op == "replace":
        parent[key] = draw(value)
    elif op == "unknown_key" and isinstance(parent, dict):
        parent[draw(st.one_of(text, st.sampled_from(NAMES)))] = draw(value)
    elif op == "rename" and isinstance(parent, dict) and isinstance(key, str) and key:
        cut = draw(st.integers(0, len(key) - 1))
        parent[key[:cut] + key[cut + 1:]] = parent.pop(key)
    elif op == "huge_list":
        parent[key] = [draw(st.sampled_from(EDGE_NUMBERS[:8]))] * draw(st.sampled_from([65, 1000, 5000]))
    elif op == "deep":
        parent[key] = MARK + str(draw(st.sampled_from([50, 500, 999, 5000])))


def render(data) -> bytes:
    out = yaml.dump(data, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper), sort_keys=False,
                    allow_unicode=True, width=10 ** 6)
    while MARK in out:                  # deep nesting, written as text (PyYAML's dumper would recurse)
        i = out.index(MARK)
        j = i + len(MARK)
        while j < len(out) and out[j].isdigit():
            j += 1
        depth = int(out[i + len(MARK):j])
        start = i - 1 if i > 0 and out[i - 1] in "'\"" else i
        end = j + 1 if j < len(out) and out[j] in "'\"" else j
        out = out[:start] + "[" * depth + "]" * depth + out[end:]
    return out.encode("utf-8")


def check_loads_or_one_line(path: Path) -> Study | InputError:
    try:
        study = load_study(path)
    except InputError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, repr(msg)
        return exc
    study.fingerprint()                 # the runner's first use of a valid study
    study.resolved()
    return study


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@FUZZ
@given(data=st.data())
def test_mutated_studies_load_or_fail_with_one_line(work, data):
    k = data.draw(st.integers(0, len(ORIGINALS) - 1))
    study = _copy(ORIGINALS[k])
    for _ in range(data.draw(st.integers(1, 3))):
        if isinstance(study, dict) and study:
            mutate(data.draw, study)
    p = work / STUDIES[k].name
    p.write_bytes(render(study))
    check_loads_or_one_line(p)


@settings(max_examples=400, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(k=st.integers(0, len(STUDIES) - 1), pos=st.floats(0.0, 1.0),
       junk=st.binary(min_size=1, max_size=6), cut=st.booleans())
def test_byte_level_damage_loads_or_fails_with_one_line(work, k, pos, junk, cut):
    """Bytes spliced in anywhere (invalid UTF-8, NUL, control characters) or the file cut short."""
    raw = STUDIES[k].read_bytes()
    i = int(pos * len(raw))
    damaged = raw[:i] if cut else raw[:i] + junk + raw[i:]
    p = work / f"bytes_{STUDIES[k].name}"
    p.write_bytes(damaged)
    check_loads_or_one_line(p)


def _refused_cases(n: int) -> list[bytes]:
    """n mutated studies the loader refuses, drawn reproducibly (one mutation kind after another)."""
    rng = random.Random(20261217)
    out, seen = [], set()
    kinds = ["delete", "replace", "rename", "deep", "bytes", "huge_list"]
    while len(out) < n:
        kind = kinds[len(out) % len(kinds)]
        k = rng.randrange(len(ORIGINALS))
        study = _copy(ORIGINALS[k])
        paths = [p for p in _paths(study) if p]
        path = rng.choice(paths)
        parent, key = _parent(study, path), path[-1]
        if kind == "delete":
            del parent[key]
        elif kind == "replace":
            parent[key] = rng.choice([math.nan, -1, "no_such_thing", [], {"x": 1}, 1e300])
        elif kind == "rename" and isinstance(key, str) and len(key) > 1:
            parent[key[1:]] = parent.pop(key)
        elif kind == "deep":
            parent[key] = MARK + "999"
        elif kind == "huge_list":
            parent[key] = [-1] * 100_000
        raw = render(study)
        if kind == "bytes":
            raw = raw[: len(raw) // 2] + b"\xff\xfe" + raw[len(raw) // 2:]
        if raw in seen:
            continue
        seen.add(raw)
        out.append((kind, raw))
    return out


def test_refused_mutations_through_the_console_script(tmp_path):
    """`herringbone run` on mutated studies the loader refuses: exit 2, one line naming the file, no
    traceback, and no results directory written."""
    tried = 0
    for i, (kind, raw) in enumerate(_refused_cases(24)):
        p = tmp_path / f"m{i}.yaml"
        p.write_bytes(raw)
        if not isinstance(check_loads_or_one_line(p), InputError):
            continue                                   # a mutation that left a valid study: not run here
        out = tmp_path / f"out{i}"
        proc = cli("run", p, "--out", out, "--no-report", timeout=120)
        assert proc.returncode == 2, (kind, proc.stderr)
        assert str(p) in one_line(proc.stderr), (kind, proc.stderr)
        assert not out.exists(), kind
        tried += 1
        if tried == 6:
            break
    assert tried == 6
