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

import numpy as np

from .controller import Gains
from .errors import SimulationError
from .model import Model


class DeltaMMAE:
    def __init__(self, model: Model, gains: Gains, bank_kg: list[float], probability_floor: float, reading: str,
                 direction: str, forcing: bool, process_noise: float | list[float], dt: float, friction: bool,
                 initial_estimate: float, model_payload: str = "estimate", estimate: str = "mean",
                 likelihood_memory_s: float = 0.3) -> None:
        n = model.n
        self.n = n
        self.bank = np.array(bank_kg, dtype=float)
        self.K = len(self.bank)
        self.floor = probability_floor
        self.reading, self.direction, self.forcing = reading, direction, forcing
        self.model_payload, self.estimate_rule = model_payload, estimate
        self.memory = float(np.exp(-dt / likelihood_memory_s))
        self.support = np.zeros(self.K)  # S_j of the interpolated estimate
        self._map = -1
        # least-squares quadratic through K points: coefficients = _fit @ S
        self._fit = np.linalg.pinv(np.vander(self.bank, 3)) if self.K >= 3 else None
        self.max_kg = model.params.payload_max_kg
        self.estimate = float(initial_estimate)
        self.sign = 1.0
        self.xhat = np.zeros((self.K, 2 * n))
        self.P = np.zeros((self.K, 2 * n, 2 * n))
        self.log_p = np.full(self.K, -np.log(self.K))
        self.probabilities = np.full(self.K, 1.0 / self.K)
        self.loglik = np.zeros(self.K)
        self.residuals = np.zeros((self.K, n))
        self._score = np.zeros(self.K)
        self.mahalanobis = np.zeros(self.K)
        self.mahalanobis = np.zeros(self.K)
        self._middle = self.K // 2
        self._nearest_zero = int(np.argmin(np.abs(self.bank)))

        self._yp = model.kernels.fresh("payload_regressor")
        k = model.kernels.fresh("filter_step")
        inp = k.inp
        inp["kp"][:] = gains.kp
        inp["kv"][:] = gains.kv
        inp["qw"][:] = process_noise
        inp["dt"][:] = dt
        inp["r_var"][:] = model.params.quantum**2 / 12.0
        inp["friction_scale"][:] = 1.0 if friction else 0.0
        self._k = k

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
        k, inp, out = self._k, self._k.inp, self._k.out
        inp["z"][:] = z
        inp["q"][:] = q
        inp["qd"][:] = qd
        inp["tau"][:] = tau
        inp["yp"][:] = yk.out["yp"]
        pay, mismatch = self.hypotheses()
        for j in range(self.K):
            inp["xhat"][:] = self.xhat[j]
            inp["P"][:] = self.P[j]
            inp["payload"][0] = self.estimate if self.model_payload == "estimate" else pay[j]
            inp["mismatch"][0] = mismatch[j]
            k()
            self.xhat[j] = out["xhat_new"]
            self.P[j] = out["P_new"]
            self.loglik[j] = out["loglik"][0]
            self.residuals[j] = out["residual"]
            self._score[j] = out["dz_da"] @ out["whitened"]
            self.mahalanobis[j] = out["residual"] @ out["whitened"]
            self.mahalanobis[j] = out["residual"] @ out["whitened"]
        if not np.all(np.isfinite(self.loglik)):
            bad = int(np.flatnonzero(~np.isfinite(self.loglik))[0])
            raise SimulationError(f"t = {t:.4f} s: filter {bad} ({self.bank[bad]:g} kg) gave a non-finite likelihood "
                                  "(its covariance lost positive definiteness)")
        lp = self.log_p + self.loglik
        lp -= lp.max()
        p = np.exp(lp)
        p /= p.sum()
        np.maximum(p, self.floor, out=p)
        p /= p.sum()
        self.probabilities = p
        self.log_p = np.log(p)
        if self.reading == "absolute":
            self.estimate = self._interpolated(p) if self.estimate_rule == "interpolated" else float(self.bank @ p)
        else:
            delta = float(self.bank @ p)  # eq. 15
            f = {"paper": -self.residuals[self._middle, 1 if self.n > 1 else 0],
                 "score": self._score[self._nearest_zero], "none": 1.0}[self.direction]
            if f != 0.0:
                self.sign = 1.0 if f > 0 else -1.0
            self.estimate = float(np.clip(self.estimate + self.sign * delta, 0.0, self.max_kg))  # eq. 16
        return self.estimate

    def _interpolated(self, p: np.ndarray) -> float:
        best = int(np.argmax(p))
        if best != self._map:  # the most probable hypothesis changed: forget the old evidence
            self.support[:] = 0.0
            self._map = best
        self.support *= self.memory
        self.support -= 0.5 * self.mahalanobis
        c2, c1, _ = self._fit @ self.support  # type: ignore[operator]
        if c2 < 0.0:
            return float(np.clip(-c1 / (2.0 * c2), self.bank.min(), self.bank.max()))
        return float(self.bank @ p)
