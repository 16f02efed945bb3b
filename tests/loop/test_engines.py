"""The two engines share every formula: on random scenarios their time series agree to 1e-12."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from helpers.scenarios import random_scenario

import mmbc_casadi
from mmbc_casadi.errors import SimulationError, ValidationError
from mmbc_casadi.estimators import lookup

SCENARIOS = 12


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
    """A NaN reaches the encoders; both engines stop naming the controller and the time, rather than returning an
    estimate (the Python engine's Controller refuses the measurement, the fused bank its likelihood)."""
    from mmbc_casadi.loop import closed_loop

    def nan_noise(rng, steps, n, strength, dt):
        noise = np.zeros((steps, n))
        noise[0, 1] = math.nan  # the first period's torque: the state, then the reading, go NaN
        return noise

    monkeypatch.setattr(closed_loop, "draw_torque_noise", nan_noise)
    with pytest.raises(SimulationError,
                       match=r"^mmbc: .*t = 0\.0070 s.*(non-finite likelihood|measurement is not finite)"):
        mmbc_casadi.simulate(model=model, engine=engine, controller__controllers=["mmbc"])


def test_unknown_controller_is_named():
    with pytest.raises(ValidationError, match=r"controller\.controllers: unknown controller 'mmcb' \(did you mean"):
        lookup("mmcb")


def test_a_users_estimator_runs_from_a_scenario_file(model, tmp_path):
    """An estimator in the user's own file, named in a scenario as 'file.py:Class', runs in the loop."""
    (tmp_path / "halfway.py").write_text(
        "from mmbc_casadi.estimators import Estimator\n\n\n"
        "class Halfway(Estimator):\n"
        "    '''a_hat moves half-way to the SMBC's fixed estimate each sample (a toy).'''\n\n"
        "    @classmethod\n"
        "    def from_setup(cls, setup):\n"
        "        est = cls()\n"
        "        est.target = setup.settings.controller.fixed_estimate_kg\n"
        "        return est\n\n"
        "    def update(self, sample):\n"
        "        self.estimate += 0.5 * (self.target - self.estimate)\n"
        "        return self.estimate\n")
    (tmp_path / "s.toml").write_text('[controller]\nfixed_estimate_kg = 2.3\n'
                                     'controllers = ["halfway.py:Halfway", "smbc-informed"]\n')
    result = mmbc_casadi.simulate(tmp_path / "s.toml", model=model)
    name = f"{tmp_path / 'halfway.py'}:Halfway"
    a = result.runs[name].payload_estimate
    assert a[0] == 0.0 and a[1] == pytest.approx(2.3 / 2) and a[-1] == pytest.approx(2.3)


def test_the_readmes_estimator_example_runs():
    """The README's 'estimator of your own' snippet, executed as written: its toy finds the payload."""
    readme = Path(__file__).resolve().parents[2] / "README.md"
    block = next(b for b in readme.read_text("utf-8").split("```python\n")[1:] if "@register(" in b)
    namespace: dict = {}
    exec(compile("import mmbc_casadi\n" + block.split("```")[0], "README.md", "exec"), namespace)
    result = namespace["result"]
    name = next(n for n in result.runs if n != "smbc")
    a = result.runs[name].payload_estimate
    assert abs(a[-1] - 2.3) < 0.15  # fig2's payload
    rms = {c: v["joints"][1]["rms_error_deg"] for c, v in result.metrics()["controllers"].items()}
    assert rms[name] < 0.5 * rms["smbc"]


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
    with pytest.raises(SimulationError, match=r"greedy\.py:Greedy: t = 0\.0000 s: from_setup raised "
                                              r"ValueError: .*read-only"):
        mmbc_casadi.simulate(tmp_path / "s.toml", model=model)
