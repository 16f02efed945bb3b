"""MuJoCo as the plant: its model of each URDF arm equals the package's, and the closed loop runs on it."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.errors import ValidationError

mujoco = pytest.importorskip("mujoco")

from mmbc_casadi.sim.mujoco_plant import MujocoArm, mujoco_urdf, urdf_parts  # noqa: E402

RTOL = 1e-9
"""Largest difference allowed, relative to the quantity's largest entry."""

STATES = 50


@pytest.fixture(scope="module", params=["ur5", "panda"])
def arm(request, kernel_library):
    return mmbc_casadi.load_model(request.param, backend="compiled")


def random_states(model, count, seed=0):
    """(q, qd, tau, payload) drawn within the joint limits (at most +-pi), +-2 rad/s, +-30 % of the torque limits."""
    rng = np.random.default_rng(seed)
    lo, hi = model.params.joint_limits.T
    limit = model.params.array("torque_limit_nm")
    for _ in range(count):
        yield (rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi)), rng.uniform(-2.0, 2.0, model.n),
               rng.uniform(-0.3, 0.3, model.n) * limit, rng.uniform(0.0, model.params.payload_max_kg))


def relative(got, want):
    return float(np.abs(got - want).max() / np.abs(want).max())


def test_mass_matrix_bias_and_forward_dynamics_equal_the_model(arm):
    plain, smooth = MujocoArm(arm), MujocoArm(arm, friction="package")
    worst = dict.fromkeys(("M", "bias", "qdd", "qdd friction"), 0.0)
    for q, qd, tau, a in random_states(arm, STATES):
        for mj in (plain, smooth):
            mj.set_payload(a)
            mj.set_state(q, qd)
        worst["M"] = max(worst["M"], relative(plain.mass_matrix(), arm.mass_matrix(q, a)))
        worst["bias"] = max(worst["bias"], relative(plain.bias(),
                                                    arm.inverse_dynamics(q, qd, np.zeros(arm.n), a, friction=False)))
        worst["qdd"] = max(worst["qdd"], relative(plain.forward_dynamics(tau),
                                                  arm.forward_dynamics(q, qd, tau, a, friction=False)))
        worst["qdd friction"] = max(worst["qdd friction"], relative(smooth.forward_dynamics(tau),
                                                                    arm.forward_dynamics(q, qd, tau, a)))
    assert max(worst.values()) < RTOL, worst


def test_the_payload_with_its_centroid_offset_needs_the_models_torque(arm):
    """The payload body sits where the model puts it, a point mass: ID(a, offset) - ID(0) agree at random states."""
    offset = 0.1
    loaded, empty = MujocoArm(arm, payload_offset=offset), MujocoArm(arm, payload_offset=offset)
    kernel = arm.kernels.fresh("payload_torque", payload_offset=np.array([offset]))
    worst = 0.0
    for q, qd, qdd, a in random_states(arm, STATES, seed=1):  # the torque draw as an acceleration (rad/s^2)
        loaded.set_payload(a)
        for mj in (loaded, empty):
            mj.set_state(q, qd)
        kernel.inp["q"][:], kernel.inp["qd"][:], kernel.inp["qdd"][:], kernel.inp["payload"][:] = q, qd, qdd, a
        kernel()
        got = loaded.inverse_dynamics(qdd) - empty.inverse_dynamics(qdd)
        worst = max(worst, relative(got, kernel.out["tau_p"]))
    assert worst < RTOL


def test_the_conversion_keeps_the_urdf_inertias_and_nothing_below_the_tip(arm):
    _, urdf = urdf_parts(arm)
    text = mujoco_urdf(urdf, arm.params.tip)
    assert "<visual" not in text and "<collision" not in text and "finger" not in text
    mj = MujocoArm(arm).mj
    assert mj.nv == arm.n and mj.ngeom == 0
    np.testing.assert_array_equal(mj.dof_armature, arm.params.array("reflected_inertia"))


def test_dry_friction_holds_a_joint_still_that_the_smooth_law_lets_creep(kernel_library):
    ur5 = mmbc_casadi.load_model("ur5", backend="compiled")
    q, push = np.radians([0.0, -90.0, 90.0, -90.0, -90.0, 0.0]), np.zeros(6)
    push[0] = 0.5 * ur5.params.joints[0].coulomb_link[0]  # half the Coulomb level on the base joint
    speeds = {}
    for kind in ("dry", "package"):
        mj = MujocoArm(ur5, friction=kind)
        mj.set_state(q, np.zeros(6))
        mj.step(mj.bias() + push, 200)  # gravity held, 0.2 s
        speeds[kind] = abs(mj.data.qvel[0])
    # MuJoCo's friction constraint is soft: under half its level the joint creeps at ~6e-4 rad/s (default solref),
    # where the smooth law settles at the speed giving Fc tanh(qd / eps) = Fc / 2, ~0.027 rad/s
    assert speeds["dry"] < speeds["package"] / 20, speeds


@pytest.mark.parametrize("name", ["ur5-fig2", "ur5-fig4", "panda-fig2"])
def test_the_closed_loop_on_mujoco_with_the_package_friction_is_the_package_plants(name, kernel_library):
    """Same arm, same friction law, another integrator: the runs agree to a few encoder counts (2.4e-5 rad) and
    0.02 kg (measured: 2e-5 rad, 0.004 kg; ur5-fig2 7e-8 rad); a count read differently is where they part."""
    kw = {"controller__controllers": ["mmbc"]}
    ours = mmbc_casadi.simulate(name, **kw).runs["mmbc"]
    theirs = mmbc_casadi.simulate(name, plant="mujoco", **kw).runs["mmbc"]
    np.testing.assert_allclose(theirs.q, ours.q, rtol=0, atol=1e-4)
    np.testing.assert_allclose(theirs.payload_estimate, ours.payload_estimate, rtol=0, atol=0.02)
    np.testing.assert_array_equal(theirs.payload_true, ours.payload_true)


def test_mujoco_dry_friction_changes_the_run(kernel_library):
    kw = {"controller__controllers": ["mmbc"]}
    smooth = mmbc_casadi.simulate("ur5-fig2", plant="mujoco", **kw).runs["mmbc"]
    dry = mmbc_casadi.simulate("ur5-fig2", plant="mujoco", simulation__mujoco_friction="dry", **kw).runs["mmbc"]
    assert np.abs(dry.q - smooth.q).max() > 1e-4


def test_the_integrator_and_timestep_are_options(kernel_library):
    kw = {"controller__controllers": ["mmbc"]}
    rk4 = mmbc_casadi.simulate("ur5-fig2", plant="mujoco", **kw).runs["mmbc"]
    euler = mmbc_casadi.simulate("ur5-fig2", plant="mujoco", simulation__mujoco_integrator="Euler",
                                 simulation__mujoco_timestep_s=2e-4, **kw).runs["mmbc"]
    diff = np.abs(euler.q - rk4.q).max()
    assert 0 < diff < 1e-3


def test_auto_runs_mujoco_in_the_python_engine_and_fused_refuses_it(kernel_library):
    kw = {"controller__controllers": ["mmbc"]}
    assert mmbc_casadi.simulate("ur5-fig2", plant="mujoco", **kw).runs["mmbc"].q.shape[0] == 285
    with pytest.raises(ValidationError, match=r"^engine: .*simulation\.plant must be 'package'"):
        mmbc_casadi.simulate("ur5-fig2", plant="mujoco", engine="fused", **kw)


@pytest.mark.parametrize(("overrides", "field", "words"), [
    ({"model": "puma560", "simulation.plant": "mujoco"}, "simulation.plant", "needs a URDF arm"),
    ({"model": "ur5", "simulation.plant": "mujuco"}, "simulation.plant", "did you mean 'mujoco'"),
    ({"model": "ur5", "simulation.mujoco_friction": "wet"}, "simulation.mujoco_friction", "allowed: package, dry"),
    ({"model": "ur5", "simulation.mujoco_integrator": "rk4"}, "simulation.mujoco_integrator", "allowed: RK4"),
    ({"model": "ur5", "simulation.mujoco_timestep_s": 0.0}, "simulation.mujoco_timestep_s", ""),
])
def test_bad_plant_fields_are_named(overrides, field, words):
    with pytest.raises(ValidationError, match=f"^{field}: .*{words}"):
        mmbc_casadi.parse_scenario(None, overrides)


def test_without_mujoco_installed_the_plant_is_refused_in_one_line(monkeypatch, kernel_library):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError, find_spec gives None
    with pytest.raises(ValidationError, match=r"^simulation.plant: .*pip install 'mmbc-casadi\[mujoco\]'$"):
        mmbc_casadi.parse_scenario(None, {"model": "ur5", "simulation.plant": "mujoco"})
    with pytest.raises(ValidationError, match=r"^simulation.plant: .*pip install 'mmbc-casadi\[mujoco\]'$"):
        MujocoArm(mmbc_casadi.load_model("ur5", backend="compiled"))
