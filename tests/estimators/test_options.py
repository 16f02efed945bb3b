"""An estimator's own options: an Options dataclass, a scenario's [estimators.<name>] table, Controller(options=)."""

from __future__ import annotations

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi import Controller, Trajectory
from mmbc_casadi.errors import ValidationError

PLUGIN = '''
from dataclasses import dataclass

from mmbc_casadi.estimators import Estimator


class Toward(Estimator):
    """a_hat moves a share of the way to a target each sample (a toy with options of its own)."""

    @dataclass(frozen=True, kw_only=True)
    class Options:
        target_kg: float = 1.0
        share: float = 0.5

        def __post_init__(self):
            if not 0.0 < self.share <= 1.0:
                raise ValueError(f"share: must be in (0, 1], got {self.share}")

    @classmethod
    def from_setup(cls, setup):
        est = cls()
        est.options = setup.options
        return est

    def update(self, sample):
        self.estimate += self.options.share * (self.options.target_kg - self.estimate)
        return self.estimate
'''


@pytest.fixture
def plugin(tmp_path):
    (tmp_path / "toward.py").write_text(PLUGIN)
    return tmp_path


def test_a_scenario_gives_an_estimator_its_options(model, plugin):
    (plugin / "s.toml").write_text('[controller]\ncontrollers = ["toward.py:Toward"]\n'
                                   '[estimators."toward.py:Toward"]\ntarget_kg = 2.0\nshare = 0.25\n')
    result = mmbc_casadi.simulate(plugin / "s.toml", model=model)
    a = next(iter(result.runs.values())).payload_estimate
    assert a[1] == pytest.approx(0.5) and a[-1] == pytest.approx(2.0)  # a quarter of the way to 2 kg, then there
    name = f"{plugin / 'toward.py'}:Toward"
    assert result.scenario.to_dict()["estimators"] == {name: {"target_kg": 2.0, "share": 0.25}}
    defaults = mmbc_casadi.parse_scenario(None, {"controller.controllers": ["smbc"]}).to_dict()
    assert "estimators" not in defaults  # recorded only where given


def test_the_controller_takes_the_options(model, plugin):
    sc = mmbc_casadi.parse_scenario(None, {"controller.controllers": [f"{plugin / 'toward.py'}:Toward"]})
    cls = mmbc_casadi.estimators.lookup(sc.controller.controllers[0])
    move = Trajectory.rest_to_rest(np.radians([0.0, -135.0, 135.0]), np.radians([90.0, -90.0, 45.0]), 1.5)
    ctrl = Controller(model, move, estimator=cls, options={"target_kg": 3.0, "share": 1.0})
    ctrl.step(ctrl.desired[0])
    ctrl.step(ctrl.desired[0])
    assert ctrl.estimate == 3.0
    assert Controller(model, move, estimator=cls).options == cls.Options()  # the defaults


@pytest.mark.parametrize(("table", "message"), [
    ("speed = 2.0", r'^estimators\..*toward\.py:Toward\.speed: unknown option; allowed: target_kg, share'),
    ("share = 3.0", r"^estimators\..*toward\.py:Toward: share: must be in \(0, 1\], got 3\.0"),
])
def test_bad_options_are_named(plugin, table, message):
    (plugin / "s.toml").write_text(f'[controller]\ncontrollers = ["toward.py:Toward"]\n'
                                   f'[estimators."toward.py:Toward"]\n{table}\n')
    with pytest.raises(ValidationError, match=message):
        mmbc_casadi.parse_scenario(plugin / "s.toml")


def test_options_for_an_estimator_that_takes_none_or_is_not_run(model):
    with pytest.raises(ValidationError, match=r"^estimators\.mmbc: 'mmbc' takes no options of its own"):
        mmbc_casadi.parse_scenario(None, {"estimators": {"mmbc": {"gain": 1.0}}})
    with pytest.raises(ValidationError, match=r"^estimators\.imm: is not one of controller\.controllers"):
        mmbc_casadi.parse_scenario(None, {"estimators": {"imm": {}}})
    move = Trajectory.rest_to_rest(np.zeros(3), np.radians([10.0, 0.0, 0.0]), 1.0)
    with pytest.raises(ValidationError, match=r"^options: 'mmbc' takes no options of its own"):
        Controller(model, move, options={"bank_kg": [0, 1]})
