"""The two engines share every formula: on random scenarios their time series agree to 1e-12."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.errors import SimulationError, ValidationError
from mmbc_casadi.estimators import lookup

SCENARIOS = 12


def random_scenario(rng: np.random.Generator, params) -> dict:
    """A feasible random scenario: a move in the workspace, payloads 0-5 kg, a drop or pick-up or none."""
    lim = np.degrees(params.joint_limits)
    while True:
        start, end = (rng.uniform(lim[:, 0] + 10, lim[:, 1] - 10) for _ in range(2))
        mass = float(rng.uniform(0.0, 5.0))
        change = rng.integers(3)  # 0 static, 1 drop, 2 pick-up
        events = [] if change == 0 else [{"time_s": float(rng.uniform(0.2, 1.2)),
                                          "mass_kg": float(rng.uniform(0.0, mass) if change == 1
                                                           else rng.uniform(mass, 5.0))}]
        k = int(rng.choice([3, 5]))
        overrides = {
            "trajectory.start_deg": start.tolist(), "trajectory.end_deg": end.tolist(),
            "trajectory.duration_s": float(rng.uniform(1.0, 1.5)), "simulation.duration_s": 1.5,
            "simulation.seed": int(rng.integers(1000)), "simulation.friction": bool(rng.integers(2)),
            "payload.mass_kg": mass, "payload.events": events,
            "controller.initial_estimate_kg": float(rng.uniform(0.0, 5.0)),
            "controller.fixed_estimate_kg": float(rng.uniform(0.0, 5.0)),
            "estimator.bank_kg": np.linspace(0.0, 5.0, k).tolist(),
            "estimator.estimate": str(rng.choice(["interpolated", "mean"])),
            "estimator.forcing": bool(rng.random() < 0.8),
        }
        try:
            sc = mmbc_casadi.load_scenario(overrides=overrides)
            return sc, mmbc_casadi.simulate(sc, engine="python")
        except (ValidationError, SimulationError):  # infeasible or unstable draw: draw again
            continue


@pytest.mark.parametrize("index", range(SCENARIOS))
def test_engines_agree_on_random_scenarios(model, params, index):
    rng = np.random.default_rng(1000 + index)
    sc, python = random_scenario(rng, params)
    fused = mmbc_casadi.simulate(sc, model=model, engine="fused")
    for name, a in python.runs.items():
        b = fused.runs[name]
        for series in ("q", "tau", "payload_estimate", "probabilities", "offset_estimate"):
            x, y = getattr(a, series), getattr(b, series)
            assert (x is None) == (y is None), (name, series)
            if x is not None:
                np.testing.assert_allclose(y, x, rtol=0, atol=1e-12, err_msg=f"{name}.{series}")
        assert a.saturated == b.saturated


@pytest.mark.parametrize("engine", ["python", "fused"])
def test_a_nan_measurement_stops_the_run(model, engine, monkeypatch):
    """A NaN reaches the encoders; both engines stop naming the time, rather than returning an estimate."""
    from mmbc_casadi.loop import closed_loop

    def nan_noise(rng, steps, n, strength, dt):
        noise = np.zeros((steps, n))
        noise[0, 1] = math.nan  # the first period's torque: the state, then the reading, go NaN
        return noise

    monkeypatch.setattr(closed_loop, "draw_torque_noise", nan_noise)
    with pytest.raises(SimulationError, match=r"t = 0\.0070 s.*non-finite likelihood"):
        mmbc_casadi.simulate(model=model, engine=engine, controller__controllers=["mmbc"])


def test_unknown_controller_is_named():
    with pytest.raises(ValidationError, match=r"controller\.controllers: unknown controller 'mmcb' \(did you mean"):
        lookup("mmcb")


def test_a_users_estimator_runs_from_a_scenario_file(model, tmp_path):
    """An estimator in the user's own file, named in a scenario as 'file.py:Class', runs in the loop."""
    (tmp_path / "halfway.py").write_text(
        "from mmbc_casadi.estimators import Estimator\n\n\n"
        "class Halfway(Estimator):\n"
        "    '''a_hat moves half-way to the true payload each sample (an informed toy).'''\n\n"
        "    @classmethod\n"
        "    def from_setup(cls, setup):\n"
        "        return cls()\n\n"
        "    def update(self, sample):\n"
        "        self.estimate += 0.5 * (sample.payload_true - self.estimate)\n"
        "        return self.estimate\n")
    (tmp_path / "s.toml").write_text('[controller]\ncontrollers = ["halfway.py:Halfway", "smbc-informed"]\n')
    result = mmbc_casadi.simulate(tmp_path / "s.toml", model=model)
    name = f"{tmp_path / 'halfway.py'}:Halfway"
    a = result.runs[name].payload_estimate
    assert a[0] == 0.0 and a[1] == pytest.approx(2.3 / 2) and a[-1] == pytest.approx(2.3)


def test_the_readmes_estimator_example_runs():
    """The README's 'estimator of your own' snippet, executed as written."""
    readme = Path(__file__).resolve().parents[2] / "README.md"
    block = next(b for b in readme.read_text("utf-8").split("```python\n")[1:] if "@register(" in b)
    namespace: dict = {}
    exec(compile("import mmbc_casadi\n" + block.split("```")[0], "README.md", "exec"), namespace)
    from mmbc_casadi.estimators import lookup as find

    assert find("halfway").__name__ == "Halfway"


def test_a_subclass_of_a_builtin_estimator_runs_its_own_update(model, tmp_path):
    """A subclass overriding ``update`` is not the fused kernel's maths: the default engine runs it in Python."""
    (tmp_path / "clamped.py").write_text(
        "from mmbc_casadi.estimators.delta_mmae import DeltaMMAE\n\n\n"
        "class Clamped(DeltaMMAE):\n"
        "    def update(self, sample):\n"
        "        super().update(sample)\n"
        "        self.estimate = min(self.estimate, 1.0)\n"
        "        return self.estimate\n")
    (tmp_path / "s.toml").write_text('[controller]\ncontrollers = ["clamped.py:Clamped"]\n')
    name = f"{tmp_path / 'clamped.py'}:Clamped"
    auto = mmbc_casadi.simulate(tmp_path / "s.toml", model=model).runs[name]
    python = mmbc_casadi.simulate(tmp_path / "s.toml", model=model, engine="python").runs[name]
    assert auto.payload_estimate.max() == 1.0
    np.testing.assert_array_equal(auto.payload_estimate, python.payload_estimate)
    with pytest.raises(ValidationError, match=r"engine: .*:Clamped run in the python engine only"):
        mmbc_casadi.simulate(tmp_path / "s.toml", model=model, engine="fused")


def test_an_estimator_cannot_change_the_gains_other_controllers_use(model, tmp_path):
    """The gains an estimator is built from are read-only: a plugin scaling them in place fails, naming it."""
    (tmp_path / "greedy.py").write_text(
        "from mmbc_casadi.estimators.fixed import FixedEstimate\n\n\n"
        "class Greedy(FixedEstimate):\n"
        "    @classmethod\n"
        "    def from_setup(cls, setup):\n"
        "        setup.gains.kp[:] *= 3\n"
        "        return super().from_setup(setup)\n")
    (tmp_path / "s.toml").write_text('[controller]\ncontrollers = ["smbc-informed", "greedy.py:Greedy"]\n')
    with pytest.raises(ValueError, match="read-only"):
        mmbc_casadi.simulate(tmp_path / "s.toml", model=model)
