"""Spur stiffness jumps in the translational model: its steps are split at the jumps too (docs/model.md
(5.21)), in the ensemble kernel, the numpy reference and the shooting kernel.

The jumps are instants of the mesh period, the same whether the centres float or not; a sub-step between
two of them sees one stiffness plateau of each half-mesh, so RK4 keeps its fourth order, and the Kv peaks
include the one-sided forces of both flanks (8.10) at the jumps.
"""

from __future__ import annotations

import numpy as np
import pytest
from orbit_helpers import monodromy_and_differences

from herringbone.integrate.ensemble import kernel_shape_of, run_batch
from herringbone.integrate.reference import simulate_reference
from herringbone.model.translational import assemble_translational
from herringbone.orbits.shooting import ShootingBatch, shoot
from herringbone.parameters.loading import load_gearset
from herringbone.parameters.run_settings import RunSettings

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def spur_pair_tr():
    """The spur pair on its bearings (docs/model.md section 8)."""
    return load_gearset("pair_spur").replace(model="translational", speed_rpm=6000.0)


def test_translational_spur_shapes_split_their_steps(spur_pair_tr):
    """The kernel shape of a translational spur set asks for split steps, as the rotational one does."""
    shape = kernel_shape_of(assemble_translational(spur_pair_tr), n_terms=4, harmonics=1, subharmonics=1,
                            precision="f64", lyapunov=False)
    assert shape.translational and shape.split_jumps


def test_split_steps_keep_rk4_fourth_order_in_the_translational_model(spur_pair_tr):
    """The end state of the floating pair after 36 mesh periods from rest: halving the step divides its
    error (against 2048 steps) by about 16; unsplit steps across the jumps are first order there."""
    ends = {}
    for S in (64, 128, 256, 2048):
        b = run_batch([spur_pair_tr], RunSettings(steps_per_period=S, transient_periods=24, record_periods=12,
                                                  initial_state="zero"))
        ends[S] = np.concatenate([b.final_q_m[0], b.final_qd_m_s[0] / b.models[0].omega_m])
    err = {S: np.abs(ends[S] - ends[2048]).max() for S in (64, 128, 256)}
    assert err[64] / err[128] > 12.0 and err[128] / err[256] > 12.0, err


@pytest.mark.parametrize("case", ["pair_impacts", "planetary_pin_error_te"])
def test_translational_ensemble_equals_the_numpy_reference_at_equal_split_steps(case, spur_pair_tr):
    """Kernel and reference take the same sub-steps and the same one-sided two-flank forces at the
    jumps: equal peaks, back-side peaks, regime and dynamic load sharing at equal steps, with impacts
    (the pair at 14 000 r/min with 5 um TE) and on the spur planetary set with a pin error and TE."""
    if case == "pair_impacts":
        gs = spur_pair_tr.replace(speed_rpm=14000.0, te_amplitude_um=5.0)
        st = RunSettings(steps_per_period=64, transient_periods=30, record_periods=12)
    else:
        gs = load_gearset("paper2016").replace(helix_angle_deg=0.0, speed_rpm=6000.0, model="translational",
                                               planet_pin_error_tangential_um=(20.0, 0.0, 0.0),
                                               te_amplitude_um=2.0)
        st = RunSettings(steps_per_period=48, transient_periods=8, record_periods=8)
    ens = run_batch([gs], st)
    ref = simulate_reference(gs, st)
    for key in ("kv_max", "kv_min", "kv_back_max", "dpp_um"):
        a, b = ens.per_mesh[key][0], ref.per_mesh[key]
        assert np.allclose(a, b, rtol=1e-9, atol=1e-9), (key, a, b)
    row = ens.rows()[0]
    assert row["regime"] == ref.row["regime"]
    if case == "pair_impacts":
        assert ref.row["regime"] != "no_impact"
    else:
        for key in ("k_gamma_dyn_sp", "k_gamma_dyn_rp"):
            assert abs(row[key] - ref.row[key]) < 1e-9 and row[key] > 1.05, (key, row[key], ref.row[key])


def test_translational_shooting_on_a_spur_pair_matches_brute_force_and_its_monodromy(spur_pair_tr):
    """Shooting restarts at the jumps in the translational model too: the orbit's peaks equal a settled
    ensemble run's at equal steps, and the monodromy equals central differences of the period map."""
    st = RunSettings(steps_per_period=77, transient_periods=600, record_periods=12)
    brute = run_batch([spur_pair_tr], st)
    res = shoot([spur_pair_tr], 1, settings=st)
    assert res.converged[0]
    assert abs(res.kv_max[0].max() - brute.per_mesh["kv_max"][0].max()) < 1e-7
    assert abs(res.kv_min[0].min() - brute.per_mesh["kv_min"][0].min()) < 1e-7
    mono, fd = monodromy_and_differences(ShootingBatch([spur_pair_tr], st), res.u[0])
    assert np.abs(fd - mono).max() < 1e-6 * np.abs(mono).max()
