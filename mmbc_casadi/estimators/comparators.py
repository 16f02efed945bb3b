"""Estimators and adaptive controllers to compare MMBC with (issue: beyond the paper).

All run in the Python loop on the compiled kernels, one object per run:

* :class:`SlotineLi`: Lyapunov-based adaptive control of the payload mass only (Slotine &
  Li 1987): s = de + Lambda e (e = q - q_des), qdot_r = qdot_des - Lambda e,
  tau = M(q; a) qdd_r + C(q, qdot; a) qdot_r + g(q; a) + friction(qdot_des) - Kv s and
  a_hat' = -gamma Y_p(q, qdot, qdot_r, qdd_r)' s, projected onto [0, max]; Lambda = Kp / Kv
  so that the feedback equals the PD gains at s's level.
* :class:`AugmentedKF`: one Kalman filter on [x; a], the payload a random walk of strength
  ``payload_noise`` (kg^2/s); exact here since the payload enters linearly through Y_p.  Its
  step is the ``augmented_filter_step`` kernel, built from the bank filter's expressions.
* :class:`IMM`: the bank's K filters with interacting-multiple-model mixing (a Markov chain
  that stays in a hypothesis with probability ``stay`` per sample) in place of the floor.

The last two feed eq. (18) like MMBC.  Angles in rad, payload in kg.
"""

from __future__ import annotations

import math

import numpy as np

from mmbc_casadi.errors import SimulationError
from mmbc_casadi.estimators.base import Estimator, Sample, Setup
from mmbc_casadi.estimators.delta_mmae import filter_constants
from mmbc_casadi.model import Model
from mmbc_casadi.sim.controller import Gains


class SlotineLi(Estimator):
    """Slotine-Li adaptive controller with a payload-mass estimate (its own torque law).

    Parameters
    ----------
    model : Model
        The arm and its kernels.
    gains : Gains
        The PD gains; Lambda = Kp / Kv and the feedback -Kv s.
    gamma : float
        Adaptation gain (kg^2 / (N m rad)).
    friction : bool
        Compensate friction at the desired velocity.
    initial_estimate : float
        a_hat at t0 (kg).
    dt : float
        Control period (s): the adaptation law is integrated by Euler steps.
    """

    name = "slotine-li"  # its registry name (estimators.registry)

    @classmethod
    def from_setup(cls, setup: Setup) -> SlotineLi:
        """Gain ``comparators.slotine_li_gain``."""
        sc = setup.settings
        return cls(model=setup.model, gains=setup.gains, gamma=sc.comparators.slotine_li_gain,
                   friction=sc.friction, initial_estimate=sc.controller.initial_estimate_kg,
                   dt=setup.dt)

    def __init__(self, *, model: Model, gains: Gains, gamma: float, friction: bool, initial_estimate: float,
                 dt: float) -> None:
        self.kv, self.lam = np.asarray(gains.kv, float), np.asarray(gains.kp, float) / np.asarray(gains.kv, float)
        self.gamma, self.dt, self.max_kg = gamma, dt, model.params.payload_max_kg
        self.estimate = float(initial_estimate)
        ks = model.kernels
        self._m = [ks.fresh("mass_matrix"), ks.fresh("mass_matrix")]
        self._c = [ks.fresh("coriolis_matrix"), ks.fresh("coriolis_matrix")]
        self._g = [ks.fresh("gravity"), ks.fresh("gravity")]
        for i, a in enumerate((0.0, 1.0)):
            self._m[i].inp["payload"][0] = self._c[i].inp["payload"][0] = self._g[i].inp["payload"][0] = a
        self._f = ks.fresh("friction")
        self._f.inp["friction_scale"][0] = 1.0 if friction else 0.0

    def update(self, sample: Sample) -> float:
        """The estimate adapts inside :meth:`torque`; return it (kg)."""
        return self.estimate

    def torque(self, q: np.ndarray, qd: np.ndarray, q_des: np.ndarray, qd_des: np.ndarray,
               qdd_des: np.ndarray) -> np.ndarray:
        """Torque for this sample (N m); updates ``estimate`` for the next one."""
        e, ed = q - q_des, qd - qd_des
        s = ed + self.lam * e
        qd_r, qdd_r = qd_des - self.lam * e, qdd_des - self.lam * ed
        for k in (*self._m, *self._g):
            k.inp["q"][:] = q
        for k in self._c:
            k.inp["q"][:] = q
            k.inp["qd"][:] = qd
            k()
        for k in (*self._m, *self._g):
            k()
        self._f.inp["qd"][:] = qd_des
        self._f()
        m0, m1 = self._m[0].out["M"], self._m[1].out["M"]
        c0, c1 = self._c[0].out["C"], self._c[1].out["C"]
        g0, g1 = self._g[0].out["g"], self._g[1].out["g"]
        a = self.estimate
        base = m0 @ qdd_r + c0 @ qd_r + g0
        regressor = (m1 @ qdd_r + c1 @ qd_r + g1) - base  # d tau / d a at (q, qd, qd_r, qdd_r)
        tau = base + a * regressor + self._f.out["f"] - self.kv * s
        self.estimate = min(max(a - self.gamma * self.dt * float(regressor @ s), 0.0), self.max_kg)
        return tau


class AugmentedKF(Estimator):
    """A Kalman filter on the tracking error augmented with the payload as a random-walk state.

    Parameters
    ----------
    model : Model
        The arm and its kernels.
    gains : Gains
        The PD gains of eq. (18).
    process_noise : float or list of float
        Torque-noise strength Q (N^2 m^2 s).
    payload_noise : float
        Random-walk strength of the payload (kg^2/s).
    prior_sd : float
        Standard deviation of the initial payload estimate (kg).
    dt : float
        Control period (s).
    friction : bool
        Whether the model has friction.
    initial_estimate : float
        a_hat at t0 (kg).
    measured_joints : list of int, optional
        Joints (1-based) whose encoders feed the filter.
    """

    name = "akf"  # its registry name (estimators.registry)

    @classmethod
    def from_setup(cls, setup: Setup) -> AugmentedKF:
        """``estimator.process_noise`` and the ``comparators.akf_*`` fields."""
        sc = setup.settings
        cmp_, est = sc.comparators, sc.estimator
        return cls(model=setup.model, gains=setup.gains, process_noise=est.process_noise,
                   payload_noise=cmp_.akf_payload_noise, prior_sd=cmp_.akf_prior_sd_kg, dt=setup.dt,
                   friction=sc.friction, initial_estimate=sc.controller.initial_estimate_kg,
                   measured_joints=est.measured_joints)

    def __init__(self, *, model: Model, gains: Gains, process_noise: float | list[float], payload_noise: float,
                 prior_sd: float, dt: float, friction: bool, initial_estimate: float,
                 measured_joints: list[int] | None = None) -> None:
        n = model.n
        self.max_kg = model.params.payload_max_kg
        self.estimate = float(initial_estimate)
        ks = model.kernels
        self._yp = ks.fresh("payload_regressor")
        x0, p0 = np.zeros(2 * n + 1), np.zeros((2 * n + 1, 2 * n + 1), order="F")
        x0[-1], p0[-1, -1] = initial_estimate, prior_sd**2
        # Two bindings, one reading state 0 and writing state 1, one the reverse (ping-pong).
        self._xs, self._ps = [x0, np.zeros_like(x0)], [p0, np.zeros_like(p0)]
        closed = filter_constants(model, gains, process_noise, dt, friction, measured_joints)
        for port in ("closed_loop", "about_desired"):  # the augmented filter's model is the closed loop
            closed.pop(port)
        const = {**closed,
                 "payload_noise": np.array([payload_noise]), "q": self._yp.inp["q"], "qd": self._yp.inp["qd"],
                 "yp": self._yp.out["yp"], "z": np.zeros(n), "tau": np.zeros(n), "payload": np.zeros(1)}
        self._in = const
        self._filters = [ks.fresh("augmented_filter_step", **const, xa=self._xs[s], Pa=self._ps[s],
                                  xa_new=self._xs[1 - s], Pa_new=self._ps[1 - s]) for s in (0, 1)]
        self._side = 0

    @property
    def x(self) -> np.ndarray:
        """The augmented state [q - q_des; qd - qd_des; payload] after the last update."""
        return self._xs[self._side]

    @property
    def P(self) -> np.ndarray:  # noqa: N802 - the covariance's usual name
        """The augmented covariance after the last update."""
        return self._ps[self._side]

    def update(self, sample: Sample) -> float:
        """One predict-update of the augmented filter (``augmented_filter_step``; see :meth:`Estimator.update`)."""
        yk = self._yp
        yk.inp["q"][:], yk.inp["qd"][:], yk.inp["qdd"][:] = sample.q, sample.qd, sample.qdd_des
        yk()
        self._in["z"][:], self._in["tau"][:], self._in["payload"][0] = sample.z, sample.tau, self.estimate
        self._filters[self._side]()
        self._side = 1 - self._side
        self.estimate = min(max(float(self.x[-1]), 0.0), self.max_kg)
        return self.estimate


class IMM(Estimator):
    """Interacting multiple models over the bank's hypotheses (absolute reading, F and G at a_hat).

    Parameters
    ----------
    model : Model
        The arm and its kernels.
    gains : Gains
        The PD gains of eq. (18).
    bank_kg : list of float
        The hypotheses (kg).
    stay : float
        Probability of staying in a hypothesis from one sample to the next.
    process_noise : float or list of float
        Torque-noise strength Q (N^2 m^2 s).
    dt : float
        Control period (s).
    friction : bool
        Whether the model has friction.
    initial_estimate : float
        a_hat at t0 (kg).
    measured_joints : list of int, optional
        Joints (1-based) whose encoders feed the bank.
    """

    name = "imm"  # its registry name (estimators.registry)

    @classmethod
    def from_setup(cls, setup: Setup) -> IMM:
        """``estimator.bank_kg`` and ``comparators.imm_stay_probability``."""
        sc = setup.settings
        est = sc.estimator
        return cls(model=setup.model, gains=setup.gains, bank_kg=est.bank_kg,
                   stay=sc.comparators.imm_stay_probability, process_noise=est.process_noise, dt=setup.dt,
                   friction=sc.friction, initial_estimate=sc.controller.initial_estimate_kg,
                   measured_joints=est.measured_joints)

    def __init__(self, *, model: Model, gains: Gains, bank_kg: list[float], stay: float,
                 process_noise: float | list[float], dt: float, friction: bool, initial_estimate: float,
                 measured_joints: list[int] | None = None) -> None:
        n = model.n
        self.bank = np.array(bank_kg, dtype=float)
        k = self.K = len(self.bank)
        self.estimate = float(initial_estimate)
        self.trans = np.full((k, k), (1.0 - stay) / (k - 1))
        np.fill_diagonal(self.trans, stay)
        self.probabilities = np.full(k, 1.0 / k)
        self.x = np.zeros((k, 2 * n))
        self.P = np.zeros((k, 2 * n, 2 * n))
        self._mixed_x = np.zeros((k, 2 * n))
        self._mixed_p = [np.zeros((2 * n, 2 * n), order="F") for _ in range(k)]
        self._out_x = np.zeros((k, 2 * n))
        self._out_p = [np.zeros((2 * n, 2 * n), order="F") for _ in range(k)]
        self.loglik = np.zeros(k)
        self._hyp = np.zeros(k)
        self._mismatch = np.zeros(k)
        ks = model.kernels
        self._yp = ks.fresh("payload_regressor")
        shared = {"z": np.zeros(n), "q": self._yp.inp["q"], "qd": self._yp.inp["qd"], "tau": np.zeros(n),
                  "yp": self._yp.out["yp"],
                  **filter_constants(model, gains, process_noise, dt, friction, measured_joints)}
        self._z, self._tau = shared["z"], shared["tau"]
        self._filters = [ks.fresh("filter_step", **shared, xhat=self._mixed_x[j], P=self._mixed_p[j],
                                  xhat_new=self._out_x[j], P_new=self._out_p[j], payload=self._hyp[j:j + 1],
                                  mismatch=self._mismatch[j:j + 1], loglik=self.loglik[j:j + 1])
                         for j in range(k)]

    def update(self, sample: Sample) -> float:
        """Mix, filter and re-weight the K models (see :meth:`Estimator.update`)."""
        z, q, qd, tau, qdd_des = sample.z, sample.q, sample.qd, sample.tau, sample.qdd_des
        mu = self.probabilities
        c = self.trans.T @ mu  # predicted mode probabilities
        w = self.trans * mu[:, None] / np.maximum(c[None, :], 1e-300)  # w[i, j] = P(was i | now j)
        for j in range(self.K):
            xj = w[:, j] @ self.x
            d = self.x - xj
            self._mixed_x[j] = xj
            self._mixed_p[j][...] = np.einsum("i,iab->ab", w[:, j], self.P + d[:, :, None] * d[:, None, :])
        self._yp.inp["q"][:], self._yp.inp["qd"][:], self._yp.inp["qdd"][:] = q, qd, qdd_des
        self._yp()
        self._z[:] = z
        self._tau[:] = tau
        self._hyp[:] = self.estimate
        self._mismatch[:] = self.bank - self.estimate
        for f in self._filters:
            f()
        self.x[:] = self._out_x
        for j in range(self.K):
            self.P[j] = self._out_p[j]
        lp = self.loglik + np.log(np.maximum(c, 1e-300))
        lp -= lp.max()
        p = np.exp(lp)
        self.probabilities = p / p.sum()
        self.estimate = float(self.bank @ self.probabilities)
        if not math.isfinite(self.estimate):
            raise SimulationError("imm: the mode probabilities are not finite")
        return self.estimate
