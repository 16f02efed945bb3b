"""mmbc-casadi: Multiple Model-Based Control of robot arms with CasADi-generated C kernels.

``load_model("puma560")`` gives the arm's dynamics (``"ur5"``, ``"panda"`` or a URDF: any serial arm);
``casadi_model(...)`` the same model as CasADi expressions and Functions; ``simulate(...)`` runs the closed
loop and returns a :class:`Result`; ``simulate("fig4")`` runs a shipped scenario by name (:func:`shipped_files`);
``Controller(model, Trajectory.rest_to_rest(...))`` is the same controller and estimator for a loop of your own
(a real arm, another simulator): ``tau = ctrl.step(q_measured)`` once per sample.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"
_LAZY = {
    "Model": "model", "load_model": "model", "casadi_model": "casadi_api", "CasadiModel": "casadi_api",
    "Scenario": "config.scenario", "load_scenario": "config.scenario", "parse_scenario": "config.scenario",
    "shipped_files": "config.scenario",
    "simulate": "loop.closed_loop", "Result": "loop.results", "Run": "loop.results",
    "Controller": "loop.controller", "Trajectory": "sim.trajectory", "ControlSettings": "config.settings",
    "Gains": "sim.controller", "design_gains": "sim.controller",
    "Estimator": "estimators.base", "register": "estimators.registry",
    "MMBCError": "errors", "ValidationError": "errors", "KernelError": "errors", "SimulationError": "errors",
    "KernelBackendWarning": "runtime.loader",
}
"""The public names, each imported from its module at first use."""

__all__ = ["__version__", *sorted(_LAZY)]


def __getattr__(name: str) -> Any:  # lazy, so `python -m mmbc_casadi.codegen` imports nothing it does not need
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'mmbc_casadi' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
