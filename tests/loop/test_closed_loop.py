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


def test_quantized_measurements_are_whole_counts(model):
    from mmbc_casadi.sim.plant import Plant

    plant = Plant(model, np.radians([0.0, -135.0, 135.0]) + 1e-5, 1 / 142, 10, True, 0.0, True,
                  np.random.default_rng(0), steps=1)
    counts = plant.measure() / model.params.quantum
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.all(np.abs(plant.measure() - plant.q) <= model.params.quantum / 2 + 1e-15)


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
    assert r.scenario["payload"]["mass_kg"] == 1.0 and list(r.runs) == ["smbc"]


def test_infeasible_trajectory_is_rejected_before_running(model):
    with pytest.raises(ValidationError, match=r"trajectory: joint \d needs .* N m .* above its limit"):
        mmbc_casadi.simulate(trajectory__duration_s=0.3, simulation__duration_s=1.0, model=model)


def test_diverging_gains_stop_with_a_clear_error(model):
    from mmbc_casadi.errors import SimulationError

    with pytest.raises(SimulationError, match=r"diverged at t = [\d.]+ s"):
        mmbc_casadi.simulate(simulation__sample_rate_hz=5.0, controller__controllers=["smbc"], model=model)


@pytest.mark.parametrize("overrides", [
    {},
    {"payload.events": [{"time_s": 0.6, "mass_kg": 0.0}]},
    {"estimator.estimate": "mean", "estimator.forcing": False},
    {"estimator.bank_kg": [0.0, 1.25, 2.5, 3.75, 5.0], "payload.mass_kg": 3.9},
], ids=["fig2", "fig4", "mean-no-forcing", "K5"])
def test_fused_engine_equals_the_python_loop(model, overrides):
    sc = mmbc_casadi.load_scenario(overrides=overrides)
    python = mmbc_casadi.simulate(sc, model=model, engine="python")
    fused = mmbc_casadi.simulate(sc, model=model, engine="fused")
    for name, a in python.runs.items():
        b = fused.runs[name]
        np.testing.assert_allclose(b.payload_estimate, a.payload_estimate, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.error, a.error, rtol=0, atol=1e-9)
        np.testing.assert_allclose(b.tau, a.tau, rtol=0, atol=1e-9)
        assert a.saturated == b.saturated
    np.testing.assert_allclose(fused.runs["mmbc"].probabilities, python.runs["mmbc"].probabilities, rtol=0, atol=1e-9)



def test_fused_engine_refuses_other_estimators(model):
    with pytest.raises(ValidationError, match="engine: 'fused' runs the default estimator configuration only"):
        mmbc_casadi.simulate(estimator__estimate="mean", estimator__reading="incremental",
                             estimator__direction="paper", engine="fused", model=model)
    with pytest.raises(ValidationError, match="engine: got 'gpu'"):
        mmbc_casadi.simulate(engine="gpu", model=model)


def test_c_closed_loop_example_equals_python(model):
    """codegen/closed_loop_example.c runs the loop in C alone; it must agree with the Python loop."""
    from mmbc_casadi.studies import bench
    out = bench.run_c_example(model)
    m = mmbc_casadi.simulate(bench.example_scenario(), model=model).metrics()["controllers"]["mmbc"]
    assert out["payload_estimate_final"] == pytest.approx(m["payload_estimate_kg"]["final"], abs=1e-9)
    assert out["rms_e2_deg"] == pytest.approx(m["joints"][1]["rms_error_deg"], abs=1e-9)
    assert out["lock_time_s"] == pytest.approx(m["payload_estimate_kg"]["lock_time_s"], abs=1e-12)


@pytest.mark.parametrize("engine", ["python", "fused"])
def test_vm_backend_runs_the_same_loop(model, vm_model, engine):
    """Without a compiler the same scenario gives the same numbers (kernels in CasADi's VM)."""
    sc = mmbc_casadi.load_scenario()
    a = mmbc_casadi.simulate(sc, model=model, engine=engine)
    b = mmbc_casadi.simulate(sc, model=vm_model, engine=engine)
    for name in a.runs:
        np.testing.assert_allclose(b.runs[name].q, a.runs[name].q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.runs[name].payload_estimate, a.runs[name].payload_estimate, rtol=0, atol=1e-12)
