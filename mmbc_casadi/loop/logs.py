"""The per-sample logs of one controller's run, filled by either engine."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mmbc_casadi.estimators.base import Estimator

if TYPE_CHECKING:
    from mmbc_casadi.loop.controller import Controller


@dataclass(eq=False)
class Logs:
    """One row per control sample.

    Attributes
    ----------
    x : ndarray, shape (samples, 2n)
        Plant state [q; qdot] at each sample (rad, rad/s).
    a_hat : ndarray, shape (samples,)
        The payload estimate eq. (18) used (kg).
    tau : ndarray, shape (samples, n)
        Applied torque, after saturation, before noise (N m).
    p : ndarray, shape (samples, K), or None
        Hypothesis probabilities, for estimators that have them.
    offset : ndarray, shape (samples,), or None
        The offset estimate eq. (18) used (m), for controllers that use one.
    saturated : int
        Samples with a saturated joint torque.
    q_meas : ndarray, shape (samples, n), or None
        The encoders' reading at each sample (rad).
    """

    x: np.ndarray
    a_hat: np.ndarray
    tau: np.ndarray
    p: np.ndarray | None = None
    offset: np.ndarray | None = None
    saturated: int = 0
    q_meas: np.ndarray | None = None

    @classmethod
    def allocate(cls, samples: int, n: int, probabilities: np.ndarray | None, uses_offset: bool) -> Logs:
        """Zeroed logs for ``samples`` samples of an ``n``-joint arm."""
        return cls(x=np.zeros((samples, 2 * n)), a_hat=np.zeros(samples), tau=np.zeros((samples, n)),
                   p=None if probabilities is None else np.zeros((samples, len(probabilities))),
                   offset=np.zeros(samples) if uses_offset else None, q_meas=np.zeros((samples, n)))

    def record(self, k: int, x: np.ndarray, est: Estimator | Controller) -> None:
        """Log sample ``k``'s state and what eq. (18) used (a controller's) or an estimator's current outputs."""
        self.x[k] = x
        self.a_hat[k] = est.estimate
        if self.p is not None:
            self.p[k] = est.probabilities
        if self.offset is not None:
            self.offset[k] = est.offset_estimate
