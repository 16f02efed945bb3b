"""The model-based controller of eq. (18) and its constant PD gains.

tau = M(q; a_hat) qdd_des + C(q, qdot; a_hat) qdot + g(q; a_hat) + friction(qdot_des)
      + Kv (qdot_des - qdot) + Kp (q_des - q)

with q the measured (quantized) positions and qdot their backward difference over one
control period.  Kp = wn^2 J_min, Kv = 2 zeta wn J_min per joint, J_min the smallest
diagonal entry of M(q; 0) along the trajectory: critical damping (zeta = 1) in the
minimal-inertia configuration with no payload, as the paper's gains were designed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mmbc_casadi.model import Model


@dataclass(frozen=True)
class Gains:
    kp: np.ndarray  # N m / rad
    kv: np.ndarray  # N m s / rad
    j_min: np.ndarray  # kg m^2, the inertia they were designed for


def design_gains(model: Model, q_path: np.ndarray, natural_frequency: float, damping_ratio: float) -> Gains:
    """PD gains for ``natural_frequency`` (rad/s) and ``damping_ratio`` at the minimal inertia on ``q_path``."""
    (m,) = model.along("mass_matrix", q=np.asarray(q_path), payload=0.0)
    j_min = np.diagonal(m, axis1=1, axis2=2).min(axis=0)
    return Gains(kp=natural_frequency**2 * j_min, kv=2 * damping_ratio * natural_frequency * j_min, j_min=j_min)


class ControlLaw:
    """Eq. (18) through the compiled ``control_law`` kernel, with preallocated buffers."""

    def __init__(self, model: Model, gains: Gains, friction: bool, with_offset: bool = False) -> None:
        self._k = model.kernels.fresh("control_law_offset" if with_offset else "control_law")
        self._offset = self._k.inp.get("payload_offset")
        inp = self._k.inp
        inp["kp"][:] = gains.kp
        inp["kv"][:] = gains.kv
        inp["friction_scale"][:] = 1.0 if friction else 0.0
        self._q, self._qd = inp["q"], inp["qd"]
        self._qdes, self._qddes, self._qdddes = inp["q_des"], inp["qd_des"], inp["qdd_des"]
        self._a = inp["payload"]
        self._tau = self._k.out["tau"]

    def __call__(self, q: np.ndarray, qd: np.ndarray, q_des: np.ndarray, qd_des: np.ndarray,
                 qdd_des: np.ndarray, payload_estimate: float, offset_estimate: float = 0.0) -> np.ndarray:
        """Commanded torque (N m); the returned array is the kernel's buffer (copy to keep it).

        ``offset_estimate`` (m) is used only by a law built ``with_offset``."""
        self._q[:] = q
        self._qd[:] = qd
        self._qdes[:] = q_des
        self._qddes[:] = qd_des
        self._qdddes[:] = qdd_des
        self._a[0] = payload_estimate
        if self._offset is not None:
            self._offset[0] = offset_estimate
        self._k()
        return self._tau
