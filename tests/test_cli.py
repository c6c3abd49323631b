"""The command line (issue 2, README): ``inspect --json`` carries the stable keys and the full parameter set,
``modes --json`` the labelled modes, ``stiffness --out`` writes the CSV and the PNG, ``--set`` overrides.
Every test runs the installed console script in a subprocess."""

from __future__ import annotations

import csv
import json
import math
import subprocess

import numpy as np
import pytest
from conftest import herringbone_exe

pytestmark = pytest.mark.slow

SECTION7_GEARSET = (
    "topology", "halves", "n_planets", "planet_angles_deg", "z_sun", "z_planet", "z_ring", "module_mm",
    "pressure_angle_deg", "helix_angle_deg", "face_width_mm", "addendum_coef", "k_mean_sp_gn_m",
    "k_mean_rp_gn_m", "twist_stiffness_sun_nm_rad", "twist_stiffness_planet_nm_rad", "inertia_sun_kgm2",
    "inertia_planet_kgm2", "inertia_carrier_kgm2", "mass_planet_kg", "damping_ratio_mesh",
    "damping_ratio_twist", "mesh_damping", "backlash_um", "torque_nm", "speed_rpm", "te_amplitude_um",
    "te_phase_deg", "waveform", "sinusoid_ratio_sp", "sinusoid_ratio_rp", "sinusoid_phase", "stagger",
    "gamma_rs",
    # run settings
    "initial_state", "transient_periods", "record_periods", "steps_per_period", "period_tol",
    # pair topology names
    "z_pinion", "z_gear", "inertia_pinion_kgm2", "inertia_gear_kgm2", "k_mean_gn_m",
    "twist_stiffness_pinion_nm_rad", "twist_stiffness_gear_nm_rad",
)
STABLE_KEYS = ("eps_alpha_sp", "eps_alpha_rp", "eps_beta", "beta_b_deg", "beta0_deg_sp", "beta0_deg_rp",
               "beta0_paper_deg_sp", "beta0_paper_deg_rp", "case_sp", "case_rp", "phase_sp", "phase_rp",
               "gamma_rs", "k_mean_sp_gn_m", "k_peak_sp_gn_m", "k_mean_rp_gn_m", "k_peak_rp_gn_m", "dof",
               "parameters")


def run(*args, check=True):
    p = subprocess.run([herringbone_exe(), *args], capture_output=True, text=True, timeout=120)
    if check:
        assert p.returncode == 0, p.stderr
    return p


@pytest.fixture(scope="module")
def inspect_paper():
    return json.loads(run("inspect", "paper2016", "--json").stdout)


def test_inspect_json_has_stable_keys(inspect_paper):
    """inspect --json contains every stable key of README / issue 2, with phases as lists (one per planet)."""
    d = inspect_paper
    for key in STABLE_KEYS:
        assert key in d, key
    assert isinstance(d["phase_sp"], list) and len(d["phase_sp"]) == 3
    assert isinstance(d["phase_rp"], list) and len(d["phase_rp"]) == 3
    assert d["case_sp"] in (1, 2, 3) and d["case_rp"] in (1, 2, 3)
    assert d["dof"] == 8


def test_inspect_json_parameters_cover_section7(inspect_paper):
    """inspect --json includes the full resolved parameter set under 'parameters': every gear-set and run
    name of docs/model.md section 7 (null where it does not apply to the topology)."""
    params = inspect_paper["parameters"]
    for name in SECTION7_GEARSET:
        assert name in params, name
    assert params["z_sun"] == 23 and params["z_pinion"] is None
    assert params["helix_angle_deg"] == 16.0
    # run settings resolved for this set: at least 200 mesh periods of transient, 48 recorded, and steps
    # per period from the highest natural frequency (docs/model.md (5.1))
    assert params["initial_state"] == "static"
    assert params["record_periods"] == 48 and params["transient_periods"] >= 200
    assert params["steps_per_period"] >= 64 and params["period_tol"] == 1e-6


def test_inspect_json_values(inspect_paper):
    """The JSON numbers are the paper set's: eps_beta = B sin(beta)/(pi m_n), phases (0, 2/3, 1/3), TW
    peaks 0.407/0.498 GN/m, R-P phases = gamma_r + gamma_rs."""
    d = inspect_paper
    assert d["eps_beta"] == pytest.approx(20 * math.sin(math.radians(16)) / (math.pi * 4.70), rel=1e-12)
    np.testing.assert_allclose(d["phase_sp"], [0, 2 / 3, 1 / 3], atol=1e-12)
    diff = np.mod(np.array(d["phase_rp"]) - d["gamma_rs"] - np.array([0, 2 / 3, 1 / 3]), 1.0)
    assert np.all(np.minimum(diff, 1.0 - diff) < 1e-9)
    assert d["k_mean_sp_gn_m"] == pytest.approx(0.32) and d["k_mean_rp_gn_m"] == pytest.approx(0.45)
    assert d["k_peak_sp_gn_m"] == pytest.approx(0.407, abs=1e-3)
    assert d["k_peak_rp_gn_m"] == pytest.approx(0.498, abs=1e-3)
    assert d["beta0_paper_deg_sp"] == pytest.approx(48.5, abs=0.05)


def test_inspect_pair_keys():
    """For the pair topology the per-kind keys have no suffix (eps_alpha, case, phase, k_mean_gn_m)."""
    d = json.loads(run("inspect", "pair_helical", "--json").stdout)
    for key in ("eps_alpha", "eps_beta", "beta0_deg", "case", "phase", "k_mean_gn_m", "k_peak_gn_m", "dof"):
        assert key in d, key
    assert d["dof"] == 3
    assert d["parameters"]["topology"] == "pair"


def test_set_overrides(tmp_path):
    """--set key=value overrides parameters (numbers, strings, lists) and the derived values follow;
    the same works on a YAML file of parameters."""
    d = json.loads(run("inspect", "paper2016", "--json", "--set", "helix_angle_deg=25",
                       "--set", "backlash_um=5", "--set", "waveform=sinusoid", "--set", "halves=1").stdout)
    p = d["parameters"]
    assert p["helix_angle_deg"] == 25.0 and p["backlash_um"] == 5.0 and p["waveform"] == "sinusoid"
    assert p["halves"] == 1
    assert d["eps_beta"] == pytest.approx(20 * math.sin(math.radians(25)) / (math.pi * 4.70), rel=1e-12)
    assert d["dof"] == 4
    # a YAML file with the preset's content and one override on the command line
    from importlib import resources

    text = (resources.files("herringbone.parameters") / "presets" / "paper2016.yaml").read_text()
    f = tmp_path / "mine.yaml"
    f.write_text(text)
    d2 = json.loads(run("inspect", str(f), "--json", "--set", "gamma_rs=0.25",
                        "--set", "planet_angles_deg=[0, 90, 210]").stdout)
    assert d2["gamma_rs"] == pytest.approx(0.25)
    assert d2["parameters"]["planet_angles_deg"] == [0.0, 90.0, 210.0]


def test_inspect_human_readable():
    """Without --json inspect prints tables naming the derived quantities and the DOF note."""
    out = run("inspect", "paper2016").stdout
    for word in ("eps_alpha_sp", "beta0_deg_rp", "case_sp", "vibratory DOF"):
        assert word in out


def test_modes_json():
    """modes --json gives a list of {frequency_hz, kind, family, multiplicity}; multiplicities add up to the
    DOF (2N + 2 = 8), planet groups have multiplicity N - 1 = 2, and the Campbell table is included."""
    d = json.loads(run("modes", "paper2016", "--json").stdout)
    modes = d["modes"]
    assert isinstance(modes, list) and modes
    for m in modes:
        for key in ("frequency_hz", "kind", "family", "multiplicity"):
            assert key in m
        assert m["kind"] in ("rotational", "planet")
        assert m["family"] in ("in_phase", "twist")
        assert m["frequency_hz"] > 0
        assert m["multiplicity"] == (2 if m["kind"] == "planet" else 1)
    assert sum(m["multiplicity"] for m in modes) == d["dof"] == 8
    f = [m["frequency_hz"] for m in modes]
    assert f == sorted(f)
    camp = d["campbell"]
    assert len(camp) == 4 * len(modes)
    for c in camp:
        for key in ("frequency_hz", "kind", "family", "harmonic", "speed_rpm", "excited"):
            assert key in c


def test_modes_human_readable():
    """modes without --json prints the mode table and the Campbell table."""
    out = run("modes", "paper2016").stdout
    assert "Campbell" in out and "planet" in out and "rotational" in out


def test_stiffness_writes_csv_and_png(tmp_path):
    """stiffness --out DIR writes stiffness.csv with columns t_s, t_mesh_periods, tw_<mesh>_gn_m and
    sw_<mesh>_gn_m for all 12 half-meshes over the requested periods, and a PNG; the TW columns average
    to k_m over whole periods and the time axis follows --speed-rpm."""
    out = tmp_path / "st"
    run("stiffness", "paper2016", "--out", str(out), "--speed-rpm", "3000", "--periods", "2", "--samples", "200")
    csv_path, png = out / "stiffness.csv", out / "stiffness.png"
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with csv_path.open() as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    meshes = [f"{k}{i}{s}" for k in ("sp", "rp") for i in (1, 2, 3) for s in ("L", "R")]
    assert header == ["t_s", "t_mesh_periods"] + [f"tw_{m}_gn_m" for m in meshes] + [f"sw_{m}_gn_m" for m in meshes]
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (2 * 200 + 1, 2 + 24)
    per_rpm = 23 * 109 / 132 / 60.0
    T_m = 1.0 / (per_rpm * 3000.0)
    np.testing.assert_allclose(data[:, 0], data[:, 1] * T_m, rtol=1e-5, atol=1e-12)
    assert data[-1, 1] == pytest.approx(2.0)
    tw = data[:-1, 2:14]
    sw = data[:-1, 14:26]
    np.testing.assert_allclose(tw[:, :6].mean(axis=0), 0.32, atol=2e-4)
    np.testing.assert_allclose(tw[:, 6:].mean(axis=0), 0.45, atol=2e-4)
    np.testing.assert_allclose(sw[:, :6].mean(axis=0), 0.32, atol=2e-4)
    assert tw[:, 0].max() == pytest.approx(0.407, abs=1e-3)


def test_stiffness_json_reports_files(tmp_path):
    """stiffness --json names the CSV and PNG it wrote and the mesh period."""
    out = tmp_path / "s2"
    d = json.loads(run("stiffness", "pair_spur", "--out", str(out), "--json").stdout)
    assert d["meshes"] == ["L"]
    assert (out / "stiffness.csv").exists() and (out / "stiffness.png").exists()
    assert d["mesh_period_s"] == pytest.approx(60.0 / (25 * 6000.0), rel=1e-12)
