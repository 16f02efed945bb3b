"""Random feasible scenarios of the PUMA, shared by the engine and controller tests."""

from __future__ import annotations

import numpy as np

import mmbc_casadi
from mmbc_casadi.errors import SimulationError, ValidationError

MAX_DRAWS = 50
"""Draws before :func:`random_scenario` gives up: a generator whose every draw is refused fails, never hangs."""


def random_scenario(rng: np.random.Generator, params, controllers: list[str] | None = None):
    """A feasible random scenario (a move in the workspace, payloads 0-5 kg, a drop or pick-up or none) and its
    Python-engine result."""
    lim = np.degrees(params.joint_limits)
    for _ in range(MAX_DRAWS):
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
        if controllers is not None:
            overrides["controller.controllers"] = controllers
        try:
            sc = mmbc_casadi.parse_scenario(None, overrides)
            return sc, mmbc_casadi.simulate(sc, engine="python")
        except (ValidationError, SimulationError):  # infeasible or unstable draw: draw again
            continue
    raise AssertionError(f"no feasible scenario in {MAX_DRAWS} draws")
