"""The closed loop against the behaviour the paper claims, and against discretisation theory."""

from __future__ import annotations

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.errors import ValidationError

IDEAL = {"simulation.torque_noise": 0.0, "simulation.quantization": False, "simulation.friction": False,
         "controller.controllers": ["smbc-informed"]}


def joint_rms(result, controller, joint=1):
    return result.metrics()["controllers"][controller]["joints"][joint]["rms_error_deg"]


@pytest.fixture(scope="module")
def fig2(model):
    return mmbc_casadi.simulate(mmbc_casadi.load_scenario(), model=model)


def test_informed_noise_free_loop_tracks_within_zoh_error(model):
    """With the true payload and no noise, only the zero-order hold remains: error ~ sample period."""
    errs = []
    for rate in (142.0, 284.0, 568.0):
        r = mmbc_casadi.simulate(mmbc_casadi.load_scenario(overrides={**IDEAL, "simulation.sample_rate_hz": rate}),
                                 model=model)
        errs.append([joint_rms(r, "smbc-informed", j) for j in range(3)])
    errs = np.array(errs)
    assert errs[0].max() < 0.1  # deg at 142 Hz
    ratios = errs[:-1] / errs[1:]
    assert np.all((ratios > 1.7) & (ratios < 2.3)), ratios  # first order in the sample period


def test_figure2_claims(fig2):
    m = fig2.metrics()["controllers"]
    mmbc, informed, smbc = (m[c]["joints"][1]["rms_error_deg"] for c in ("mmbc", "smbc-informed", "smbc"))
    assert mmbc <= 1.5 * informed
    assert mmbc <= 0.3 * smbc
    lock = m["mmbc"]["payload_estimate_kg"]["lock_time_s"]
    assert lock is not None and lock <= 0.4


def test_dropped_payload_is_followed(model):
    sc = mmbc_casadi.load_scenario(overrides={"payload.events": [{"time_s": 0.6, "mass_kg": 0.0}],
                                              "controller.fixed_estimate_kg": 2.3})
    r = mmbc_casadi.simulate(sc, model=model)
    run = r.runs["mmbc"]
    ev = r.metrics()["controllers"]["mmbc"]["events"][0]
    assert ev["recovery_time_s"] is not None and ev["recovery_time_s"] <= 0.3
    np.testing.assert_array_equal(r.runs["smbc-informed"].payload_estimate, run.payload_true)
    assert run.payload_true[run.t < 0.6].min() == 2.3 and run.payload_true[run.t >= 0.6].max() == 0.0


def test_runs_are_seeded_and_reproducible(model):
    sc = mmbc_casadi.load_scenario(overrides={"controller.controllers": ["mmbc"]})
    a = mmbc_casadi.simulate(sc, model=model).runs["mmbc"]
    b = mmbc_casadi.simulate(sc, model=model).runs["mmbc"]
    c = mmbc_casadi.simulate(mmbc_casadi.load_scenario(overrides={"controller.controllers": ["mmbc"],
                                                                  "simulation.seed": 7}), model=model).runs["mmbc"]
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.payload_estimate, b.payload_estimate)
    assert not np.array_equal(a.q, c.q)


def test_substeps_other_than_the_fused_kernel(model):
    base = mmbc_casadi.load_scenario(overrides={**IDEAL})
    r10 = mmbc_casadi.simulate(base, model=model).runs["smbc-informed"]
    r20 = mmbc_casadi.simulate(mmbc_casadi.load_scenario(overrides={**IDEAL, "simulation.substeps": 20}),
                               model=model).runs["smbc-informed"]
    assert np.max(np.abs(r10.q - r20.q)) < 1e-7  # RK4 converged: sub-stepping changes nothing visible


def test_python_api_returns_arrays_and_metrics(fig2):
    run = fig2.runs["mmbc"]
    n = len(run.t)
    assert run.q.shape == (n, 3) and run.error.shape == (n, 3) and run.probabilities.shape == (n, 3)
    assert fig2.runs["smbc"].probabilities is None
    m = fig2.metrics()
    assert set(m["controllers"]) == {"mmbc", "smbc", "smbc-informed"}
    assert m["scenario"]["payload"]["mass_kg"] == 2.3
    assert len(m["controllers"]["mmbc"]["joints"]) == 3


def test_keyword_overrides(model):
    r = mmbc_casadi.simulate(payload__mass_kg=1.0, controller__controllers=["smbc"], model=model)
    assert r.scenario.payload.mass_kg == 1.0 and list(r.runs) == ["smbc"]


def test_infeasible_trajectory_is_rejected_before_running(model):
    with pytest.raises(ValidationError, match=r"trajectory: joint \d needs .* N m .* above its limit"):
        mmbc_casadi.simulate(trajectory__duration_s=0.3, simulation__duration_s=1.0, model=model)


def test_diverging_gains_stop_with_a_clear_error(model):
    from mmbc_casadi.errors import SimulationError

    with pytest.raises(SimulationError, match=r"diverged at t = [\d.]+ s"):
        mmbc_casadi.simulate(simulation__sample_rate_hz=5.0, controller__controllers=["smbc"], model=model)


@pytest.mark.parametrize("engine", ["python", "fused"])
def test_vm_backend_runs_the_same_loop(model, vm_model, engine):
    """Without a compiler the same scenario gives the same numbers (kernels in CasADi's VM)."""
    sc = mmbc_casadi.load_scenario()
    a = mmbc_casadi.simulate(sc, model=model, engine=engine)
    b = mmbc_casadi.simulate(sc, model=vm_model, engine=engine)
    for name in a.runs:
        np.testing.assert_allclose(b.runs[name].q, a.runs[name].q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.runs[name].payload_estimate, a.runs[name].payload_estimate, rtol=0, atol=1e-12)
