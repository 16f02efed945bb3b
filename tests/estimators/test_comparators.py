"""The comparators (Slotine-Li, augmented-state Kalman filter, IMM) adapt, and their options are checked."""

from __future__ import annotations

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.errors import ValidationError

NOISE_FREE = {"simulation.torque_noise": 0.0}


@pytest.fixture(scope="module")
def fig2(model):
    sc = mmbc_casadi.load_scenario(overrides={
        "controller.controllers": ["slotine-li", "akf", "imm", "smbc"], **NOISE_FREE})
    return mmbc_casadi.simulate(sc, model=model)


@pytest.mark.parametrize("name", ["slotine-li", "akf", "imm"])
def test_each_comparator_adapts_to_the_payload(fig2, name):
    m = fig2.metrics()["controllers"]
    assert abs(m[name]["payload_estimate_kg"]["final"] - 2.3) < 0.5
    assert m[name]["joints"][1]["rms_error_deg"] < m["smbc"]["joints"][1]["rms_error_deg"] / 3


def test_imm_probabilities_are_a_distribution(fig2):
    p = fig2.runs["imm"].probabilities
    assert p.shape[1] == 3 and np.all(np.isfinite(p)) and np.all(p >= 0)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-12)


def test_slotine_li_without_adaptation_keeps_its_estimate(model):
    overrides = {"controller.controllers": ["slotine-li"], "comparators.slotine_li_gain": 0.0,
                 "controller.initial_estimate_kg": 1.0}
    sc = mmbc_casadi.load_scenario(overrides=overrides)
    run = mmbc_casadi.simulate(sc, model=model).runs["slotine-li"]
    np.testing.assert_array_equal(run.payload_estimate, 1.0)


def test_the_augmented_filter_follows_a_drop(model):
    sc = mmbc_casadi.load_scenario(overrides={"controller.controllers": ["akf"], **NOISE_FREE,
                                              "payload.events": [{"time_s": 0.6, "mass_kg": 0.0}]})
    run = mmbc_casadi.simulate(sc, model=model).runs["akf"]
    assert run.payload_estimate[run.t < 0.6][-1] > 1.8  # it had the payload
    assert run.payload_estimate[np.searchsorted(run.t, 0.9)] < 0.5  # and lost it within 0.3 s of the drop


def test_comparators_run_in_the_python_engine(model):
    with pytest.raises(ValidationError, match=r"engine: .*slotine-li run in the python engine only"):
        mmbc_casadi.simulate(controller__controllers=["slotine-li"], engine="fused", model=model)


@pytest.mark.parametrize(("field", "value"), [("comparators.imm_stay_probability", 1.0),
                                               ("comparators.imm_stay_probability", 0.0),
                                               ("comparators.slotine_li_gain", -1.0),
                                               ("comparators.akf_prior_sd_kg", 0.0)])
def test_bad_comparator_options(field, value):
    with pytest.raises(ValidationError) as err:
        mmbc_casadi.load_scenario(overrides={field: value})
    assert err.value.field == field


def test_joint_two_alone_estimates_the_payload(model):
    """The paper's claim: the payload can be estimated from one joint (joint 2); joint 1 cannot see it."""
    m2 = mmbc_casadi.simulate(estimator__measured_joints=[2], model=model).metrics()["controllers"]
    m1 = mmbc_casadi.simulate(estimator__measured_joints=[1], model=model).metrics()["controllers"]
    assert m2["mmbc"]["payload_estimate_kg"]["lock_time_s"] is not None
    assert abs(m2["mmbc"]["payload_estimate_kg"]["final"] - 2.3) < 0.3
    assert m2["mmbc"]["joints"][1]["rms_error_deg"] < 1.5 * m2["smbc-informed"]["joints"][1]["rms_error_deg"]
    assert m1["mmbc"]["payload_estimate_kg"]["lock_time_s"] is None  # the waist does not feel the payload's weight


def test_a_finer_bank_estimates_between_the_coarse_hypotheses(model):
    sc = mmbc_casadi.load_scenario(overrides={"payload.mass_kg": 3.9, "controller.controllers": ["mmbc"],
                                              "estimator.bank_kg": [0.0, 1.25, 2.5, 3.75, 5.0]})
    m = mmbc_casadi.simulate(sc, model=model).metrics()["controllers"]["mmbc"]
    assert abs(m["payload_estimate_kg"]["final"] - 3.9) < 0.3 and m["payload_estimate_kg"]["lock_time_s"] < 0.4


def test_measured_joints_are_checked():
    for bad, field in (([0], "estimator.measured_joints[0]"), ([2, 2], "estimator.measured_joints"),
                       ([], "estimator.measured_joints")):
        with pytest.raises(ValidationError) as err:
            mmbc_casadi.load_scenario(overrides={"estimator.measured_joints": bad})
        assert err.value.field == field


@pytest.fixture(scope="module")
def offset_payload(model):
    """3.9 kg whose centre of mass sits 0.3 m beyond the wrist centre, along the forearm."""
    sc = mmbc_casadi.load_scenario(overrides={"payload.mass_kg": 3.9, "payload.offset_m": 0.3,
                                              "controller.controllers": ["mmbc", "mmbc-centroid", "smbc-informed"]})
    return mmbc_casadi.simulate(sc, model=model).metrics()["controllers"]


def test_mass_and_centroid_bank_identifies_both(offset_payload):
    c = offset_payload["mmbc-centroid"]
    assert abs(c["payload_estimate_kg"]["final"] - 3.9) < 0.3
    assert abs(c["offset_estimate_m"]["final"] - 0.3) < 0.05


def test_mass_alone_is_not_enough_for_an_offset_payload(offset_payload):
    rms = {k: v["joints"][1]["rms_error_deg"] for k, v in offset_payload.items()}
    assert rms["mmbc-centroid"] < 0.5 * rms["mmbc"]
    assert rms["mmbc-centroid"] < 1.5 * rms["smbc-informed"]
