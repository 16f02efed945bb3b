"""Every bank size runs through ``simulate``: the fused engine where it has the kernel, the Python engine elsewhere."""

from __future__ import annotations

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.kernels.declaration import FUSED_BANK_SIZES, MAX_BANK_SIZE

SHORT = {"simulation__duration_s": 0.3, "trajectory__duration_s": 0.3, "trajectory__end_deg": [10.0, -130.0, 125.0],
         "controller__controllers": ["mmbc"]}


def bank(k: int) -> dict:
    """Overrides for a bank of ``k`` hypotheses from 0 to 5 kg (the windowed estimate needs three)."""
    return {**SHORT, "estimator__bank_kg": np.linspace(0.0, 5.0, k).tolist(),
            "estimator__estimate": "windowed" if k >= 3 else "mean"}


@pytest.mark.parametrize("k", range(2, MAX_BANK_SIZE + 1))
def test_every_bank_size_runs_in_both_engine_settings(model, k):
    auto = mmbc_casadi.simulate(model=model, engine="auto", **bank(k)).runs["mmbc"]
    python = mmbc_casadi.simulate(model=model, engine="python", **bank(k)).runs["mmbc"]
    assert auto.probabilities.shape == (len(auto.t), k)
    np.testing.assert_allclose(auto.q, python.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(auto.payload_estimate, python.payload_estimate, rtol=0, atol=1e-12)
    np.testing.assert_allclose(auto.probabilities, python.probabilities, rtol=0, atol=1e-12)


def test_a_bank_without_a_fused_kernel_is_refused_by_the_fused_engine(model):
    k = next(k for k in range(2, MAX_BANK_SIZE + 1) if k not in FUSED_BANK_SIZES)
    with pytest.raises(ValidationError, match=rf"engine: .*K in \(1, 3, 5, 9, 17\) hypotheses, not {k}$"):
        mmbc_casadi.simulate(model=model, engine="fused", **bank(k))


def test_a_bank_of_one_hypothesis_is_refused(model):
    with pytest.raises(ValidationError, match=r"estimator\.bank_kg: expected at least 2 values, got 1"):
        mmbc_casadi.simulate(model=model, **{**SHORT, "estimator__bank_kg": [2.5], "estimator__estimate": "mean"})
