"""The fused MMBC step from Python: one compiled call per control sample.

``mmbc_step_k<K>`` (see :mod:`.expressions`) does in C what :class:`~.estimator.DeltaMMAE`
and :class:`~.controller.ControlLaw` do together, for the default estimator configuration.
:class:`FusedMMBC` binds it with two sets of state buffers used in turn (ping-pong), so a
sample copies only the new measurements in.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .controller import Gains
from .errors import ValidationError
from .kernels import FUSED_BANK_SIZES
from .model import Model

_STATE = (("bank_xhat", "bank_xhat_new"), ("P", "P_new"), ("log_p", "log_p_new"), ("support", "support_new"),
          ("best", "best_new"), ("payload", "payload_new"))


def unsupported(estimator: Mapping[str, Any]) -> str | None:
    """Why the fused step cannot run this ``[estimator]`` table, or None if it can."""
    if estimator["reading"] != "absolute":
        return "estimator.reading must be 'absolute'"
    if estimator["model_payload"] != "estimate":
        return "estimator.model_payload must be 'estimate'"
    if len(estimator["bank_kg"]) not in FUSED_BANK_SIZES:
        return f"the bank must have K in {FUSED_BANK_SIZES} hypotheses, not {len(estimator['bank_kg'])}"
    return None


class FusedMMBC:
    """MMBC (bank + estimate + eq. 18) as one compiled call per sample."""

    def __init__(self, model: Model, gains: Gains, estimator: Mapping[str, Any], dt: float, friction: bool,
                 initial_estimate: float) -> None:
        reason = unsupported(estimator)
        if reason:
            raise ValidationError("engine", f"'fused' runs the default estimator configuration only: {reason}")
        n, bank = model.n, np.array(estimator["bank_kg"], dtype=float)
        k = len(bank)
        name = f"mmbc_step_k{k}"
        self.K = k
        states = [{}, {}]
        for side in (0, 1):
            b = states[side]
            b["bank_xhat"] = np.zeros((2 * n, k), order="F")
            b["P"] = np.zeros((2 * n, 2 * n), order="F")
            b["log_p"] = np.full(k, -np.log(k))
            b["support"] = np.zeros(k)
            b["best"] = np.array([-1.0])
            b["payload"] = np.array([float(initial_estimate)])
        fit = np.asfortranarray(np.linalg.pinv(np.vander(bank, 3))) if k >= 3 else np.zeros((3, k), order="F")
        memory = np.exp(-dt / estimator["likelihood_memory_s"])
        shared = {p: np.zeros(n) for p in ("q_meas", "q_prev", "qd_prev", "tau_prev", "qdd_des_prev", "q_des",
                                            "qd_des", "qdd_des")}
        qn = np.broadcast_to(np.asarray(estimator["process_noise"], dtype=float), (n,)).copy()
        const = {"bank_kg": bank, "fit": fit, "kp": np.array(gains.kp, dtype=float),
                 "kv": np.array(gains.kv, dtype=float), "qw": qn, "dt": np.array([dt]),
                 "r_var": model.params.quantum**2 / 12.0, "friction_scale": np.array([1.0 if friction else 0.0]),
                 "floor": np.array([estimator["probability_floor"]]), "memory": np.array([memory]),
                 "forcing": np.array([1.0 if estimator["forcing"] else 0.0]),
                 "interpolate": np.array([1.0 if estimator["estimate"] == "interpolated" else 0.0])}
        self.probabilities = np.zeros(k)
        self.qd_est = np.zeros(n)
        self.tau = np.zeros(n)
        outs = {"probabilities": self.probabilities, "qd_est": self.qd_est, "tau": self.tau}
        self._bindings = []
        for side in (0, 1):
            given = {**shared, **const, **outs}
            for inp, out in _STATE:
                given[inp], given[out] = states[side][inp], states[1 - side][inp]
            self._bindings.append(model.kernels.fresh(name, **given))
        self._states = states
        self._side = 0
        self.inputs = shared  # write the sample's measurements and trajectory here, then call

    @property
    def estimate(self) -> float:
        return float(self._states[self._side]["payload"][0])

    def __call__(self) -> np.ndarray:
        """Run one sample from ``self.inputs``; return the eq.-18 torque (the buffer: copy to keep)."""
        self._bindings[self._side]()
        self._side = 1 - self._side
        return self.tau
