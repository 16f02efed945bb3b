"""The package plant's stiction law (``simulation.friction_model = "stiction"``): holds a joint still where the
smooth law lets it creep, slips above the band, equals the smooth law at speed and without friction."""

from __future__ import annotations

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.errors import ValidationError

H = (1 / 142) / 10


def substep(model, name, x, tau, payload=1.0, friction=1.0):
    k = model.kernels[name]
    k.inp["x"][:], k.inp["tau"][:], k.inp["payload"][:] = x, tau, payload
    k.inp["friction_scale"][:], k.inp["h"][:] = friction, H
    k()
    return k.out["x_next"].copy()


def band_torque(model, q, fraction):
    """Gravity compensation at q with 1 kg plus ``fraction`` of each joint's smaller Coulomb level (N m)."""
    n = model.n
    level = np.array([min(abs(pos), abs(neg)) for pos, neg in (j.coulomb_link for j in model.params.joints)])
    (tau,) = model.along("inverse_dynamics", q=q[None], qdot=np.zeros((1, n)), qddot=np.zeros((1, n)), payload=1.0,
                         friction=False)
    return tau[0] + fraction * level * np.where(np.arange(n) % 2, -1.0, 1.0)


def hold(model, name, q, tau, steps=2 * 1420):
    x = np.concatenate([q, np.zeros(model.n)])
    for _ in range(steps):
        x = substep(model, name, x, tau)
    return np.abs(x[:model.n] - q).max()


def test_stiction_holds_still_inside_the_band_where_the_smooth_law_creeps(model):
    q = np.radians([10.0, -120.0, 140.0])
    tau = band_torque(model, q, 0.9)
    assert hold(model, "rk4_substep_stiction", q, tau) == 0.0  # 2 s at rest, exactly
    assert hold(model, "rk4_substep", q, tau) > 100 * model.params.quantum.max()


def test_stiction_slips_above_the_band(model):
    q = np.radians([10.0, -120.0, 140.0])
    assert hold(model, "rk4_substep_stiction", q, band_torque(model, q, 1.2), steps=1420) > 0.01


def test_stiction_equals_the_smooth_law_at_speed_and_without_friction(model):
    x = np.array([0.1, -2.0, 2.0, 3.0, -3.0, 3.0])  # tanh(3 / 0.05) = 1 in double
    tau = np.array([5.0, 30.0, -1.0])
    np.testing.assert_allclose(substep(model, "rk4_substep_stiction", x, tau),
                               substep(model, "rk4_substep", x, tau), rtol=1e-8, atol=0)  # the sweeps' 1e-9
    x[3:] = [0.0, 1e-4, -1e-3]
    np.testing.assert_array_equal(substep(model, "rk4_substep_stiction", x, tau, friction=0.0),
                                  substep(model, "rk4_substep", x, tau, friction=0.0))


def test_plant_step_stiction_is_ten_substeps(model):
    x0 = np.array([0.1, -2.0, 2.0, 0.02, -0.01, 0.0])
    tau = np.array([5.0, 30.0, -1.0])
    x = x0.copy()
    for _ in range(10):
        x = substep(model, "rk4_substep_stiction", x, tau, payload=2.3)
    k = model.kernels["plant_step_stiction"]
    k.inp["x"][:], k.inp["tau"][:], k.inp["payload"][:], k.inp["friction_scale"][:] = x0, tau, 2.3, 1.0
    k.inp["dt"][:] = 1 / 142
    k()
    np.testing.assert_allclose(k.out["x_next"], x, rtol=0, atol=1e-14)


def test_friction_model_option():
    sc = mmbc_casadi.parse_scenario("fig2", {"simulation.friction_model": "stiction"})
    assert sc.simulation.friction_model == "stiction"
    assert mmbc_casadi.parse_scenario("fig2").simulation.friction_model == "smooth"
    with pytest.raises(ValidationError, match=r"simulation\.friction_model.*allowed: smooth, stiction"):
        mmbc_casadi.parse_scenario("fig2", {"simulation.friction_model": "lugre"})
    with pytest.raises(ValidationError, match=r"simulation\.friction_model.*mujoco_friction"):
        mmbc_casadi.parse_scenario("ur5-fig2", {"simulation.friction_model": "stiction", "simulation.plant": "mujoco"})
    with pytest.raises(ValidationError, match="friction_model must be 'smooth'"):
        mmbc_casadi.simulate("fig2", engine="fused", simulation__friction_model="stiction")

