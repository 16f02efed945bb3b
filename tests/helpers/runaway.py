"""An estimator whose own law pushes the arm away half-way through a run: a run that fails at run time."""

from __future__ import annotations

import numpy as np

from mmbc_casadi.estimators import Estimator


class Runaway(Estimator):
    """a_hat = 0 kg and eq. (18), then from t = 0.5 s on the largest torque the motors give, away from the path."""

    @classmethod
    def from_setup(cls, setup):
        return cls()

    def __init__(self):
        self.away = False

    def update(self, sample):
        self.away = sample.t >= 0.5
        return self.estimate

    def torque(self, q, qd, q_des, qd_des, qdd_des):
        return np.full(len(q), 1e6) if self.away else None
