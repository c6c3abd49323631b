"""Invalid gear sets and inputs (issue 2): each case runs the real console script in a subprocess and must
exit with status 2, print exactly one line on stderr, no traceback, and name the offending field or key."""

from __future__ import annotations

import subprocess
from importlib import resources

import pytest
from conftest import herringbone_exe

pytestmark = pytest.mark.slow


def _preset_text(name="paper2016"):
    return (resources.files("herringbone.parameters") / "presets" / f"{name}.yaml").read_text()


def _yaml_syntax_error(tmp_path):
    f = tmp_path / "broken.yaml"
    f.write_text("z_sun: 23\nz_planet: 43\nz_ring: [109\nmodule_mm: 4.7\n")
    return ["inspect", str(f)], ("broken.yaml", "invalid YAML")


def _yaml_missing_required(tmp_path):
    text = "\n".join(l for l in _preset_text().splitlines() if not l.startswith("z_sun:"))
    f = tmp_path / "missing.yaml"
    f.write_text(text + "\n")
    return ["inspect", str(f)], ("missing.yaml", "z_sun", "missing")


def _yaml_unknown_key_line(tmp_path):
    lines = _preset_text().splitlines()
    lines.append("helix_angel_deg: 12")
    f = tmp_path / "typo.yaml"
    f.write_text("\n".join(lines) + "\n")
    return ["inspect", str(f)], (f"typo.yaml:{len(lines)}", "helix_angel_deg", "did you mean 'helix_angle_deg'")


# (id, argv or builder, substrings the single stderr line must contain)
CASES = [
    ("non_concentric", ["inspect", "paper2016", "--set", "z_ring=110"], ("z_ring", "concentric")),
    ("not_equally_spaced", ["inspect", "paper2016", "--set", "n_planets=5"], ("n_planets", "equally spaced")),
    ("beta_90", ["inspect", "paper2016", "--set", "helix_angle_deg=90"], ("helix_angle_deg", "< 90")),
    ("beta_negative", ["inspect", "paper2016", "--set", "helix_angle_deg=-1"], ("helix_angle_deg", ">= 0")),
    ("negative_backlash", ["inspect", "paper2016", "--set", "backlash_um=-1"], ("backlash_um",)),
    ("contact_ratio_below_1", ["inspect", "paper2016", "--set", "addendum_coef=0.3"],
     ("addendum_coef", "contact ratio")),
    ("contact_ratio_below_1_spur_pair", ["inspect", "pair_spur", "--set", "addendum_coef=0.4"],
     ("addendum_coef", "eps_alpha")),
    ("unknown_preset", ["inspect", "paper2061"], ("paper2061", "did you mean 'paper2016'")),
    ("unknown_key", ["inspect", "paper2016", "--set", "helix_angle=20"],
     ("helix_angle", "did you mean 'helix_angle_deg'")),
    ("wrong_type_int", ["inspect", "paper2016", "--set", "z_sun=abc"], ("z_sun", "integer")),
    ("wrong_type_fractional_int", ["inspect", "paper2016", "--set", "n_planets=2.5"], ("n_planets", "integer")),
    ("wrong_type_number", ["modes", "paper2016", "--set", "torque_nm=lots"], ("torque_nm", "number")),
    ("wrong_choice", ["inspect", "paper2016", "--set", "waveform=square"], ("waveform", "trapezoid")),
    ("yaml_syntax_error", _yaml_syntax_error, ()),
    ("missing_required", _yaml_missing_required, ()),
    ("unknown_key_in_yaml_with_line", _yaml_unknown_key_line, ()),
    ("other_topology_parameter", ["inspect", "paper2016", "--set", "z_pinion=20"], ("z_pinion", "topology")),
    ("other_topology_parameter_pair", ["inspect", "pair_spur", "--set", "z_sun=20"], ("z_sun", "topology")),
    ("planet_angles_violate_assembly", ["inspect", "paper2016", "--set", "planet_angles_deg=[0, 100, 240]"],
     ("planet_angles_deg[1]", "assembled")),
    ("planets_collide", ["inspect", "paper2016", "--set", "n_planets=6"], ("n_planets", "collide")),
    ("stagger_single_helical", ["inspect", "paper2016", "--set", "halves=1", "--set", "stagger=0.5"],
     ("stagger",)),
    ("missing_file", ["inspect", "no_such_dir/set.yaml"], ("no_such_dir/set.yaml", "not found")),
    ("stiffness_bad_override", ["stiffness", "paper2016", "--set", "face_width_mm=0"], ("face_width_mm",)),
]


@pytest.mark.parametrize("case_id,spec,expect", CASES, ids=[c[0] for c in CASES])
def test_invalid_input_exits_2_with_one_line(tmp_path, case_id, spec, expect):
    """Bad input exits 2 with one line on stderr naming the field or key (and the file:line for YAML),
    with no Python traceback and nothing on stdout."""
    if callable(spec):
        argv, expect = spec(tmp_path)
    else:
        argv = spec
    if argv[0] == "stiffness":
        argv = argv + ["--out", str(tmp_path / "out")]
    p = subprocess.run([herringbone_exe(), *argv], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.splitlines()
    assert len(lines) == 1, p.stderr
    line = lines[0]
    assert "Traceback" not in p.stderr
    assert p.stdout == ""
    for s in expect:
        assert s in line, (s, line)


def test_yaml_syntax_error_reports_line_number(tmp_path):
    """A YAML syntax error names the file and the line of the problem (here the unclosed list of line 3,
    which the parser reports at the line where it notices it, line 4)."""
    f = tmp_path / "broken.yaml"
    f.write_text("z_sun: 23\nz_planet: 43\nz_ring: [109\nmodule_mm: 4.7\n")
    p = subprocess.run([herringbone_exe(), "inspect", str(f)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2
    line = p.stderr.strip()
    import re

    m = re.search(r"broken\.yaml:(\d+)", line)
    assert m, line
    assert int(m.group(1)) in (3, 4)
