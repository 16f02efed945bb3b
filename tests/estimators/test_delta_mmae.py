"""The Delta-MMAE bank: probabilities, floor, numerics, readings; its claims in closed loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.estimators import Sample
from mmbc_casadi.estimators.delta_mmae import DeltaMMAE
from mmbc_casadi.sim.controller import design_gains

Q0 = np.radians([0.0, -135.0, 135.0])


def make_bank(model, **kw):
    gains = design_gains(model, [Q0], 15.0, 1.0)
    args = {"bank_kg": [0.0, 2.5, 5.0], "probability_floor": 1e-3, "reading": "absolute", "direction": "none",
            "forcing": True, "process_noise": 0.5, "dt": 1 / 142, "friction": True, "initial_estimate": 0.0,
            "model_payload": "estimate", "estimate": "mean"}
    args.update(kw)
    return DeltaMMAE(model=model, gains=gains, **args)


@pytest.mark.parametrize("estimate", ["mean", "interpolated"])
def test_probabilities_survive_extreme_residuals(model, estimate):
    bank = make_bank(model, estimate=estimate)
    rng = np.random.default_rng(0)
    at_rest = sample(model, 0.0, np.zeros(3), model.gravity(Q0, 2.3))
    steps = 10_000
    probabilities, estimates = np.empty((steps, 3)), np.empty(steps)
    for i in range(steps):
        z = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-6, 1, 3)  # up to 10 rad of "error"
        estimates[i] = bank.update(dataclasses.replace(at_rest, t=i / 142, z=z))
        probabilities[i] = bank.probabilities
    assert np.all(np.isfinite(probabilities)) and np.all(np.isfinite(estimates))
    assert np.abs(probabilities.sum(axis=1) - 1.0).max() < 1e-12
    assert probabilities.min() >= 1e-3 / (1 + 3 * 1e-3)  # the floor holds: no hypothesis is locked out
    assert estimates.min() >= 0.0 and estimates.max() <= 5.0
    assert np.all(np.isfinite(bank.P)) and np.allclose(bank.P, np.transpose(bank.P, (0, 2, 1)), atol=0)


def test_hypotheses_by_reading(model):
    absolute = make_bank(model, initial_estimate=1.0)
    pay, mismatch = absolute.hypotheses()
    np.testing.assert_array_equal(pay, [0.0, 2.5, 5.0])
    np.testing.assert_array_equal(mismatch, [-1.0, 1.5, 4.0])
    incremental = make_bank(model, reading="incremental", direction="paper", initial_estimate=1.0, forcing=False)
    pay, mismatch = incremental.hypotheses()
    np.testing.assert_array_equal(pay, [1.0, 3.5, 6.0])
    np.testing.assert_array_equal(mismatch, 0.0)


def test_joint_two_alone_estimates_the_payload(model):
    """The paper's claim: the payload can be estimated from one joint (joint 2); joint 1 barely sees it (not its
    weight, only its inertia while the waist accelerates): it locks, if at all, only near the end of the move."""
    m2 = mmbc_casadi.simulate(estimator__measured_joints=[2], model=model).metrics()["controllers"]
    m1 = mmbc_casadi.simulate(estimator__measured_joints=[1], model=model).metrics()["controllers"]
    assert m2["mmbc"]["payload_estimate_kg"]["lock_time_s"] is not None
    assert abs(m2["mmbc"]["payload_estimate_kg"]["final"] - 2.3) < 0.3
    assert m2["mmbc"]["joints"][1]["rms_error_deg"] < 1.5 * m2["smbc-informed"]["joints"][1]["rms_error_deg"]
    lock_1 = m1["mmbc"]["payload_estimate_kg"]["lock_time_s"]
    assert lock_1 is None or lock_1 > 10 * m2["mmbc"]["payload_estimate_kg"]["lock_time_s"]


def test_a_finer_bank_estimates_between_the_coarse_hypotheses(model):
    sc = mmbc_casadi.load_scenario(overrides={"payload.mass_kg": 3.9, "controller.controllers": ["mmbc"],
                                              "estimator.bank_kg": [0.0, 1.25, 2.5, 3.75, 5.0]})
    m = mmbc_casadi.simulate(sc, model=model).metrics()["controllers"]["mmbc"]
    assert abs(m["payload_estimate_kg"]["final"] - 3.9) < 0.3 and m["payload_estimate_kg"]["lock_time_s"] < 0.4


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


def sample(model, t, z, tau):
    """A sample at ``t`` with error ``z``, the arm at rest at Q0 under ``tau`` over the last period (and desired
    there: the desired terms, as the loop precomputes them, the same at both samples)."""
    (yp,), (tau0,) = model.along("desired_terms", q_des=Q0, qd_des=np.zeros(3), qdd_des=np.zeros(3), friction=True)
    return Sample(t=t, z=np.asarray(z, dtype=float), q=Q0, qd=np.zeros(3), tau=tau, qdd_des=np.zeros(3), q_des=Q0,
                  qd_des=np.zeros(3), yp_des=yp, tau_des0=tau0, yp_des_next=yp, tau_des0_next=tau0)


def windowed_oracle(sums, memories, maha, fit, bank, gamma):
    """The windowed estimate written out in numpy: decay, vertices, intervals, the longest consistent window."""
    sums = memories[None, :] * sums - 0.5 * maha[:, None]
    lo_b, hi_b = bank.min(), bank.max()
    low, high, chosen, estimate = -np.inf, np.inf, 0, None
    for w in range(sums.shape[1]):
        c2, c1 = fit[0] @ sums[:, w], fit[1] @ sums[:, w]
        a = min(max(-c1 / (2 * c2), lo_b), hi_b)
        half = gamma / np.sqrt(-2 * c2)
        low, high = max(low, a - half), min(high, a + half)
        if low > high:
            break
        chosen, estimate = w, a
    sums[:, chosen + 1:] = sums[:, [chosen]]
    return estimate, chosen, sums


def test_windowed_estimate_equals_its_hand_computation_and_follows_a_change(model):
    """Evidence for 1 kg, then for 4 kg: the kernel's estimate and chosen window equal the numpy oracle's
    at every step; after the change the long windows are dropped, and the estimate moves to 4 kg."""
    from mmbc_casadi.estimators.delta_mmae import DEFAULT_WINDOWS_S, BankPosterior

    bank = np.array([0.0, 2.5, 5.0])
    dt, gamma = 1 / 142, 2.5
    post = BankPosterior(model, bank, 1e-3, 0.3, dt, "windowed", ["0", "2.5", "5"], DEFAULT_WINDOWS_S, gamma)
    memories = np.exp(-dt / np.array(DEFAULT_WINDOWS_S))
    fit = np.linalg.pinv(np.vander(bank, 3))
    sums = np.zeros((3, 5))
    chosen_log = []
    for step in range(200):
        truth = 1.0 if step < 100 else 4.0
        maha = 4.0 * (bank - truth) ** 2 + 3.0  # r' A^-1 r of each hypothesis: a quadratic with its vertex at truth
        post.mahalanobis[:] = maha
        post.loglik[:] = -0.5 * maha
        estimate, _ = post.update(step * dt)
        expected, chosen, sums = windowed_oracle(sums, memories, maha, fit, bank, gamma)
        assert estimate == pytest.approx(expected, abs=1e-12) and post.window[0] == chosen
        chosen_log.append(chosen)
    assert chosen_log[99] == 4 and min(chosen_log[100:105]) < 4  # the change drops the long windows
    assert chosen_log[-1] == 4 and estimate == pytest.approx(4.0, abs=0.1)  # and rebuilds them from the new evidence


def test_a_detected_change_restarts_the_windowed_estimate(model):
    """restart_memory_s: where the chosen window falls below that memory, the update clears every window and moves
    the filters' states (affine in the hypothesis) to the state at the new estimate; the numpy oracle decides when."""
    from mmbc_casadi.estimators.delta_mmae import DEFAULT_WINDOWS_S, BankPosterior

    bank = np.array([0.0, 2.5, 5.0])
    dt, gamma, restart_s = 1 / 142, 2.5, 0.1
    states_in, states_out = np.zeros((6, 3), order="F"), np.zeros((6, 3), order="F")
    post = BankPosterior(model, bank, 1e-3, 0.3, dt, "windowed", ["0", "2.5", "5"], DEFAULT_WINDOWS_S, gamma,
                         restart_s, (states_in, states_out))
    memories = np.exp(-dt / np.array(DEFAULT_WINDOWS_S))
    short = int(np.sum(np.array(DEFAULT_WINDOWS_S) < restart_s))  # a restart when the chosen window is one of these
    fit = np.linalg.pinv(np.vander(bank, 3))
    rng = np.random.default_rng(5)
    sums = np.zeros((3, 5))
    restarts = []
    for step in range(200):
        truth = 1.0 if step < 100 else 4.0
        maha = 4.0 * (bank - truth) ** 2 + 3.0
        post.mahalanobis[:] = maha
        post.loglik[:] = -0.5 * maha
        alpha, beta = rng.normal(size=6), rng.normal(size=6)
        states_in[...] = alpha[:, None] + beta[:, None] * bank[None, :]  # x_j = alpha + a_j beta
        estimate, _ = post.update(step * dt)
        expected, chosen, sums = windowed_oracle(sums, memories, maha, fit, bank, gamma)
        assert estimate == pytest.approx(expected, abs=1e-12) and post.window[0] == chosen
        if chosen < short:
            sums[:] = 0.0
            np.testing.assert_allclose(states_out, np.repeat((alpha + estimate * beta)[:, None], 3, axis=1),
                                       rtol=1e-12, atol=1e-12)
        else:
            np.testing.assert_array_equal(states_out, states_in)
        assert post.restarted[0] == float(chosen < short)
        restarts.append(chosen < short)
    assert not any(restarts[20:100]) and any(restarts[100:105])  # the change, and no restart before it
    assert estimate == pytest.approx(4.0, abs=0.1)


def test_the_start_covariance_is_the_encoders_rounding(model):
    from mmbc_casadi.estimators.delta_mmae import initial_covariance

    q = model.params.quantum
    p0 = initial_covariance(model.params, "quantization")
    np.testing.assert_array_equal(p0[:3, :3], np.diag(q**2 / 12))
    assert not p0[3:].any() and not p0[:, 3:].any()
    assert not initial_covariance(model.params, "zero").any()
