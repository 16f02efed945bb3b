"""The Delta-MMAE: a bank of K Kalman filters on the closed-loop perturbation model.

Filter j models the tracking error x = [q - q_des; qdot - qdot_des] by eq. (6) with
F = F' - G K (eq. 19), G (eq. 20), H = [I 0] (eq. 21), Phi (eq. 22), Qd (eq. 23),
R = diag(quantum^2 / 12), x(t0) = 0, P(t0) = 0 (eqs. 8-12), all inside the compiled
``filter_step`` kernel.  With ``forcing`` on, filter j also predicts the error that its
payload hypothesis drives, Gamma u with u = -(a_j - a_hat) Y_p(q, qdot, qdd_des).

Hypothesis probabilities (eqs. 13-14) are kept as logarithms, normalised by log-sum-exp,
then floored at ``probability_floor`` and renormalised, so no hypothesis is ever locked out.

``model_payload``: ``hypothesis`` evaluates each filter's F and G at its own payload a_j
(the paper); ``estimate`` evaluates every filter's F and G at the controller's a_hat, so
the filters differ only by their forcing.  With G = [0; M^-1(a_j)] in Qd, the first gives
heavier hypotheses a smaller innovation covariance and a likelihood bonus unrelated to the
data (measured: the bank then drifts to the heaviest hypothesis, see README).

Readings of the hypotheses:

* ``absolute``: filter j assumes the payload is a_j.  ``estimate = "mean"``: a_hat =
  sum_j a_j p_j (eq. 15).  ``estimate = "interpolated"``: a_hat = the vertex of the
  quadratic fitted through (a_j, S_j), S_j the filters' log-likelihoods (Mahalanobis part)
  summed with exponential memory ``likelihood_memory_s`` and restarted whenever the most
  probable hypothesis changes (a payload change); it falls back to the mean while the fit
  is not concave.  The forcing enters linearly in a, so S is quadratic in a and the vertex
  is the continuous maximum-likelihood payload between the hypotheses.
* ``incremental`` (eq. 16): filter j assumes a variation a_j about a_hat, in the direction
  found at the previous sample; Delta a = sum_j a_j p_j (eq. 15) and
  a_hat <- a_hat + Delta a * sign f(r).  ``direction``: ``paper`` = the joint-2 residual of
  the middle filter (in the paper's e = q_des - q sign), ``score`` = dz/da' A^-1 r of the
  filter nearest zero variation, ``none`` = +1 (signed variations: a moving bank).
"""

from __future__ import annotations

import math

import numpy as np

from mmbc_casadi.arm.params import ArmParams
from mmbc_casadi.errors import SimulationError
from mmbc_casadi.model import Model
from mmbc_casadi.sim.controller import Gains

UNMEASURED_VARIANCE = 1e6
"""rad^2: the measurement variance given to a joint the estimator is not fed (it carries no information)."""


def measurement_variance(params: ArmParams, measured_joints: list[int] | None = None) -> np.ndarray:
    """Diagonal of R (rad^2): the encoder's uniform +-1/2-count noise, q^2 / 12, for each measured
    joint (1-based; all by default), and UNMEASURED_VARIANCE for the others."""
    r = params.quantum**2 / 12.0
    if measured_joints is not None:
        mask = np.ones(params.dof, dtype=bool)
        mask[np.asarray(measured_joints, dtype=int) - 1] = False
        r = np.where(mask, UNMEASURED_VARIANCE, r)
    return r


def filter_constants(model: Model, gains: Gains, process_noise: float | list[float], dt: float, friction: bool,
                     measured_joints: list[int] | None = None) -> dict[str, np.ndarray]:
    """The ``filter_step`` inputs that stay fixed over a run: gains, Q, dt, R and the friction switch."""
    n = model.n
    return {"kp": np.array(gains.kp, dtype=float), "kv": np.array(gains.kv, dtype=float),
            "qw": np.broadcast_to(np.asarray(process_noise, dtype=float), (n,)).copy(), "dt": np.array([dt]),
            "r_var": measurement_variance(model.params, measured_joints),
            "friction_scale": np.array([1.0 if friction else 0.0])}


def floored_posterior(t: float, log_p: list[float], loglik: list[float], floor: float,
                      names: list[str]) -> list[float]:
    """Eq. 14 in logarithms: prior log-probabilities plus log-likelihoods, normalised by
    log-sum-exp, floored at ``floor`` and renormalised.  Returns the probabilities; a
    non-finite likelihood raises a SimulationError naming the filter (``names[j]``) and ``t``."""
    if not math.isfinite(sum(loglik)):
        bad = next(j for j, v in enumerate(loglik) if not math.isfinite(v))
        raise SimulationError(f"t = {t:.4f} s: filter {bad} ({names[bad]}) gave a non-finite likelihood "
                              "(its covariance lost positive definiteness)")
    lp = [a + b for a, b in zip(log_p, loglik)]
    top = max(lp)
    e = [math.exp(v - top) for v in lp]
    total = sum(e)
    p = [max(v / total, floor) for v in e]
    total = sum(p)
    return [v / total for v in p]


class DeltaMMAE:
    def __init__(self, model: Model, gains: Gains, bank_kg: list[float], probability_floor: float, reading: str,
                 direction: str, forcing: bool, process_noise: float | list[float], dt: float, friction: bool,
                 initial_estimate: float, model_payload: str = "estimate", estimate: str = "mean",
                 likelihood_memory_s: float = 0.3, measured_joints: list[int] | None = None) -> None:
        n = model.n
        self.n = n
        self.bank = np.array(bank_kg, dtype=float)
        self.K = len(self.bank)
        self.floor = probability_floor
        self.reading, self.direction, self.forcing = reading, direction, forcing
        self.model_payload, self.estimate_rule = model_payload, estimate
        self.memory = float(np.exp(-dt / likelihood_memory_s))
        self.max_kg = model.params.payload_max_kg
        self.estimate = float(initial_estimate)
        self.sign = 1.0
        # K is small: the per-step bookkeeping uses plain floats, several times faster than numpy here.
        self._bank = self.bank.tolist()
        self._names = [f"{a:g} kg" for a in self._bank]
        self._bank_min, self._bank_max = min(self._bank), max(self._bank)
        self._log_p = [-math.log(self.K)] * self.K
        self._support = [0.0] * self.K  # S_j of the interpolated estimate
        self._map = -1
        # least-squares quadratic through the K points: coefficients = _fit @ S
        self._fit = np.linalg.pinv(np.vander(self.bank, 3)).tolist() if self.K >= 3 else []
        self._middle = self.K // 2
        self._nearest_zero = int(np.argmin(np.abs(self.bank)))
        # Per-filter outputs, written in place by the kernels.
        self.probabilities = np.full(self.K, 1.0 / self.K)
        self.loglik = np.zeros(self.K)
        self.mahalanobis = np.zeros(self.K)
        self.residuals = np.zeros((self.K, n))
        self._score = np.zeros(self.K)

        # Inputs shared by every filter, written once per step.
        ks = model.kernels
        self._yp = ks.fresh("payload_regressor")
        shared = {"z": np.zeros(n), "q": self._yp.inp["q"], "qd": self._yp.inp["qd"], "tau": np.zeros(n),
                  "yp": self._yp.out["yp"],
                  **filter_constants(model, gains, process_noise, dt, friction, measured_joints)}
        self._z, self._tau = shared["z"], shared["tau"]
        self._hyp_payload = np.zeros(self.K)
        self._mismatch = np.zeros(self.K)
        # Two bindings per filter, one reading state 0 and writing state 1, one the reverse
        # (ping-pong): a step moves no filter state through Python.
        self._xs = np.zeros((2, self.K, 2 * n))
        self._ps = [[np.zeros((2 * n, 2 * n), order="F") for _ in range(self.K)] for _ in range(2)]
        self._bindings: list[list] = [[], []]
        for side in (0, 1):
            for j in range(self.K):
                self._bindings[side].append(ks.fresh(
                    "filter_step", **shared,
                    xhat=self._xs[side, j], P=self._ps[side][j],
                    xhat_new=self._xs[1 - side, j], P_new=self._ps[1 - side][j],
                    payload=self._hyp_payload[j:j + 1], mismatch=self._mismatch[j:j + 1],
                    loglik=self.loglik[j:j + 1], mahalanobis=self.mahalanobis[j:j + 1], score=self._score[j:j + 1],
                    residual=self.residuals[j]))
        self._side = 0

    @property
    def xhat(self) -> np.ndarray:
        """(K, 2n) filter states after the last update."""
        return self._xs[self._side]

    @property
    def P(self) -> np.ndarray:  # noqa: N802 - the covariance's usual name
        """(K, 2n, 2n) filter covariances after the last update."""
        return np.array(self._ps[self._side])

    @property
    def log_p(self) -> np.ndarray:
        """Log hypothesis probabilities after the last update."""
        return np.array(self._log_p)

    def hypotheses(self) -> tuple[np.ndarray, np.ndarray]:
        """(payload each filter assumes, its mismatch against a_hat used for the forcing) in kg."""
        if self.reading == "absolute":
            pay = self.bank.copy()
        else:
            pay = np.clip(self.estimate + self.sign * self.bank, 0.0, self.max_kg)
        mismatch = pay - self.estimate if self.forcing else np.zeros(self.K)
        return pay, mismatch

    def update(self, t: float, z: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
               qdd_des: np.ndarray) -> float:
        """Process the measurement ``z = q_meas - q_des`` at ``t``.

        ``q, qd, tau, qdd_des`` are the previous sample's measured position, estimated
        velocity, applied torque and desired acceleration (the model over the period).
        Returns the new payload estimate a_hat (kg).
        """
        yk = self._yp
        yk.inp["q"][:] = q
        yk.inp["qd"][:] = qd
        yk.inp["qdd"][:] = qdd_des
        yk()
        self._z[:] = z
        self._tau[:] = tau
        pay, mismatch = self.hypotheses() if self.reading != "absolute" else (self.bank, None)
        self._hyp_payload[:] = self.estimate if self.model_payload == "estimate" else pay
        if mismatch is not None:
            self._mismatch[:] = mismatch
        elif self.forcing:
            self._mismatch[:] = [a - self.estimate for a in self._bank]
        for binding in self._bindings[self._side]:
            binding()
        self._side = 1 - self._side

        p = floored_posterior(t, self._log_p, self.loglik.tolist(), self.floor, self._names)
        self._log_p = [math.log(v) for v in p]
        self.probabilities[:] = p
        mean = sum(a * v for a, v in zip(self._bank, p))  # eq. 15
        if self.reading == "absolute":
            self.estimate = self._interpolated(p, mean) if self.estimate_rule == "interpolated" else mean
        else:
            f = {"paper": -self.residuals[self._middle, 1 if self.n > 1 else 0],
                 "score": self._score[self._nearest_zero], "none": 1.0}[self.direction]
            if f != 0.0:
                self.sign = 1.0 if f > 0 else -1.0
            self.estimate = min(max(self.estimate + self.sign * mean, 0.0), self.max_kg)  # eq. 16
        return self.estimate

    def _interpolated(self, p: list[float], mean: float) -> float:
        best = p.index(max(p))
        support = self._support
        if best != self._map:  # the most probable hypothesis changed: forget the old evidence
            support[:] = [0.0] * self.K
            self._map = best
        for j, m in enumerate(self.mahalanobis.tolist()):
            support[j] = self.memory * support[j] - 0.5 * m
        c2 = sum(f * v for f, v in zip(self._fit[0], support))
        c1 = sum(f * v for f, v in zip(self._fit[1], support))
        if c2 < 0.0:
            return min(max(-c1 / (2.0 * c2), self._bank_min), self._bank_max)
        return mean


class CentroidMMAE:
    """A two-dimensional bank over payload mass and centre-of-mass offset (the paper's section 3.3).

    Filter (i, j) assumes mass a_i and offset c_j along the forearm; its forcing is the
    torque difference between that payload and the current estimate,
    -(tau_p(a_i, c_j) - tau_p(a_hat, c_hat)), from the ``payload_torque`` kernel (the offset
    enters non-linearly, so no single regressor serves).  F and G are evaluated at a_hat with
    the offset ignored.  Probabilities as in :class:`DeltaMMAE` (log domain, floor); the
    estimates are the posterior means of mass and offset.
    """

    def __init__(self, model: Model, gains: Gains, bank_kg: list[float], offsets_m: list[float],
                 probability_floor: float, process_noise: float | list[float], dt: float, friction: bool,
                 initial_estimate: float, measured_joints: list[int] | None = None) -> None:
        n = model.n
        grid = [(a, c) for a in bank_kg for c in offsets_m]
        self.K = len(grid)
        self.mass = np.array([g[0] for g in grid])
        self.offset = np.array([g[1] for g in grid])
        self.floor = probability_floor
        self.estimate, self.offset_estimate = float(initial_estimate), 0.0
        self._log_p = [-math.log(self.K)] * self.K
        self._names = [f"{a:g} kg at {c:g} m" for a, c in grid]
        self.probabilities = np.full(self.K, 1.0 / self.K)
        self.loglik = np.zeros(self.K)
        self._x = np.zeros((2, self.K, 2 * n))
        self._p = [[np.zeros((2 * n, 2 * n), order="F") for _ in range(self.K)] for _ in range(2)]
        self._torque = [model.kernels.fresh("payload_torque") for _ in range(self.K + 1)]  # the last: the estimate
        self._yp = np.zeros((self.K, n))
        self._side = 0
        shared = {"z": np.zeros(n), "q": np.zeros(n), "qd": np.zeros(n), "tau": np.zeros(n),
                  "mismatch": np.ones(1), "payload": np.zeros(1),
                  **filter_constants(model, gains, process_noise, dt, friction, measured_joints)}
        self._shared = shared
        self._filters = [[model.kernels.fresh("filter_step", **shared, xhat=self._x[s, j], P=self._p[s][j],
                                              xhat_new=self._x[1 - s, j], P_new=self._p[1 - s][j], yp=self._yp[j],
                                              loglik=self.loglik[j:j + 1]) for j in range(self.K)] for s in (0, 1)]
        for j, t in enumerate(self._torque[:-1]):
            t.inp["payload"][0], t.inp["payload_offset"][0] = self.mass[j], self.offset[j]

    def update(self, t: float, z: np.ndarray, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
               qdd_des: np.ndarray) -> float:
        """As :meth:`DeltaMMAE.update`; also updates ``offset_estimate`` (m)."""
        est = self._torque[-1]
        est.inp["payload"][0], est.inp["payload_offset"][0] = self.estimate, self.offset_estimate
        for k in self._torque:
            k.inp["q"][:], k.inp["qd"][:], k.inp["qdd"][:] = q, qd, qdd_des
            k()
        for j in range(self.K):
            np.subtract(self._torque[j].out["tau_p"], est.out["tau_p"], out=self._yp[j])  # u_j = -yp_j
        s = self._shared
        s["z"][:], s["q"][:], s["qd"][:], s["tau"][:], s["payload"][0] = z, q, qd, tau, self.estimate
        for f in self._filters[self._side]:
            f()
        self._side = 1 - self._side
        p = floored_posterior(t, self._log_p, self.loglik.tolist(), self.floor, self._names)
        self._log_p = [math.log(v) for v in p]
        self.probabilities[:] = p
        pr = self.probabilities
        self.estimate, self.offset_estimate = float(self.mass @ pr), float(self.offset @ pr)
        return self.estimate
