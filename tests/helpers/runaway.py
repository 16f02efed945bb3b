"""An estimator whose estimate stops being finite half-way through a run: a run that fails at run time."""

from __future__ import annotations

from mmbc_casadi.estimators import Estimator


class Runaway(Estimator):
    """a_hat = 0 kg, then NaN from t = 0.5 s on."""

    @classmethod
    def from_setup(cls, setup):
        return cls()

    def update(self, sample):
        if sample.t >= 0.5:
            self.estimate = float("nan")
        return self.estimate
