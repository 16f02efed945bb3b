"""The fused engine: each control sample of a controller is one compiled call.

``sample_smbc`` and ``sample_mmbc_k<K>`` (see :mod:`mmbc_casadi.kernels.expressions`) call
the same kernels as the Python engine (:mod:`.python_engine`): measure, velocity_estimate,
the bank and bank_update_k<K>, eq. 18, actuate and plant_step.  Their inputs and outputs
point straight into the run's log arrays, one row per sample (the bank's state is logged
too: sample k reads row k - 1 and writes row k), and the pointer tables of all samples are
computed before the run, so a sample copies nothing through Python.  What depends on the desired
motion alone (the payload regressor and the payload-free torque, ``desired_terms``) is computed
once before the run, as in the Python engine, and read by each sample from its row.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from mmbc_casadi.errors import SimulationError, ValidationError
from mmbc_casadi.estimators.base import Estimator, fused_family
from mmbc_casadi.estimators.delta_mmae import (
    filter_constants,
    initial_bank_state,
    initial_covariance,
    spec_bank_constants,
)
from mmbc_casadi.kernels.declaration import FUSED_BANK_SIZES, PLANT_SUBSTEPS
from mmbc_casadi.loop.logs import Logs
from mmbc_casadi.model import Model
from mmbc_casadi.sim.controller import Gains


def unsupported(scenario: Mapping[str, Any], estimators: Mapping[str, type[Estimator]]) -> str | None:
    """Why the fused engine cannot run this scenario, or None if it can.

    Parameters
    ----------
    scenario : Mapping
        The resolved scenario.
    estimators : Mapping of str to Estimator class
        Each controller of the scenario and its class.

    Returns
    -------
    str or None
        The first reason, naming the field.
    """
    est = scenario.estimator
    if scenario.simulation.plant != "package":
        return "simulation.plant must be 'package'"
    if scenario.simulation.friction_model != "smooth":
        return "simulation.friction_model must be 'smooth'"
    if scenario.simulation.substeps != PLANT_SUBSTEPS:
        return f"simulation.substeps must be {PLANT_SUBSTEPS}"
    if scenario.payload.offset_m:
        return "payload.offset_m must be 0"
    others = [name for name, cls in estimators.items() if fused_family(cls) is None]
    if others:
        return f"{', '.join(others)} run in the python engine only"
    if not any(fused_family(cls) == "mmbc" for cls in estimators.values()):
        return None
    return unsupported_estimator(est)


def unsupported_estimator(est: Any) -> str | None:
    """Why the fused MMBC step cannot run the ``[estimator]`` table ``est``, or None if it can (also the C
    controller's condition, :mod:`.export_c`)."""
    if est.reading != "absolute":
        return "estimator.reading must be 'absolute'"
    if est.friction_gate_kg:
        return "estimator.friction_gate_kg must be 0"
    if est.model_payload != "estimate":
        return "estimator.model_payload must be 'estimate'"
    if len(est.bank_kg) not in FUSED_BANK_SIZES:
        return f"the bank must have K in {FUSED_BANK_SIZES} hypotheses, not {len(est.bank_kg)}"
    return None


def check(scenario: Mapping[str, Any], estimators: Mapping[str, type[Estimator]]) -> None:
    """Raise a ValidationError (field ``engine``) when the fused engine cannot run ``scenario``."""
    reason = unsupported(scenario, estimators)
    if reason:
        raise ValidationError("engine", f"'fused' runs the default estimator configuration only: {reason}")


def mmbc_constants(model: Model, est: Any, gains: Gains, dt: float, friction: bool) -> dict[str, np.ndarray]:
    """The constant inputs of the fused MMBC step (``mmbc_step_k<K>``, ``sample_mmbc_k<K>``): the one bank
    configuration of the fused engine and of the C controller (``mmbc export-c``).

    Parameters
    ----------
    model : Model
        The arm.
    est : EstimatorSpec
        The ``[estimator]`` table.
    gains : Gains
        The PD gains.
    dt : float
        Control period (s).
    friction : bool
        The model compensates friction.

    Returns
    -------
    dict of str to ndarray
        Port name to value (matrices column-major, as the kernels read them).
    """
    return {"kp": np.array(gains.kp, dtype=float), "kv": np.array(gains.kv, dtype=float), "dt": np.array([dt]),
            **spec_bank_constants(est, dt),
            **filter_constants(model, gains, est.process_noise, dt, friction, est.measured_joints, est.filter_model),
            "forcing": np.array([1.0 if est.forcing else 0.0])}


def mmbc_start(model: Model, est: Any) -> dict[str, np.ndarray]:
    """The bank's state at t0 for the fused step, each flat in the kernels' (column-major) order: ``log_p``,
    ``support``, ``windows``, ``best`` and the filters' covariance ``P``."""
    start = initial_bank_state(len(est.bank_kg))
    return {"log_p": start["log_p"], "support": start["support"], "windows": start["windows"].ravel(order="F"),
            "best": start["best"],
            "P": initial_covariance(model.params, est.start_covariance, est.measured_joints).ravel(order="F")}


def run_controller(estimator: type[Estimator], model: Model, sc: Mapping[str, Any], gains: Gains,
                   desired: tuple[np.ndarray, np.ndarray, np.ndarray], terms: tuple[np.ndarray, np.ndarray],
                   truth: np.ndarray, noise: np.ndarray, dt: float) -> Logs:
    """Run one controller; the same parameters and logs as :func:`.python_engine.run_controller`.

    Raises
    ------
    SimulationError
        When the bank's likelihood stops being finite (e.g. a NaN measurement), naming the time.
    """
    sim, ctl, est = sc.simulation, sc.controller, sc.estimator
    q_des, qd_des, qdd_des = desired
    n, steps = model.n, len(q_des) - 1
    kind = fused_family(estimator)

    def padded(shape: tuple[int, ...], fill: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(log, behind): row k of ``behind`` is row k - 1 of ``log`` (views of one array)."""
        store = np.full((steps + 2, *shape), fill)
        return store[1:], store[:-1]

    states = np.zeros((steps + 2, 2 * n))  # row k: the state at sample k; the last row is never logged
    x, x_next = states[:-1], states[1:]
    x[0, :n] = q_des[0]
    q_meas, q_prev = padded((n,))
    qd_est, qd_prev = padded((n,))
    tau, tau_prev = padded((n,))
    qdd, qdd_prev = padded((n,))
    qdd[:] = qdd_des
    qs, qs_prev = padded((n,))
    qs[:] = q_des
    vs, vs_prev = padded((n,))
    vs[:] = qd_des
    yps, yps_prev = padded((n,))  # the desired motion's regressor and payload-free torque (desired_terms)
    yps[:] = terms[0]
    tds, tds_prev = padded((n,))
    tds[:] = terms[1]
    a0 = {"mmbc": ctl.initial_estimate_kg, "smbc": ctl.fixed_estimate_kg}.get(kind, 0.0)
    a_hat, a_prev = padded((), a0)
    first = np.zeros(steps + 1)
    first[0] = 1.0
    sat = np.zeros(steps + 1)
    per_sample = {"x": x, "x_next": x_next, "q_meas": q_meas, "qd_est": qd_est, "tau_applied": tau,
                  "saturated": sat, "q_des": qs, "qd_des": vs, "qdd_des": qdd,
                  "payload_true": np.ascontiguousarray(truth, dtype=float), "first": first, "q_prev": q_prev,
                  "noise": np.vstack([noise, np.zeros((1, n))])}  # the last sample integrates a period nobody logs
    common = {"kp": np.array(gains.kp, dtype=float), "kv": np.array(gains.kv, dtype=float), "dt": np.array([dt]),
              "friction_scale": np.array([1.0 if sim.friction else 0.0]), "quantum": model.params.quantum.copy(),
              "quantize": np.array([1.0 if sim.quantization else 0.0]),
              "limit": model.params.array("torque_limit_nm")}
    logs = Logs(x=x, a_hat=a_hat, tau=tau, offset=np.zeros(steps + 1) if estimator.uses_offset else None,
                q_meas=q_meas)

    if kind != "mmbc":
        if kind == "smbc-informed":
            a_hat[:] = truth
        smbc = model.kernels.fresh("sample_smbc", **common)
        smbc.schedule({**per_sample, "payload": a_hat}, 0, steps)
        logs.saturated = int(sat.sum())
        return logs

    bank = np.array(est.bank_kg, dtype=float)
    kk = len(bank)
    p = np.zeros((steps + 1, kk))
    # The bank's state is logged too: sample k reads row k - 1 and writes row k, so no state is copied.
    start = mmbc_start(model, est)
    xh, xh_prev = padded((2 * n * kk,))
    cov, cov_prev = padded((4 * n * n,))
    log_p, log_p_prev = padded((kk,))
    sup, sup_prev = padded((kk,))
    win, win_prev = padded((start["windows"].size,))
    best, best_prev = padded((), float(start["best"][0]))
    log_p_prev[0], sup_prev[0], win_prev[0] = start["log_p"], start["support"], start["windows"]
    cov_prev[0] = start["P"]
    valid = np.zeros(steps + 1)
    const = {**common, **mmbc_constants(model, est, gains, dt, sim.friction)}
    mmbc = model.kernels.fresh(f"sample_mmbc_k{kk}", **const)
    mmbc.schedule({**per_sample, "qd_prev": qd_prev, "tau_prev": tau_prev, "qdd_des_prev": qdd_prev,
                   "yp_des_prev": yps_prev, "tau_des0_prev": tds_prev, "yp_des": yps, "tau_des0": tds,
                   "q_des_prev": qs_prev, "qd_des_prev": vs_prev,
                   "payload": a_prev, "payload_new": a_hat, "probabilities": p, "bank_xhat": xh_prev,
                   "bank_xhat_new": xh, "P": cov_prev, "P_new": cov, "log_p": log_p_prev, "log_p_new": log_p,
                   "support": sup_prev, "support_new": sup, "windows": win_prev, "windows_new": win,
                   "best": best_prev, "best_new": best,
                   "valid": valid}, 0, steps)
    bad = np.flatnonzero(valid != 1.0)
    if len(bad):
        raise SimulationError(f"{estimator.name}: t = {bad[0] * dt:.4f} s: a filter gave a non-finite likelihood "
                              "(a non-finite measurement, or its covariance lost positive definiteness)")
    logs.p = p
    logs.saturated = int(sat.sum())
    return logs
