"""``simulate``: every controller of a scenario over the same trajectory, payload and noise.

Each controller runs on the same noise sequence (same seed) in one of two engines that
share every formula (compiled kernels built from one set of CasADi expressions):
:mod:`.python_engine` (a kernel per part, any estimator) and :mod:`.fused` (each control
sample one compiled call).  Errors are desired minus actual position, e = q_des - q.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from mmbc_casadi.config.scenario import Scenario, parse_scenario
from mmbc_casadi.errors import SimulationError, ValidationError
from mmbc_casadi.estimators.registry import lookup
from mmbc_casadi.loop import fused, python_engine
from mmbc_casadi.loop.motion import desired_motion
from mmbc_casadi.loop.results import LOCK_TOLERANCE_KG, Result, Run
from mmbc_casadi.model import Model, load_model
from mmbc_casadi.sim.controller import design_gains, desired_terms
from mmbc_casadi.sim.plant import draw_torque_noise, payload_schedule

__all__ = ["ENGINES", "LOCK_TOLERANCE_KG", "BankRangeWarning", "Result", "Run", "check_diverged", "check_saturation",
           "check_torque_feasible", "desired_motion", "simulate"]

MAX_JOINT_SPEED = 50.0
"""rad/s; beyond it the simulation is declared diverged."""

MAX_TRACKING_ERROR = math.radians(45.0)
"""rad; a tracking error beyond it means the loop is unstable: the run stops with an error."""

MAX_SATURATED_SHARE = 0.5
"""A run whose applied torque sits at a limit in more than this share of its samples has failed."""

ENGINES = ("auto", "python", "fused")


def simulate(scenario: Scenario | Mapping[str, Any] | str | Path | None = None, model: Model | None = None,
             engine: str = "auto", plant: str | None = None, **overrides: Any) -> Result:
    """Run every controller of a scenario.

    Parameters
    ----------
    scenario : Scenario, str, Path, Mapping or None
        A scenario, a scenario file, a mapping of its tables (validated as a file is), or None
        for the defaults.
    model : Model, optional
        The arm, if already loaded (else the scenario's ``model``).
    engine : {"auto", "python", "fused"}
        ``"python"``: a kernel per part, the bank's filters one by one, any estimator.
        ``"fused"``: each whole control sample one compiled call (the default estimator
        configuration, 10 RK4 sub-steps and the package's plant; the same numbers).  ``"auto"``: fused
        where it applies.
    plant : {"package", "mujoco"}, optional
        The simulated arm, overriding the scenario's ``simulation.plant``: the package's own model, or
        MuJoCo built from the arm's URDF (URDF arms only, the python engine).
    **overrides
        Dotted-name overrides with ``__`` for the dot, e.g. ``payload__mass_kg=3.0``.

    Returns
    -------
    Result
        Every controller's time series and the metrics.

    Raises
    ------
    ValidationError
        Bad scenario, engine or override (before anything runs), or an infeasible trajectory.
    SimulationError
        A run diverged, its estimator's state stopped being finite, or its torque saturated in most
        samples (:data:`MAX_SATURATED_SHARE`).
    """
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ValidationError("engine", f"got {engine!r}; allowed: {', '.join(ENGINES)}")
    if scenario is not None and not isinstance(scenario, (Scenario, Mapping, str, Path)):
        raise ValidationError("scenario", f"expected a Scenario, a mapping of its tables, a scenario file or None, "
                              f"got {type(scenario).__name__} {scenario!r:.60}")
    if model is not None and not isinstance(model, Model):
        raise ValidationError("model", f"expected a Model (load_model(...)) or None, got {type(model).__name__}")
    dotted = {k.replace("__", "."): v for k, v in overrides.items()}
    if plant is not None:
        dotted["simulation.plant"] = plant
    sc = scenario if isinstance(scenario, Scenario) and not dotted else parse_scenario(scenario, dotted)
    if model is None:
        model = load_model(sc.model)
    else:
        sc.check_arm(model.params)
    sim, ctl = sc.simulation, sc.controller
    estimators = {name: lookup(name) for name in ctl.controllers}
    t, desired = desired_motion(sc)
    dt, steps = 1.0 / sim.sample_rate_hz, len(t) - 1
    check_torque_feasible(model, sc, t, *desired)
    warn_beyond_bank(sc)
    if engine == "auto":
        engine = "python" if fused.unsupported(sc, estimators) else "fused"
    elif engine == "fused":
        fused.check(sc, estimators)
    run_controller = fused.run_controller if engine == "fused" else python_engine.run_controller
    gains = design_gains(model, desired[0], ctl.natural_frequency_rad_s, ctl.damping_ratio, dt)
    truth = payload_schedule(sc.payload, t)
    terms = desired_terms(model, *desired, sim.friction)  # once per run: what depends on the desired motion alone
    result = Result(sc, gains)
    for name, cls in estimators.items():
        noise = draw_torque_noise(np.random.default_rng(sim.seed), steps, model.n, sim.torque_noise, dt)
        logs = run_controller(cls, model, sc, gains, desired, terms, truth, noise, dt)
        check_diverged(name, t, logs.x, desired[0])
        check_saturation(name, t, logs.tau, model.params.array("torque_limit_nm"))
        result.runs[name] = Run(name, t, logs.x[:, :model.n], desired[0], logs.tau, truth, logs.a_hat, logs.p,
                                logs.saturated, logs.offset, q_measured=logs.q_meas, qd_des=desired[1],
                                qdd_des=desired[2])
    return result


def check_torque_feasible(model: Model, scenario: Scenario, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
                          qdd: np.ndarray) -> None:
    """Reject a trajectory whose inverse dynamics exceed a joint's torque limit (heaviest payload).

    The desired motion ``q``, ``qd``, ``qdd`` at the samples ``t`` is checked, and the scenario's profile
    between them too, at the plant's RK4 sub-steps (``simulation.substeps`` a period): a move of a
    period or two has its peak between two samples.
    """
    a = max([scenario.payload.mass_kg] + [e.mass_kg for e in scenario.payload.events])
    limit = model.params.array("torque_limit_nm")
    move = t[t <= scenario.trajectory.duration_s + t[1] - t[0]] if len(t) > 1 else t  # after it, at rest
    fine = np.linspace(0.0, move[-1], (len(move) - 1) * scenario.simulation.substeps + 1)
    for times, desired in ((t, (q, qd, qdd)), (fine, scenario.trajectory.motion().table(fine))):
        _check_torque(model, scenario, a, limit, times, *desired)


def _check_torque(model: Model, scenario: Scenario, a: float, limit: np.ndarray, t: np.ndarray, q: np.ndarray,
                  qd: np.ndarray, qdd: np.ndarray) -> None:
    """:func:`check_torque_feasible` at the times ``t`` (s): the first joint and time above its limit (N m)."""
    (tau,) = model.along("inverse_dynamics", q=q, qdot=qd, qddot=qdd, payload=a,
                         friction=scenario.simulation.friction)
    over = np.argwhere(np.abs(tau) > limit)
    if len(over):
        k, i = (int(v) for v in over[0])
        raise ValidationError("trajectory", f"joint {i + 1} needs {abs(tau[k, i]):.1f} N m at t = {t[k]:.3f} s with "
                              f"{a:g} kg, above its limit of {limit[i]:g} N m; slow the move or lighten the payload")


class BankRangeWarning(UserWarning):
    """A payload of the run is above the bank's top hypothesis: MMBC's estimate cannot reach it."""


BANK_CONTROLLERS = ("mmbc", "mmbc-centroid")
"""The controllers whose estimate, in the absolute reading, lies within ``estimator.bank_kg``."""


def warn_beyond_bank(sc: Scenario) -> None:
    """Warn when a payload of the run is heavier than the bank's top hypothesis (absolute reading): MMBC's estimate
    cannot pass that hypothesis, so the run measures the bank's range, not the estimator."""
    est = sc.estimator
    if est.reading != "absolute" or not set(BANK_CONTROLLERS) & set(sc.controller.controllers):
        return
    heaviest, top = max([sc.payload.mass_kg] + [e.mass_kg for e in sc.payload.events]), max(est.bank_kg)
    if heaviest > top:
        warnings.warn(f"the payload reaches {heaviest:g} kg, above the bank's top hypothesis {top:g} kg: MMBC's "
                      f"estimate stops at {top:g} kg; give estimator.bank_kg hypotheses up to {heaviest:g} kg",
                      BankRangeWarning, stacklevel=3)


def check_saturation(name: str, t: np.ndarray, tau: np.ndarray, limit: np.ndarray) -> None:
    """Raise a SimulationError when the applied torque sat at a limit in more than MAX_SATURATED_SHARE of the samples.

    A loop saturated most of the time is bang-bang control, not the controller under study: its
    numbers are not a result.  ``tau`` is the (samples, n) applied torque (N m), ``limit`` the
    joints' limits (N m).
    """
    at_limit = (np.abs(tau) >= limit * (1 - 1e-12)).any(axis=1)
    count = int(at_limit.sum())
    if count <= MAX_SATURATED_SHARE * len(t):
        return
    k = int(np.argmax(at_limit))
    joint = int(np.argmax(np.abs(tau[k]) / limit)) + 1
    raise SimulationError(f"{name}: the torque saturated in {count} of {len(t)} samples (more than "
                          f"{MAX_SATURATED_SHARE:.0%}), the first at t = {t[k]:.4f} s (joint {joint}): bang-bang "
                          "control, not a result; lower the gains or slow the move")


def check_diverged(name: str, t: np.ndarray, x: np.ndarray, q_des: np.ndarray) -> None:
    """Raise a SimulationError naming the first time and the cause where a run ran away.

    ``x`` is the (samples, 2n) plant state and ``q_des`` the desired angles.  Checked once,
    on the whole run, before anything is written: a diverged run's numbers never reach a file.
    """
    n = q_des.shape[1]
    speed = np.abs(x[:, n:]).max(axis=1)
    err = np.abs(q_des - x[:, :n])
    bad = ~np.isfinite(x).all(axis=1) | (speed >= MAX_JOINT_SPEED) | (err.max(axis=1) >= MAX_TRACKING_ERROR)
    if not bad.any():
        return
    k = int(np.argmax(bad))
    if not np.isfinite(x[k]).all():
        cause = "the state is not finite"
    elif speed[k] >= MAX_JOINT_SPEED:
        cause = f"joint {int(np.argmax(np.abs(x[k, n:]))) + 1} reached {speed[k]:.3g} rad/s"
    else:
        cause = f"the tracking error of joint {int(np.argmax(err[k])) + 1} reached {math.degrees(err[k].max()):.1f} deg"
    raise SimulationError(f"{name}: the simulation diverged at t = {t[k]:.4f} s ({cause}); "
                          "check the gains and the sample rate")

