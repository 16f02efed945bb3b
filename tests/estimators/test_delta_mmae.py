"""The Delta-MMAE bank: probabilities, floor, numerics, readings."""

from __future__ import annotations

import numpy as np
import pytest

from mmbc_casadi.estimators.delta_mmae import DeltaMMAE
from mmbc_casadi.sim.controller import design_gains

Q0 = np.radians([0.0, -135.0, 135.0])


def make_bank(model, **kw):
    gains = design_gains(model, [Q0], 15.0, 1.0)
    args = {"bank_kg": [0.0, 2.5, 5.0], "probability_floor": 1e-3, "reading": "absolute", "direction": "none",
            "forcing": True, "process_noise": 0.5, "dt": 1 / 142, "friction": True, "initial_estimate": 0.0,
            "model_payload": "estimate", "estimate": "mean"}
    args.update(kw)
    return DeltaMMAE(model, gains, **args)


@pytest.mark.parametrize("estimate", ["mean", "interpolated"])
def test_probabilities_survive_extreme_residuals(model, estimate):
    bank = make_bank(model, estimate=estimate)
    rng = np.random.default_rng(0)
    tau = model.gravity(Q0, 2.3)
    for i in range(10_000):
        z = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-6, 1, 3)  # up to 10 rad of "error"
        a = bank.update(i / 142, z, Q0, np.zeros(3), tau, np.zeros(3))
        p = bank.probabilities
        assert np.all(np.isfinite(p)) and np.isfinite(a)
        assert abs(p.sum() - 1.0) < 1e-12
        assert p.min() >= 1e-3 / (1 + 3 * 1e-3)  # the floor holds: no hypothesis is locked out
        assert 0.0 <= a <= 5.0
    assert np.all(np.isfinite(bank.P)) and np.allclose(bank.P, np.transpose(bank.P, (0, 2, 1)), atol=0)


def test_bank_size_is_not_fixed(model):
    bank = make_bank(model, bank_kg=[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0], probability_floor=1e-4)
    bank.update(0.0, np.zeros(3), Q0, np.zeros(3), model.gravity(Q0), np.zeros(3))
    assert bank.probabilities.shape == (7,)


def test_hypotheses_by_reading(model):
    absolute = make_bank(model, initial_estimate=1.0)
    pay, mismatch = absolute.hypotheses()
    np.testing.assert_array_equal(pay, [0.0, 2.5, 5.0])
    np.testing.assert_array_equal(mismatch, [-1.0, 1.5, 4.0])
    incremental = make_bank(model, reading="incremental", direction="paper", initial_estimate=1.0, forcing=False)
    pay, mismatch = incremental.hypotheses()
    np.testing.assert_array_equal(pay, [1.0, 3.5, 6.0])
    np.testing.assert_array_equal(mismatch, 0.0)
