"""mmbc-casadi: Multiple Model-Based Control of robot arms with CasADi-generated C kernels.

``load_model("puma560")`` gives the arm's dynamics; ``simulate(...)`` runs the closed loop.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"
__all__ = ["Model", "__version__", "load_model", "load_scenario", "simulate"]

_LAZY = {"Model": "model", "load_model": "model", "load_scenario": "config.scenario", "simulate": "loop.closed_loop"}


def __getattr__(name: str) -> Any:  # lazy, so `python -m mmbc_casadi.codegen` imports nothing it does not need
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'mmbc_casadi' has no attribute {name!r}")
