"""The public Controller: the loop a user writes around it gives simulate()'s numbers, and bad use is named."""

from __future__ import annotations

import re

import numpy as np
import pytest
from helpers.scenarios import random_scenario

import mmbc_casadi
from mmbc_casadi import Controller, Trajectory
from mmbc_casadi.errors import SimulationError, ValidationError
from mmbc_casadi.sim.plant import Plant, draw_torque_noise, payload_schedule

CONTROLLERS = ["mmbc", "smbc", "smbc-informed", "slotine-li", "akf", "imm", "mmbc-centroid"]


def own_loop(ctrl: Controller, plant_step, q0: np.ndarray) -> dict[str, np.ndarray]:
    """A user's loop: read the encoders, step the controller, apply the torque, let the arm move one period."""
    q, taus, estimates = [], [], []
    x = np.concatenate([q0, np.zeros(len(q0))])
    for k in range(ctrl.samples):
        x_meas, tau = plant_step.measure(x, k), None
        tau = ctrl.step(x_meas).copy()
        q.append(x[:len(q0)].copy())
        taus.append(tau)
        estimates.append(ctrl.estimate)
        x = plant_step(x, tau, k)
    return {"q": np.array(q), "tau": np.array(taus), "payload_estimate": np.array(estimates)}


class PackagePlant:
    """The package's plant (encoders, torque noise, RK4) behind a user's loop."""

    def __init__(self, model, sc, steps):
        sim = sc.simulation
        dt = 1.0 / sim.sample_rate_hz
        noise = draw_torque_noise(np.random.default_rng(sim.seed), steps, model.n, sim.torque_noise, dt)
        self.plant = Plant(model, np.radians(sc.trajectory.start_deg), dt, sim.substeps, sim.friction,
                           sim.quantization, noise, sc.payload.offset_m)
        self.truth = payload_schedule(sc.payload, np.arange(steps + 1) * dt)

    def measure(self, x, k):
        return self.plant.measure().copy()

    def __call__(self, x, tau, k):
        self.plant.actuate(tau)
        self.plant.integrate(self.truth[k])
        return self.plant.x.copy()


@pytest.mark.parametrize("index", range(4))
def test_the_controller_in_a_users_loop_is_simulate(model, params, index):
    """Random scenarios (moves anywhere, drops, pick-ups): a hand-written loop around Controller and the package's
    plant gives simulate()'s time series in both engines (bit-identical to the Python engine, 1e-12 to the fused)."""
    sc, python = random_scenario(np.random.default_rng(2000 + index), params, CONTROLLERS)
    fused = mmbc_casadi.simulate(sc, model=model, engine="auto")
    start = np.radians(sc.trajectory.start_deg)
    for name in CONTROLLERS:
        ctrl = Controller.from_scenario(sc, model=model, estimator=name, fused=False)
        mine = own_loop(ctrl, PackagePlant(model, sc, ctrl.samples - 1), start)
        ctrl = Controller.from_scenario(sc, model=model, estimator=name)  # the fused step where it applies
        mine_fused = own_loop(ctrl, PackagePlant(model, sc, ctrl.samples - 1), start)
        for series, ours in mine.items():
            np.testing.assert_array_equal(ours, getattr(python.runs[name], series), err_msg=f"{name}.{series}")
            np.testing.assert_allclose(mine_fused[series], getattr(fused.runs[name], series), rtol=0, atol=1e-12,
                                       err_msg=f"{name}.{series}")


def test_the_controller_with_a_users_own_integration(model):
    """fig4 (a drop) against a numpy RK4 of the arm's forward dynamics and the user's own encoders: the loop
    of a user who writes the plant too gives simulate()'s MMBC run."""
    sc = mmbc_casadi.parse_scenario("fig4", {"simulation.torque_noise": 0.0, "controller.controllers": ["mmbc"]})
    ctrl = Controller.from_scenario(sc, model=model)
    dt, n, substeps = ctrl.dt, model.n, sc.simulation.substeps
    quantum = model.params.quantum
    truth = payload_schedule(sc.payload, np.arange(ctrl.samples) * dt)

    class NumpyArm:
        def measure(self, x, k):
            return np.floor(x[:n] / quantum + 0.5) * quantum

        def __call__(self, x, tau, k):
            def f(s):
                return np.concatenate([s[n:], model.forward_dynamics(s[:n], s[n:], tau, truth[k])])

            h = dt / substeps
            for _ in range(substeps):
                k1 = f(x)
                k2 = f(x + h / 2 * k1)
                k3 = f(x + h / 2 * k2)
                k4 = f(x + h * k3)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            return x

    mine = own_loop(ctrl, NumpyArm(), np.radians(sc.trajectory.start_deg))
    run = mmbc_casadi.simulate(sc, model=model).runs["mmbc"]
    np.testing.assert_allclose(mine["q"], run.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(mine["payload_estimate"], run.payload_estimate, rtol=0, atol=1e-6)


@pytest.fixture(scope="module")
def move():
    return Trajectory.rest_to_rest(np.radians([0.0, -135.0, 135.0]), np.radians([90.0, -90.0, 45.0]), 1.5)


def test_a_controller_needs_no_scenario(model, move):
    """Built from the arm and a trajectory alone; its state is readable; reset starts again."""
    ctrl = Controller(model, move, settings={"estimator": {"bank_kg": [0.0, 1.0, 2.0, 3.0, 4.0]}})
    assert ctrl.samples == round(1.5 * 142.0) + 1 and ctrl.dt == pytest.approx(1 / 142.0)
    q0 = ctrl.desired[0].copy()
    tau = ctrl.step(q0)
    assert tau.shape == (3,) and ctrl.sample == 1 and ctrl.time == pytest.approx(ctrl.dt)
    assert ctrl.probabilities.shape == (5,) and ctrl.estimate == 0.0
    first = tau.copy()
    ctrl.step(q0)
    ctrl.reset()
    assert ctrl.sample == 0
    np.testing.assert_array_equal(ctrl.step(q0), first)


def test_the_torque_is_saturated(model, move):
    ctrl = Controller(model, move, estimator="smbc")
    limit = model.params.array("torque_limit_nm")
    tau = ctrl.step(ctrl.desired[0] + 0.5)  # far off the path: eq. 18 asks for more than the motors give
    assert ctrl.saturated and np.all(np.abs(tau) <= limit) and np.any(np.abs(tau) == limit)


def test_bad_use_is_named(model, move):
    ctrl = Controller(model, move)
    with pytest.raises(ValidationError, match=r"^q_meas: expected 3 joint positions \(rad\), got \(2,\)"):
        ctrl.step(np.zeros(2))
    with pytest.raises(SimulationError, match=r"^mmbc: sample 0 \(t = 0\.0000 s\): the measurement is not finite"):
        ctrl.step(np.array([0.0, np.nan, 0.0]))
    short = Controller(model, move, estimator="smbc", duration_s=0.02)
    for _ in range(short.samples):
        short.step(short.desired[0])
    with pytest.raises(SimulationError, match=r"^smbc: sample 4 \(t = 0\.0282 s\) is past the controller's last, 3"):
        short.step(short.desired[0])
    with pytest.raises(ValidationError, match=r"^estimator\.bank_kg\[1\]: must be in"):
        Controller(model, move, settings={"estimator": {"bank_kg": [0.0, 99.0]}})
    with pytest.raises(ValidationError, match=r"^settings\.estimater: unknown table"):
        Controller(model, move, settings={"estimater": {}})
    with pytest.raises(ValidationError, match=r"^estimator\.bank_kgs: unknown key \(did you mean"):
        Controller(model, move, settings={"estimator": {"bank_kgs": [0, 1]}})
    with pytest.raises(ValidationError, match=r"^true_payload_kg: the informed SMBC needs the true payload"):
        Controller(model, move, estimator="smbc-informed")
    with pytest.raises(ValidationError, match=r"^trajectory: has 2 joints, the arm 'puma560' 3"):
        Controller(model, Trajectory.rest_to_rest(np.zeros(2), np.ones(2), 1.0))
    with pytest.raises(ValidationError, match=r"^controller\.controllers: unknown controller 'nope'"):
        Controller(model, move, estimator="nope")
    with pytest.raises(ValidationError, match=r"^simulation\.sample_rate_hz: must be in"):
        Controller(model, move, rate_hz=0.0)


def test_a_sampled_trajectory_that_ends_moving_is_not_run_past_its_end(model):
    t = np.linspace(0.0, 0.5, 51)
    q = np.radians([0.0, -135.0, 135.0]) + np.outer(t, [0.2, 0.1, -0.1])  # still moving at 0.5 s
    with pytest.raises(ValidationError, match=r"^trajectory: ends moving at t = 0\.5 s, before the sample at"):
        Controller(model, Trajectory.from_arrays(t, q), duration_s=1.0)
    ctrl = Controller(model, Trajectory.from_arrays(t, q), estimator="smbc")
    assert ctrl.samples == round(0.5 * 142.0) + 1


def test_a_missed_measurement_is_predicted_and_holds_the_estimate(model, move):
    """skip() (or step(None)): eq. 18 on q_prev + dt qd_prev, the estimate held for that sample and the next."""
    ctrl = Controller(model, move)
    ctrl.step(ctrl.desired[0])
    with pytest.raises(SimulationError, match=r"first measurement cannot be skipped"):
        Controller(model, move).skip()
    for _ in range(40):
        ctrl.step(ctrl.desired[0] + 1e-3)  # a steady offset: the bank moves
    before, p_before = ctrl.estimate, ctrl.probabilities.copy()
    q_prev, qd_prev = ctrl._q_prev.copy(), ctrl._qd.copy()
    tau = ctrl.step(None).copy()
    np.testing.assert_array_equal(ctrl._q_prev, q_prev + ctrl.dt * qd_prev)  # the prediction was this sample's q
    assert ctrl.estimate == before and np.array_equal(ctrl.probabilities, p_before)
    ctrl.step(ctrl.desired[0] + 1e-3)
    assert ctrl.estimate == before  # the next sample's history is the prediction: still held
    ctrl.step(ctrl.desired[0] + 1e-3)
    assert np.all(np.isfinite(tau)) and ctrl.sample == 44


def test_the_readmes_own_loop_example_finds_the_payload(capsys):
    """The README's own-loop block, executed as written: its crude arm carries 2.3 kg, and the estimate finds it."""
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text("utf-8")
    block = readme.split("### In your own loop")[1].split("```python\n")[1].split("```")[0]
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)
    assert abs(namespace["ctrl"].estimate - 2.3) < 0.3
    assert namespace["ctrl"].sample == namespace["ctrl"].samples
    assert "payload estimate" in capsys.readouterr().out


@pytest.mark.parametrize("index", range(3))
def test_the_fused_controller_equals_the_kernels_one_by_one(model, params, index):
    """Controller(fused=True) (mmbc_step_k<K>, one call a sample) against fused=False (the estimator's kernels one by
    one) in a user's loop: random scenarios with drops and pick-ups, every torque and estimate to 1e-10 relative (as
    the two engines of simulate() agree: 2e-12 relative at worst on these draws)."""
    sc, _ = random_scenario(np.random.default_rng(3000 + index), params, ["mmbc"])
    runs = {}
    for fused in (True, False):
        ctrl = Controller.from_scenario(sc, model=model, fused=fused)
        assert ctrl.fused is fused
        runs[fused] = own_loop(ctrl, PackagePlant(model, sc, ctrl.samples - 1), np.radians(sc.trajectory.start_deg))
    for series in ("q", "tau", "payload_estimate"):
        scale = np.abs(runs[False][series]).max()
        np.testing.assert_allclose(runs[True][series], runs[False][series], rtol=0, atol=1e-10 * scale,
                                   err_msg=series)


def test_the_fused_step_is_chosen_where_it_applies(model, move):
    assert Controller(model, move).fused
    assert not Controller(model, move, estimator="imm").fused
    assert not Controller(model, move, settings={"estimator": {"bank_kg": [0.0, 1.0, 2.0, 3.0]}}).fused
    with pytest.raises(ValidationError, match=r"^fused: the fused step runs the built-in mmbc's default configuration "
                                              r"only: 'imm' is not the built-in mmbc"):
        Controller(model, move, estimator="imm", fused=True)
    fused, python = Controller(model, move), Controller(model, move, fused=False)
    for ctrl in (fused, python):  # a missed sample in the middle: both hold the estimate the same way
        for k in range(30):
            ctrl.step(None) if k == 12 else ctrl.step(ctrl.desired[0] + 1e-3)
    assert fused.estimate == pytest.approx(python.estimate, abs=1e-12)
    np.testing.assert_allclose(fused.probabilities, python.probabilities, rtol=0, atol=1e-12)


class _Plugin(mmbc_casadi.Estimator):
    """A user's estimator whose ``update`` does what ``BEHAVIOUR`` says, from the third sample on."""

    BEHAVIOUR = "ok"

    @classmethod
    def from_setup(cls, setup):
        return None if cls.BEHAVIOUR == "none" else cls()

    def update(self, sample):
        if sample.t < 1.5 / 142.0:
            return self.estimate
        what = self.BEHAVIOUR
        if what == "exit":
            raise SystemExit(7)
        if what == "raise":
            raise KeyError("oops")
        if what == "nan-probabilities":
            self.probabilities = np.array([0.5, np.nan])
        else:
            self.estimate = {"string": "1.5", "negative": -0.5, "above": 11.0, "nan": np.nan, "bool": True,
                             "ok": 1.0}[what]
        return self.estimate


@pytest.mark.parametrize(("behaviour", "cause"), [
    ("exit", r"the estimator raised SystemExit: 7"),
    ("raise", r"the estimator raised KeyError: 'oops'"),
    ("nan-probabilities", r"the probabilities \[0\.5 +nan\] are not finite numbers"),
    ("string", r"the estimate '1\.5' is not a payload in \[0, 10\] kg"),
    ("negative", r"the estimate -0\.5 is not a payload in \[0, 10\] kg"),
    ("above", r"the estimate 11\.0 is not a payload in \[0, 10\] kg \(the arm's payload_max_kg\)"),
    ("nan", r"the estimate nan is not a payload"),
    ("bool", r"the estimate True is not a payload"),
])
def test_a_plugins_bad_update_is_a_failed_run_naming_it_and_the_time(model, move, behaviour, cause):
    """Whatever a user's update raises (an exit too) or returns that eq. 18 cannot use stops the run with a
    SimulationError naming the controller and the sample, never an exit or a silently written NaN."""
    cls = type(f"Bad_{behaviour.replace('-', '_')}", (_Plugin,), {"BEHAVIOUR": behaviour})
    ctrl = Controller(model, move, estimator=cls)
    ctrl.step(ctrl.desired[0])
    ctrl.step(ctrl.desired[0])
    name = re.escape(ctrl.estimator.name)
    with pytest.raises(SimulationError, match=rf"^{name}: sample 2 \(t = 0\.0141 s\): {cause}"):
        ctrl.step(ctrl.desired[0])


def test_a_plugins_from_setup_returning_none_is_named(model, move):
    cls = type("NoneSetup", (_Plugin,), {"BEHAVIOUR": "none"})
    with pytest.raises(SimulationError, match=r":NoneSetup: t = 0\.0000 s: from_setup returned NoneType, not a "
                                              r"NoneSetup"):
        Controller(model, move, estimator=cls)


def test_a_good_plugin_runs(model, move):
    ctrl = Controller(model, move, estimator=type("Fine", (_Plugin,), {"BEHAVIOUR": "ok"}))
    for _ in range(4):
        ctrl.step(ctrl.desired[0])
    assert ctrl.estimate == 1.0
