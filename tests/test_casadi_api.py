"""The public CasADi model (``casadi_model``): the same numbers as the compiled kernels, and usable in an OCP."""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from mmbc_casadi import ValidationError, casadi_model

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "min_torque_ur5.py"


def _np(x) -> np.ndarray:
    return np.array(ca.DM(x)).squeeze()


def test_the_functions_equal_the_compiled_kernels(model):
    """PUMA-560 at random states: every Function against the Model's compiled kernel (one source, two doors)."""
    arm = casadi_model("puma560")
    rng = np.random.default_rng(5)
    kp, kv, qw = rng.uniform(100, 500, 3), rng.uniform(10, 50, 3), rng.uniform(0.1, 1, 3)
    for _ in range(5):
        q, qd, qdd, tau = (rng.uniform(-2, 2, 3) for _ in range(4))
        a = float(rng.uniform(0, 5))
        np.testing.assert_allclose(_np(arm.mass_matrix(q, a)), model.mass_matrix(q, a), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(_np(arm.bias(q, qd, a)), model.coriolis(q, qd, a) + model.gravity(q, a),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(_np(arm.inverse_dynamics(q, qd, qdd, a)), model.inverse_dynamics(q, qd, qdd, a),
                                   rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(_np(arm.forward_dynamics(q, qd, tau, a)), model.forward_dynamics(q, qd, tau, a),
                                   rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(_np(arm.payload_regressor(q, qd, qdd)), model.payload_regressor(q, qd, qdd),
                                   rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(_np(arm.perturbation_jacobian(q, qd, tau, a)),
                                   model.perturbation_jacobian(q, qd, tau, a), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(_np(arm.noise_input(q, a)), model.noise_input(q, a), rtol=1e-12, atol=1e-12)
        for mine, theirs in zip(arm.transition(q, qd, tau, a, kp, kv, qw, 0.007),
                                model.transition(q, qd, tau, a, kp, kv, qw, 0.007)):
            np.testing.assert_allclose(_np(mine), theirs, rtol=1e-10, atol=1e-12)


def test_forward_dynamics_inverts_inverse_dynamics_and_friction_can_be_left_out():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        arm, rigid = casadi_model("panda"), casadi_model("panda", friction=False)
    rng = np.random.default_rng(6)
    q, qd, qdd = (rng.uniform(-1, 1, 7) for _ in range(3))
    tau = arm.inverse_dynamics(q, qd, qdd, 1.0)
    np.testing.assert_allclose(_np(arm.forward_dynamics(q, qd, tau, 1.0)), qdd, atol=1e-9)
    np.testing.assert_allclose(_np(tau - rigid.inverse_dynamics(q, qd, qdd, 1.0)), _np(arm.friction(qd)), atol=1e-12)
    assert np.all(_np(rigid.friction(qd)) == 0)
    m = _np(arm.mass_matrix(q, 1.0))
    assert np.allclose(m, m.T) and np.linalg.eigvalsh(m).min() > 0
    assert arm.expressions["M"].shape == (7, 7) and ca.depends_on(arm.expressions["M"], arm.payload)


def test_an_unknown_arm_is_one_line():
    with pytest.raises(ValidationError, match="unknown model 'ur6'"):
        casadi_model("ur6")


def test_the_readme_minimum_torque_example_solves():
    """examples/min_torque_ur5.py (the README's CasADi example): IPOPT converges, the ends and limits hold, and
    the optimum needs less torque than the straight-line quintic move it was started near."""
    spec = importlib.util.spec_from_file_location("min_torque_ur5", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    out = example.solve(knots=20)
    arm = casadi_model("ur5")
    q = out["q"]
    np.testing.assert_allclose(q[:, 0], np.radians([0, -120, 100, -70, -90, 0]), atol=1e-8)
    np.testing.assert_allclose(q[:, -1], np.radians([60, -70, 40, -60, -90, 30]), atol=1e-8)
    limit = np.array([j.torque_limit_nm for j in arm.params.joints])
    assert np.all(np.abs(out["tau"]) <= limit[:, None] + 1e-6)
    # the quintic rest-to-rest move through the same knots, costed the same way
    t = np.linspace(0, 1, 21)
    s, sd, sdd = 10 * t**3 - 15 * t**4 + 6 * t**5, 30 * t**2 - 60 * t**3 + 30 * t**4, 60 * t - 180 * t**2 + 120 * t**3
    dq = q[:, -1] - q[:, 0]
    quintic = sum(float(ca.sumsqr(arm.inverse_dynamics(q[:, 0] + dq * s[k], dq * sd[k], dq * sdd[k], 2.0)))
                  for k in range(21)) / 20
    assert out["cost"] < quintic, (out["cost"], quintic)


@pytest.mark.parametrize(("kwargs", "needle"), [
    ({"arm": None}, r"^arm: expected a model name or a parameter file path, got NoneType None"),
    ({"arm": 5}, r"^arm: expected a model name or a parameter file path, got int 5"),
    ({"arm": ["puma560"]}, r"^arm: expected a model name or a parameter file path, got list"),
    ({"arm": b"puma560"}, r"^arm: expected a model name or a parameter file path, got bytes"),
    ({"arm": "ur5", "tip": 5}, r"^tip: expected a string or None, got int 5"),
    ({"friction": "no"}, r"^friction: expected true or false, got 'no'"),
    ({"friction": None}, r"^friction: expected true or false, got None"),
])
def test_bad_arguments_are_validation_errors(kwargs, needle):
    with pytest.raises(ValidationError, match=needle):
        casadi_model(**kwargs)
