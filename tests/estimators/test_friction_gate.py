"""The Delta-MMAE's friction gate (``estimator.friction_gate_kg``): the bank holds where friction hides the
payload."""

from __future__ import annotations

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.errors import ValidationError


def test_friction_gate_holds_the_estimate_where_stiction_hides_the_payload():
    """ur5-fig2 on the stiction plant: ungated, the estimate leaves the band at the stop (hold error 0.43 kg
    measured); gated at 0.05 kg it holds (0.017 kg)."""
    def hold_error(gate):
        r = mmbc_casadi.simulate("ur5-fig2", engine="python", simulation__friction_model="stiction",
                                 controller__controllers=["mmbc"], estimator__friction_gate_kg=gate)
        return r.metrics()["controllers"]["mmbc"]["payload_estimate_kg"]["hold_abs_error_kg"]
    assert hold_error(0.0) > 0.3
    assert hold_error(0.05) < 0.05


def test_friction_gate_weight():
    from mmbc_casadi.estimators.delta_mmae import friction_gate
    fc, yp = np.array([6.0, 6.0]), np.array([5.0, 3.0])
    assert friction_gate(0.1, fc, 0.05, np.array([1.0, 1.0]), yp) == pytest.approx(1.0)
    assert friction_gate(0.1, fc, 0.05, np.zeros(2), yp) < 0.01  # 1.4 kg hidden at rest
    with pytest.raises(ValidationError, match=r"estimator\.friction_gate_kg"):
        mmbc_casadi.parse_scenario("fig2", {"estimator.friction_gate_kg": -1.0})
    with pytest.raises(ValidationError, match="friction_gate_kg must be 0"):
        mmbc_casadi.simulate("fig2", engine="fused", estimator__friction_gate_kg=0.1)
