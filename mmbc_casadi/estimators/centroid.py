"""A two-dimensional Delta-MMAE bank over payload mass and centre-of-mass offset (the paper's section 3.3)."""

from __future__ import annotations

import numpy as np

from mmbc_casadi.estimators.base import Estimator, Sample, Setup
from mmbc_casadi.estimators.delta_mmae import BankPosterior, filter_constants
from mmbc_casadi.model import Model
from mmbc_casadi.sim.controller import Gains


class CentroidMMAE(Estimator):
    """A bank over payload mass and centre-of-mass offset.

    Filter (i, j) assumes mass a_i and offset c_j along the forearm; its forcing is the
    torque difference between that payload and the current estimate,
    -(tau_p(a_i, c_j) - tau_p(a_hat, c_hat)), from the ``payload_torque`` kernel (the offset
    enters non-linearly, so no single regressor serves).  F and G are evaluated at a_hat with
    the offset ignored.  Probabilities as in :class:`~.delta_mmae.DeltaMMAE` (the
    ``bank_update`` kernel: log domain, floor); the estimates are the posterior means of mass
    and offset.

    Parameters
    ----------
    model : Model
        The arm and its kernels.
    gains : Gains
        The PD gains of eq. (18).
    bank_kg : list of float
        The masses of the grid (kg).
    offsets_m : list of float
        The centre-of-mass offsets of the grid (m).
    dt : float
        Control period (s).
    initial_estimate : float
        a_hat at t0 (kg); the offset estimate starts at 0.
    probability_floor : float
        Lower bound of every probability, in (0, 1/K), K = len(bank_kg) len(offsets_m).
    process_noise : float or list of float
        The filters' torque-noise strength Q (N^2 m^2 s).
    friction : bool
        Whether the model has friction.
    measured_joints : list of int, optional
        Joints (1-based) whose encoders feed the bank.
    """

    name = "mmbc-centroid"  # its registry name (estimators.registry)

    uses_offset = True

    @classmethod
    def from_setup(cls, setup: Setup) -> CentroidMMAE:
        """The bank of the scenario's ``centroid_bank_kg`` x ``centroid_bank_m`` grid.

        Parameters
        ----------
        setup : Setup
            The arm, gains, period and scenario of the run.

        Returns
        -------
        CentroidMMAE
            A fresh estimator at its initial estimate.
        """
        est, sc = setup.settings.estimator, setup.settings
        return cls(model=setup.model, gains=setup.gains, bank_kg=est.centroid_bank_kg,
                   offsets_m=est.centroid_bank_m, dt=setup.dt,
                   initial_estimate=sc.controller.initial_estimate_kg,
                   probability_floor=est.probability_floor, process_noise=est.process_noise,
                   friction=sc.friction, measured_joints=est.measured_joints)

    def __init__(self, *, model: Model, gains: Gains, bank_kg: list[float], offsets_m: list[float], dt: float,
                 initial_estimate: float = 0.0, probability_floor: float = 1e-3,
                 process_noise: float | list[float] = 0.5, friction: bool = True,
                 measured_joints: list[int] | None = None) -> None:
        n = model.n
        grid = [(a, c) for a in bank_kg for c in offsets_m]
        self.K = len(grid)
        self.mass = np.array([g[0] for g in grid])
        self.offset = np.array([g[1] for g in grid])
        self.estimate, self.offset_estimate = float(initial_estimate), 0.0
        self._posterior = BankPosterior(model, self.mass, probability_floor, 1.0, dt, "mean",
                                        [f"{a:g} kg at {c:g} m" for a, c in grid])
        self.probabilities, self.loglik = self._posterior.probabilities, self._posterior.loglik
        self._x = np.zeros((2, self.K, 2 * n))
        self._p = [[np.zeros((2 * n, 2 * n), order="F") for _ in range(self.K)] for _ in range(2)]
        self._torque = [model.kernels.fresh("payload_torque") for _ in range(self.K + 1)]  # the last: the estimate
        self._yp = np.zeros((self.K, n))
        self._side = 0
        shared = {"z": np.zeros(n), "q": np.zeros(n), "qd": np.zeros(n), "tau": np.zeros(n),
                  "mismatch": np.ones(1), "payload": np.zeros(1),
                  **filter_constants(model, gains, process_noise, dt, friction, measured_joints)}
        self._shared = shared
        maha = self._posterior.mahalanobis
        self._filters = [[model.kernels.fresh("filter_step", **shared, xhat=self._x[s, j], P=self._p[s][j],
                                              xhat_new=self._x[1 - s, j], P_new=self._p[1 - s][j], yp=self._yp[j],
                                              loglik=self.loglik[j:j + 1], mahalanobis=maha[j:j + 1])
                          for j in range(self.K)] for s in (0, 1)]
        for j, t in enumerate(self._torque[:-1]):
            t.inp["payload"][0], t.inp["payload_offset"][0] = self.mass[j], self.offset[j]

    def update(self, sample: Sample) -> float:
        """As :meth:`DeltaMMAE.update`; also updates ``offset_estimate`` (m).

        Parameters
        ----------
        sample : Sample
            This sample's error and the previous sample's state.

        Returns
        -------
        float
            The new payload estimate a_hat (kg).
        """
        est = self._torque[-1]
        est.inp["payload"][0], est.inp["payload_offset"][0] = self.estimate, self.offset_estimate
        for k in self._torque:
            k.inp["q"][:], k.inp["qd"][:], k.inp["qdd"][:] = sample.q, sample.qd, sample.qdd_des
            k()
        for j in range(self.K):
            np.subtract(self._torque[j].out["tau_p"], est.out["tau_p"], out=self._yp[j])  # u_j = -yp_j
        s = self._shared
        s["z"][:], s["q"][:], s["qd"][:], s["tau"][:], s["payload"][0] = (sample.z, sample.q, sample.qd, sample.tau,
                                                                          self.estimate)
        for f in self._filters[self._side]:
            f()
        self._side = 1 - self._side
        self.estimate, _ = self._posterior.update(sample.t)
        self.offset_estimate = float(self.offset @ self.probabilities)
        return self.estimate
