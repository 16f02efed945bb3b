"""What a controller and its estimator are configured by, apart from the plant and the motion.

A :class:`ControlSettings` is the part of a scenario a controller on a real arm needs: the
``[controller]``, ``[estimator]`` and ``[comparators]`` tables, the control rate and whether
the controller's model compensates friction.  It is validated by the same table checks as a
scenario file (:mod:`.scenario`), against the arm it will run on, and holds no payload truth,
no plant noise and no simulated duration.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from mmbc_casadi.arm.params import ArmParams
from mmbc_casadi.config.scenario import (
    Comparators,
    Controller,
    EstimatorSpec,
    Scenario,
    Simulation,
    _Arm,
    _defaults,
    merge,
)
from mmbc_casadi.errors import ValidationError

OPTION_TABLES = ("controller", "estimator", "comparators")
"""The scenario tables a controller's ``settings`` may give (the same keys as in a scenario file)."""


@dataclass(frozen=True, kw_only=True)
class ControlSettings:
    """The validated configuration of one controller and its estimator.

    Attributes
    ----------
    controller : Controller
        The ``[controller]`` table: PD design, initial and fixed estimates; ``controllers``
        names the one estimator.
    estimator : EstimatorSpec
        The ``[estimator]`` table: the Delta-MMAE bank (and the centroid bank).
    comparators : Comparators
        The ``[comparators]`` table: the comparison schemes' options.
    sample_rate_hz : float
        Control rate (Hz).
    friction : bool
        The controller's model compensates the arm's friction (eq. 18 and the filters).
    """

    controller: Controller
    estimator: EstimatorSpec
    comparators: Comparators
    sample_rate_hz: float
    friction: bool

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return 1.0 / self.sample_rate_hz

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> ControlSettings:
        """The settings of a scenario's controllers.

        Parameters
        ----------
        scenario : Scenario
            A validated scenario.

        Returns
        -------
        ControlSettings
            Its ``[controller]``, ``[estimator]`` and ``[comparators]`` tables, rate and friction switch.
        """
        return cls(controller=scenario.controller, estimator=scenario.estimator, comparators=scenario.comparators,
                   sample_rate_hz=scenario.simulation.sample_rate_hz, friction=scenario.simulation.friction)

    @classmethod
    def build(cls, params: ArmParams, estimator: str, *, rate_hz: float = 142.0, friction: bool = True,
              tables: Mapping[str, Any] | None = None) -> ControlSettings:
        """Validate one estimator's settings for the arm ``params``, as a scenario file's tables are.

        Parameters
        ----------
        params : ArmParams
            The arm the controller runs on (joint count, payload range).
        estimator : str
            A registered estimator name, or ``module:Class`` / ``file.py:Class``.
        rate_hz : float
            Control rate (Hz), in [1, 10000].
        friction : bool
            Compensate the arm's friction.
        tables : Mapping, optional
            Tables of scenario fields, any of :data:`OPTION_TABLES`, e.g.
            ``{"estimator": {"bank_kg": [0, 1, 2, 3]}, "controller": {"initial_estimate_kg": 1.0}}``;
            a missing field takes its default.

        Returns
        -------
        ControlSettings
            Validated.

        Raises
        ------
        ValidationError
            A bad rate, estimator name or option, named as in a scenario file (``estimator.bank_kg``, ...).
        """
        given = {} if tables is None else tables
        if not isinstance(given, Mapping):
            raise ValidationError("settings", f"expected a mapping of tables ({', '.join(OPTION_TABLES)}), "
                                  f"got {type(given).__name__}")
        for table in given:
            if table not in OPTION_TABLES:
                raise ValidationError(f"settings.{table}", f"unknown table; allowed: {', '.join(OPTION_TABLES)}")
        if isinstance(given.get("controller"), Mapping) and "controllers" in given["controller"]:
            raise ValidationError("settings.controller.controllers", "name the estimator with estimator=..., not here")
        tables = merge({k: _defaults()[k] for k in OPTION_TABLES}, given)
        tables["controller"]["controllers"] = [estimator]
        checked = Simulation(sample_rate_hz=rate_hz, friction=friction)._checked()
        arm = _Arm.of(params)
        controller = Controller(**tables["controller"])._checked(arm, checked)
        return cls(controller=controller,
                   estimator=EstimatorSpec(**tables["estimator"])._checked(arm, controller.controllers),
                   comparators=Comparators(**tables["comparators"])._checked(),
                   sample_rate_hz=checked.sample_rate_hz, friction=checked.friction)
