"""The fused engine: each control sample of a controller is one compiled call.

``sample_smbc`` and ``sample_mmbc_k<K>`` (see :mod:`.expressions`) do in C what the
Python loop of :mod:`.closed_loop` does with the plant, the controller and the bank:
measure, estimate, compute eq. 18, saturate, add the noise and integrate the period.
Their inputs and outputs point straight into the run's log arrays, one row per sample
(the bank's state is logged too: sample k reads row k - 1 and writes row k), and the
pointer tables of all samples are computed before the run, so a sample copies nothing
through Python.  The results equal the Python loop's (a test checks 1e-9).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from mmbc_casadi.errors import ValidationError
from mmbc_casadi.estimators.delta_mmae import filter_constants
from mmbc_casadi.kernels.declaration import FUSED_BANK_SIZES, PLANT_SUBSTEPS
from mmbc_casadi.model import Model
from mmbc_casadi.sim.controller import Gains


def unsupported(scenario: Mapping[str, Any]) -> str | None:
    """Why the fused engine cannot run this scenario, or None if it can."""
    est = scenario["estimator"]
    if scenario["simulation"]["substeps"] != PLANT_SUBSTEPS:
        return f"simulation.substeps must be {PLANT_SUBSTEPS}"
    if scenario["payload"]["offset_m"]:
        return "payload.offset_m must be 0"
    others = [c for c in scenario["controller"]["controllers"] if c not in ("mmbc", "smbc", "smbc-informed")]
    if others:
        return f"{', '.join(others)} run in the python engine only"
    if "mmbc" not in scenario["controller"]["controllers"]:
        return None
    if est["reading"] != "absolute":
        return "estimator.reading must be 'absolute'"
    if est["model_payload"] != "estimate":
        return "estimator.model_payload must be 'estimate'"
    if len(est["bank_kg"]) not in FUSED_BANK_SIZES:
        return f"the bank must have K in {FUSED_BANK_SIZES} hypotheses, not {len(est['bank_kg'])}"
    return None


def check(scenario: Mapping[str, Any]) -> None:
    reason = unsupported(scenario)
    if reason:
        raise ValidationError("engine", f"'fused' runs the default estimator configuration only: {reason}")


def run_controller(name: str, model: Model, sc: Mapping[str, Any], gains: Gains, q_des: np.ndarray,
                   qd_des: np.ndarray, qdd_des: np.ndarray, truth: np.ndarray, noise: np.ndarray,
                   dt: float) -> dict[str, Any]:
    """Run one controller; return its logs: x (samples, 2n), a_hat, tau (applied), p (MMBC), saturated."""
    sim, ctl, est = sc["simulation"], sc["controller"], sc["estimator"]
    n, steps = model.n, len(q_des) - 1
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
    a0 = ctl["initial_estimate_kg"] if name == "mmbc" else ctl["fixed_estimate_kg"]
    a_hat, a_prev = padded((), a0)
    sat = np.zeros(steps + 1)
    noise = np.vstack([noise, np.zeros((1, n))])  # the last sample integrates a period nobody logs
    per_sample = {"x": x, "x_next": x_next, "q_meas": q_meas, "qd_est": qd_est, "tau_applied": tau,
                  "saturated": sat, "q_des": np.ascontiguousarray(q_des, dtype=float),
                  "qd_des": np.ascontiguousarray(qd_des, dtype=float), "qdd_des": qdd,
                  "payload_true": np.ascontiguousarray(truth, dtype=float), "noise": noise}
    common = {"kp": np.array(gains.kp, dtype=float), "kv": np.array(gains.kv, dtype=float), "dt": np.array([dt]),
              "friction_scale": np.array([1.0 if sim["friction"] else 0.0]), "quantum": model.params.quantum.copy(),
              "quantize": np.array([1.0 if sim["quantization"] else 0.0]),
              "limit": model.params.array("torque_limit_nm")}
    smbc = model.kernels.fresh("sample_smbc", **common, first=np.ones(1))
    logs: dict[str, Any] = {"x": x, "a_hat": a_hat, "tau": tau, "p": None}

    smbc_ports = {**per_sample, "q_prev": q_prev}
    if name != "mmbc":
        payload = per_sample["payload_true"] if name == "smbc-informed" else a_hat
        smbc.schedule({**smbc_ports, "payload": payload}, 0, 0)
        smbc.point("first", np.zeros(1))
        smbc.schedule({**smbc_ports, "payload": payload}, 1, steps)
        if name == "smbc-informed":
            a_hat[:] = truth
        logs["saturated"] = int(sat.sum())
        return logs

    bank = np.array(est["bank_kg"], dtype=float)
    kk = len(bank)
    p = np.zeros((steps + 1, kk))
    p[0] = 1.0 / kk
    # The bank's state is logged too: sample k reads row k - 1 and writes row k, so no state is copied.
    xh, xh_prev = padded((2 * n * kk,))
    cov, cov_prev = padded((4 * n * n,))
    log_p, log_p_prev = padded((kk,))
    log_p[0] = -np.log(kk)
    sup, sup_prev = padded((kk,))
    best, best_prev = padded((), -1.0)
    fit = np.linalg.pinv(np.vander(bank, 3)) if kk >= 3 else np.zeros((3, kk))
    const = {**common, "bank_kg": bank, "fit": np.asfortranarray(fit),
             **filter_constants(model, gains, est["process_noise"], dt, sim["friction"], est["measured_joints"]),
             "floor": np.array([est["probability_floor"]]),
             "memory": np.array([np.exp(-dt / est["likelihood_memory_s"])]),
             "forcing": np.array([1.0 if est["forcing"] else 0.0]),
             "interpolate": np.array([1.0 if est["estimate"] == "interpolated" else 0.0])}
    mmbc = model.kernels.fresh(f"sample_mmbc_k{kk}", **const)
    smbc.schedule({**smbc_ports, "payload": a_hat}, 0, 0)  # sample 0: no history yet, eq. 18 with the initial a_hat
    mmbc.schedule({**per_sample, "q_prev": q_prev, "qd_prev": qd_prev, "tau_prev": tau_prev, "qdd_des_prev": qdd_prev,
                   "payload": a_prev, "payload_new": a_hat, "probabilities": p, "bank_xhat": xh_prev,
                   "bank_xhat_new": xh, "P": cov_prev, "P_new": cov, "log_p": log_p_prev, "log_p_new": log_p,
                   "support": sup_prev, "support_new": sup, "best": best_prev, "best_new": best}, 1, steps)
    logs["p"] = p
    logs["saturated"] = int(sat.sum())
    return logs
