"""The comparators (Slotine-Li, augmented-state Kalman filter, IMM) adapt to the payload in closed loop."""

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
