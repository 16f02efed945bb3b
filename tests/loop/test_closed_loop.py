"""The closed loop against the behaviour the paper claims, and against discretisation theory."""

from __future__ import annotations

import math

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


def test_a_diverging_run_stops_with_a_clear_error(model):
    from helpers import runaway

    from mmbc_casadi.errors import SimulationError

    with pytest.raises(SimulationError, match=r"Runaway: the simulation diverged at t = 0\.[5-9]\d* s \("):
        mmbc_casadi.simulate(controller__controllers=[f"{runaway.__file__}:Runaway"], model=model)


def test_gains_unstable_at_the_sample_rate_are_refused_before_running(model):
    from mmbc_casadi.errors import ValidationError

    with pytest.raises(ValidationError, match=r"^controller\.natural_frequency_rad_s: 15 rad/s .* at 5 Hz makes the "
                       r"sampled loop unstable .*; at most 3\.5 rad/s"):
        mmbc_casadi.simulate(simulation__sample_rate_hz=5.0, controller__controllers=["smbc"], model=model)


@pytest.mark.parametrize("engine", ["python", "fused"])
def test_vm_backend_runs_the_same_loop(model, vm_model, engine):
    """Without a compiler the same scenario gives the same numbers (kernels in CasADi's VM), over a shorter move
    (the VM costs tens of microseconds a kernel call)."""
    sc = mmbc_casadi.load_scenario()
    sc["trajectory"]["duration_s"], sc["simulation"]["duration_s"] = 0.8, 0.9
    a = mmbc_casadi.simulate(sc, model=model, engine=engine)
    b = mmbc_casadi.simulate(sc, model=vm_model, engine=engine)
    for name in a.runs:
        np.testing.assert_allclose(b.runs[name].q, a.runs[name].q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.runs[name].payload_estimate, a.runs[name].payload_estimate, rtol=0, atol=1e-12)


def _resolved(**changes):
    """The full resolved scenario (all five tables, every key) with ``changes`` = {table: {key: value}}."""
    sc = mmbc_casadi.load_scenario()
    for table, kv in changes.items():
        sc[table] = {**sc[table], **kv}
    return sc


@pytest.mark.parametrize(("scenario", "field"), [
    (_resolved(estimator={"probability_floor": 0.9}), "estimator.probability_floor"),  # K = 3: the floor must be < 1/3
    (_resolved(estimator={"bank_kg": [2.5, 2.5, 2.5]}), "estimator.bank_kg"),
    (_resolved(simulation={"substeps": 0}), "simulation.substeps"),
    (_resolved(simulation={"torque_noise": math.nan}), "simulation.torque_noise"),
    ([1, 2], "scenario"),
    (5, "scenario"),
])
def test_every_mapping_and_every_value_given_to_simulate_is_validated(model, scenario, field):
    """A resolved dict (all five tables) is validated like a file; a non-scenario is a ValidationError."""
    with pytest.raises(ValidationError) as err:
        mmbc_casadi.simulate(scenario, model=model)
    assert err.value.field == field, str(err.value)


def test_partial_tables_take_their_defaults(model):
    result = mmbc_casadi.simulate({"payload": {"mass_kg": 1.0}, "simulation": {"duration_s": 1.0},
                                   "trajectory": {"duration_s": 0.9}, "controller": {"controllers": ["smbc"]}},
                                  model=model)
    assert result.scenario.estimator.bank_kg == (0.0, 2.5, 5.0) and len(result.runs["smbc"].t) == 143


@pytest.mark.parametrize(("kwargs", "field", "needle"), [
    ({"model": "puma560"}, "model", "expected a Model"),
    ({"engine": ["fused"]}, "engine", "allowed: auto, python, fused"),
    ({"simulation__duration_s": 0.003, "trajectory__duration_s": 0.002}, "simulation.duration_s",
     "shorter than one control period"),
    ({"simulation__duration_s": 1.003, "trajectory__duration_s": 0.9, "payload__events": [{"time_s": 1.002,
                                                                                            "mass_kg": 0.0}]},
     "payload.events[0].time_s", "after the last control sample (1 s at 142 Hz): it would never apply"),
    ({"controller__natural_frequency_rad_s": 200.0}, "controller.natural_frequency_rad_s",
     "makes the sampled loop unstable"),
    ({"controller__natural_frequency_rad_s": 446.0}, "controller.natural_frequency_rad_s", "at most 99.6 rad/s"),
])
def test_runs_that_would_be_wrong_are_refused_before_running(kwargs, field, needle):
    with pytest.raises(ValidationError) as err:
        mmbc_casadi.simulate(**kwargs)
    assert err.value.field == field and needle in str(err.value), str(err.value)


def test_the_pole_check_matches_the_runs():
    """Below the limit the design loop is stable and runs; every shipped frequency and rate is well inside."""
    from mmbc_casadi.sim.controller import max_stable_frequency, sampled_pole_radius

    dt = 1 / 142
    limit = max_stable_frequency(1.0, dt)
    assert sampled_pole_radius(0.99 * limit, 1.0, dt) < 1 < sampled_pole_radius(1.01 * limit, 1.0, dt)
    assert sampled_pole_radius(15.0, 1.0, dt) < 0.93  # the paper's design


def test_a_run_saturated_most_of_the_time_is_a_failed_run(model, monkeypatch):
    from mmbc_casadi.errors import SimulationError
    from mmbc_casadi.loop import closed_loop

    kw = {"controller__natural_frequency_rad_s": 99.0, "controller__controllers": ["smbc"]}  # near the pole limit
    sat = mmbc_casadi.simulate(model=model, **kw).runs["smbc"].saturated
    assert 0.2 * 285 < sat < 0.5 * 285  # saturated in a third of the samples: still a result
    assert mmbc_casadi.simulate(model=model, engine="python", **kw).runs["smbc"].saturated == sat  # both engines
    monkeypatch.setattr(closed_loop, "MAX_SATURATED_SHARE", 0.2)
    with pytest.raises(SimulationError, match=rf"^smbc: the torque saturated in {sat} of 285 samples \(more than "
                       r"20%\), the first at t = [\d.]+ s \(joint \d\)"):
        mmbc_casadi.simulate(model=model, **kw)


def test_a_model_of_another_arm_is_named_as_the_model(model):
    """simulate("fig2", model=<the UR5>) names ``model``, not the ``q`` the user never passed."""
    from mmbc_casadi.errors import ValidationError

    ur5 = mmbc_casadi.load_model("ur5")
    with pytest.raises(ValidationError, match=r"^model: the arm 'ur5' \(6 joints\) is not the scenario's model "
                                              r"'puma560' \(3 joints\)"):
        mmbc_casadi.simulate("fig2", model=ur5)
    with pytest.raises(ValidationError, match=r"^model: the arm 'ur5'"):
        mmbc_casadi.Controller.from_scenario(mmbc_casadi.parse_scenario("fig2"), model=ur5)


def test_a_payload_above_the_banks_top_hypothesis_is_warned(model):
    from mmbc_casadi.loop.closed_loop import BankRangeWarning

    with pytest.warns(BankRangeWarning, match=r"the payload reaches 8 kg, above the bank's top hypothesis 5 kg"):
        mmbc_casadi.simulate(model=model, payload__mass_kg=8.0, controller__controllers=["mmbc"],
                             simulation__duration_s=1.0, trajectory__duration_s=1.0, trajectory__end_deg=[10, -80, 80])


def test_a_move_whose_peak_torque_falls_between_samples_is_refused(model):
    """A move over about one period: its samples are at rest or nearly, its peak between them."""
    from mmbc_casadi.errors import ValidationError

    with pytest.raises(ValidationError, match=r"^trajectory: joint \d needs .* N m at t = 0\.00\d s .* above its "
                                              r"limit"):
        mmbc_casadi.simulate(model=model, trajectory__duration_s=1.0 / 142, trajectory__end_deg=[90, -90, 90],
                             simulation__duration_s=0.5)
