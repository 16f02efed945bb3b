"""The Delta-MMAE: a bank of K Kalman filters on the closed-loop perturbation model.

Filter j models the tracking error x = [q - q_des; qdot - qdot_des] by eq. (6) with
F = F' - G K (eq. 19), G (eq. 20), H = [I 0] (eq. 21), Phi (eq. 22), Qd (eq. 23),
R = diag(quantum^2 / 12), x(t0) = 0, P(t0) = 0 (eqs. 8-12), all inside the compiled
``filter_step`` kernel.  With ``forcing`` on, filter j also predicts the error that its
payload hypothesis drives, Gamma u with u = -(a_j - a_hat) Y_p(q, qdot, qdd_des).

Hypothesis probabilities (eqs. 13-14) are kept as logarithms, normalised by log-sum-exp,
then floored at ``probability_floor`` and renormalised, so no hypothesis is ever locked out;
this and the estimate are the compiled ``bank_update_k<K>`` kernel (:class:`BankPosterior`),
the same expressions the fused engine's ``mmbc_step_k<K>`` inlines.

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

from typing import Any, Literal, get_args

import numpy as np

from mmbc_casadi.arm.params import ArmParams
from mmbc_casadi.errors import SimulationError, ValidationError
from mmbc_casadi.estimators.base import Estimator, Sample, Setup
from mmbc_casadi.kernels.declaration import MAX_BANK_SIZE, WINDOWS
from mmbc_casadi.model import Model
from mmbc_casadi.sim.controller import Gains

UNMEASURED_VARIANCE = 1e6
"""rad^2: the measurement variance given to a joint the estimator is not fed (it carries no information)."""

Reading = Literal["absolute", "incremental"]
Direction = Literal["none", "paper", "score"]
ModelPayload = Literal["estimate", "hypothesis"]
Estimate = Literal["interpolated", "windowed", "mean"]
StartCovariance = Literal["zero", "quantization"]
FilterModel = Literal["closed-loop", "torque", "desired"]
READINGS: tuple[str, ...] = get_args(Reading)
DIRECTIONS: tuple[str, ...] = get_args(Direction)
MODEL_PAYLOADS: tuple[str, ...] = get_args(ModelPayload)
ESTIMATES: tuple[str, ...] = get_args(Estimate)
START_COVARIANCES: tuple[str, ...] = get_args(StartCovariance)
FILTER_MODELS: tuple[str, ...] = get_args(FilterModel)


def measurement_variance(params: ArmParams, measured_joints: list[int] | None = None) -> np.ndarray:
    """Diagonal of R (rad^2): the encoder's uniform +-1/2-count noise, q^2 / 12, for each measured
    joint (1-based; all by default), and UNMEASURED_VARIANCE for the others."""
    r = params.quantum**2 / 12.0
    if measured_joints is not None:
        mask = np.ones(params.dof, dtype=bool)
        mask[np.asarray(measured_joints, dtype=int) - 1] = False
        r = np.where(mask, UNMEASURED_VARIANCE, r)
    return r


def filter_constants(model: Model, gains: Gains | None, process_noise: float | list[float], dt: float,
                     friction: bool, measured_joints: list[int] | None = None,
                     filter_model: str = "closed-loop") -> dict[str, np.ndarray]:
    """The ``filter_step`` inputs that stay fixed over a run: gains (unless None), Q, dt, R, the friction
    switch and the filters' model (``closed-loop``: the paper's eqs. 19-23; ``torque``: the arm driven by
    the torque applied, F' at the measured state, the desired motion's torque held over the period;
    ``desired``: the same arm linearised about the desired motion, its torque ramped to the next
    sample's, a first-order hold)."""
    n = model.n
    gain_ports = {} if gains is None else {"kp": np.array(gains.kp, dtype=float), "kv": np.array(gains.kv, dtype=float)}
    return {**gain_ports, "qw": np.broadcast_to(np.asarray(process_noise, dtype=float), (n,)).copy(),
            "dt": np.array([dt]), "r_var": measurement_variance(model.params, measured_joints),
            "friction_scale": np.array([1.0 if friction else 0.0]),
            "closed_loop": np.array([1.0 if filter_model == "closed-loop" else 0.0]),
            "about_desired": np.array([1.0 if filter_model == "desired" else 0.0])}


def coulomb_band(params: ArmParams) -> np.ndarray:
    """Each joint's Coulomb friction level (N m): the larger of its two directions' (the band the friction of a
    joint at rest can take)."""
    return np.array([max(abs(pos), abs(neg)) for pos, neg in (j.coulomb_link for j in params.joints)])


def friction_gate(gate_kg: float, coulomb: np.ndarray, smoothing: float, qd_des: np.ndarray,
                  yp: np.ndarray) -> float:
    """The weight in [0, 1] of one sample's evidence: how well the payload's torque stands out of the friction
    the model cannot pin down.

    At desired speed v a joint's model friction is Fc tanh(v / eps), while a joint with stiction can carry any
    torque in the band at rest, so up to u = Fc (1 - |tanh(v / eps)|) of it is unknown.  That hides a payload
    error of about d = |u| / |Y_p| (kg; Y_p the payload regressor, N m/kg), and the weight is g^2 / (g^2 + d^2):
    about 1 in a fast move, about 0 at rest with a payload torque under the friction band (an excitation-gated
    update, the dead-zone of adaptive control made smooth).

    Parameters
    ----------
    gate_kg : float
        g (kg): the hidden payload at which the weight is 1/2.
    coulomb : ndarray, shape (n,)
        Each joint's Coulomb level Fc (N m, :func:`coulomb_band`).
    smoothing : float
        eps of the model's law (rad/s).
    qd_des : ndarray, shape (n,)
        Desired velocity (rad/s).
    yp : ndarray, shape (n,)
        Payload regressor at the desired motion (N m/kg).

    Returns
    -------
    float
        The weight.
    """
    slide = np.abs(np.tanh(qd_des / smoothing)) if smoothing > 0 else (qd_des != 0).astype(float)
    hidden_sq = float(np.sum((coulomb * (1.0 - slide)) ** 2)) / max(float(np.dot(yp, yp)), 1e-300)
    return gate_kg**2 / (gate_kg**2 + hidden_sq)


ESTIMATE_MODES = {"mean": 0.0, "interpolated": 1.0, "windowed": 2.0}
"""The ``interpolate`` input of the bank kernels for each estimate rule."""

# The defaults, chosen on the generalization study's training seed (README: the estimator's defaults).
DEFAULT_PROCESS_NOISE = 0.01
DEFAULT_ESTIMATE = "windowed"
DEFAULT_FILTER_MODEL = "desired"
DEFAULT_START_COVARIANCE = "quantization"
DEFAULT_WINDOWS_S = (0.01, 0.02, 0.05, 0.1, 0.4)
DEFAULT_WINDOW_GAMMA = 2.5
DEFAULT_RESTART_MEMORY_S = 0.1


def bank_constants(bank_kg: np.ndarray, probability_floor: float, likelihood_memory_s: float, dt: float,
                   estimate: str, window_memories_s: tuple[float, ...] = DEFAULT_WINDOWS_S,
                   window_gamma: float = DEFAULT_WINDOW_GAMMA,
                   restart_memory_s: float = DEFAULT_RESTART_MEMORY_S) -> dict[str, np.ndarray]:
    """The ``bank_update_k<K>`` inputs that stay fixed over a run (also the fused step's).

    ``fit`` is the least-squares quadratic through the hypotheses (coefficients = fit @ S), zero for
    K < 3; ``estimate`` one of ESTIMATE_MODES; ``restart_memory_s``: a change the windowed estimate
    detects, falling back to a window of shorter memory, restarts it (the kernels' ``restart``: how
    many windows are that short, at most all but the longest; 0 s, never; see the ``bank_update`` kernel).
    """
    memories = np.asarray(window_memories_s, dtype=float)
    bank = np.asarray(bank_kg, dtype=float)
    fit = np.linalg.pinv(np.vander(bank, 3)) if len(bank) >= 3 else np.zeros((3, len(bank)))
    fit = fit[:, 0].copy() if len(bank) == 1 else np.asfortranarray(fit)  # a (3, 1) port is a vector
    return {"bank_kg": bank.copy(), "fit": fit, "floor": np.array([probability_floor]),
            "memory": np.array([np.exp(-dt / likelihood_memory_s)]),
            "window_memories": np.exp(-dt / memories),
            "window_gamma": np.array([window_gamma]), "interpolate": np.array([ESTIMATE_MODES[estimate]]),
            "restart": np.array([float(min(np.sum(memories < restart_memory_s), len(memories) - 1))])}


def spec_bank_constants(spec: Any, dt: float) -> dict[str, np.ndarray]:
    """:func:`bank_constants` of a scenario's ``estimator`` table (its ``bank_kg`` bank).

    The restart applies where the filters' states are affine in the hypothesis: F and G at a_hat."""
    return bank_constants(spec.bank_kg, spec.probability_floor, spec.likelihood_memory_s, dt,
                          spec.estimate if spec.reading == "absolute" else "mean", spec.window_memories_s,
                          spec.window_gamma, spec.restart_memory_s if spec.model_payload == "estimate" else 0.0)


def initial_bank_state(k: int) -> dict[str, np.ndarray]:
    """The bank's state at t0: uniform probabilities (as logarithms), no likelihood sums, no best hypothesis."""
    return {"log_p": np.full(k, -np.log(k)), "support": np.zeros(k), "best": np.array([-1.0]),
            "windows": np.zeros((k, WINDOWS), order="F")}


def initial_covariance(params: ArmParams, start: str, measured_joints: list[int] | None = None) -> np.ndarray:
    """The filters' P(t0), (2n, 2n), Fortran order.

    ``"zero"``: the paper's P(t0) = 0.  ``"quantization"``: the start's position error is known
    only to the encoder's rounding, so its block is R = diag(q^2 / 12) (the velocity block stays
    0: the arm starts at rest).  Otherwise the first innovation covariance is exactly R and the
    start pose's own rounding reads as sharp evidence.
    """
    n = params.dof
    p0 = np.zeros((2 * n, 2 * n), order="F")
    if start == "quantization":
        p0[:n, :n] = np.diag(measurement_variance(params, measured_joints))
    return p0


class BankPosterior:
    """The bank's probabilities and estimate through the ``bank_update_k<K>`` kernel.

    Parameters
    ----------
    model : Model
        The arm (its kernels).
    bank_kg : array_like, shape (K,)
        The value each filter assumes (kg): the estimate is their posterior mean or interpolation.
    probability_floor : float
        Lower bound of every probability, in (0, 1/K).
    likelihood_memory_s : float
        Memory of the interpolated estimate's log-likelihood sums (s).
    dt : float
        Control period (s).
    names : list of str
        A name per filter, for error messages.
    estimate : {"mean", "interpolated", "windowed"}
        How the estimate is formed (see the ``bank_update`` kernel).
    window_memories_s : tuple of float
        The windowed estimate's memories (s), short to long.
    window_gamma : float
        Its confidence intervals' half-width (standard deviations).
    restart_memory_s : float
        A change the windowed estimate detects, falling back to a window of shorter memory (s), restarts
        it (windows cleared, ``states`` moved to the state at the new estimate); 0: never.
    states : (ndarray, ndarray), each shape (2n, K), Fortran order, optional
        The filters' states the update reads and the ones it writes (the restart's); zeros if not given.

    Attributes
    ----------
    loglik, mahalanobis : ndarray, shape (K,)
        Inputs: each filter's log-likelihood and r' A^-1 r of the sample, written by the filters.
    probabilities : ndarray, shape (K,)
        The posterior probabilities after the last :meth:`update`.
    window : ndarray, shape (1,)
        The windowed estimate's chosen window at the last update (-1 for the other rules).
    restarted : ndarray, shape (1,)
        1 if the last update restarted the windowed estimate, else 0.
    """

    def __init__(self, model: Model, bank_kg: np.ndarray, probability_floor: float, likelihood_memory_s: float,
                 dt: float, estimate: str, names: list[str], window_memories_s: tuple[float, ...] = DEFAULT_WINDOWS_S,
                 window_gamma: float = DEFAULT_WINDOW_GAMMA, restart_memory_s: float = 0.0,
                 states: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        k = len(bank_kg)
        if k > MAX_BANK_SIZE:
            raise ValidationError("estimator", f"a bank of {k} hypotheses is more than the {MAX_BANK_SIZE} the "
                                               "generated bank_update kernels serve")
        self.names = names
        self.loglik, self.mahalanobis = np.zeros(k), np.zeros(k)
        self.probabilities = np.full(k, 1.0 / k)
        self._estimate, self._mean, self._valid = np.zeros(1), np.zeros(1), np.ones(1)
        start = initial_bank_state(k)
        self._state = [{p: v.copy(order="F") for p, v in start.items()},
                       {p: np.zeros_like(v) for p, v in start.items()}]
        const = bank_constants(bank_kg, probability_floor, likelihood_memory_s, dt, estimate, window_memories_s,
                               window_gamma, restart_memory_s)
        self.window, self.restarted = np.zeros(1), np.zeros(1)
        n2 = 2 * model.n
        xhat, xhat_new = states if states is not None else (np.zeros((n2, k), order="F"), np.zeros((n2, k), order="F"))
        self._states = xhat, xhat_new
        self._bindings = [model.kernels.fresh(
            f"bank_update_k{k}", **const, loglik=self.loglik, mahalanobis=self.mahalanobis,
            probabilities=self.probabilities, payload_new=self._estimate, mean=self._mean, valid=self._valid,
            window=self.window, restarted=self.restarted,
            **self._state[side], **{f"{p}_new": v for p, v in self._state[1 - side].items()}) for side in (0, 1)]
        self._restart = None if k < 3 else model.kernels.fresh(
            "bank_restart", x_first=xhat[:, 0], x_last=xhat[:, k - 1], payload=self._estimate,
            payload_first=const["bank_kg"][:1].copy(), payload_last=const["bank_kg"][k - 1:].copy())
        self._side = 0
        self._memories = {p: const[p].copy() for p in ("memory", "window_memories")}

    @property
    def log_p(self) -> np.ndarray:
        """Log hypothesis probabilities after the last update."""
        return self._state[self._side]["log_p"]

    def weigh(self, weight: float) -> None:
        """Count the next update's evidence as ``weight`` of a sample, in [0, 1]: ``loglik`` and ``mahalanobis``
        scaled by it (a tempered likelihood) and every memory raised to its power (the sums' clock runs at
        ``weight``), so weight 0 holds probabilities, sums and estimate as they are.  Call after the filters
        wrote ``loglik`` and ``mahalanobis``, before :meth:`update`.

        Parameters
        ----------
        weight : float
            The sample's share of evidence, in [0, 1].
        """
        self.loglik *= weight
        self.mahalanobis *= weight
        for binding in self._bindings:
            for port, base in self._memories.items():
                binding.inp[port][:] = base**weight

    def update(self, t: float) -> tuple[float, float]:
        """Fold this sample's ``loglik`` and ``mahalanobis`` in.

        Parameters
        ----------
        t : float
            The sample's time (s), for error messages.

        Returns
        -------
        (float, float)
            The estimate (interpolated or mean) and the eq.-15 mean, in the bank's unit.

        Raises
        ------
        SimulationError
            A filter's likelihood is not finite; the message names the filter and ``t``.
        """
        self._bindings[self._side]()
        if self._valid[0] != 1.0:
            bad = int(np.flatnonzero(~np.isfinite(self.loglik))[0])
            raise SimulationError(f"t = {t:.4f} s: filter {bad} ({self.names[bad]}) gave a non-finite likelihood "
                                  "(a non-finite measurement, or its covariance lost positive definiteness)")
        self._side = 1 - self._side
        self._move_states()
        return float(self._estimate[0]), float(self._mean[0])

    def _move_states(self) -> None:
        """The filters' states into the ones the update writes: moved to the state at the new estimate where it
        restarted (``bank_restart``), else as they are."""
        xhat, xhat_new = self._states
        if self.restarted[0] == 1.0 and self._restart is not None:
            self._restart()
            xhat_new[...] = self._restart.out["x_restart"][:, None]
        else:
            xhat_new[...] = xhat


class DeltaMMAE(Estimator):
    """The Delta-MMAE bank of the paper (see the module docstring for the readings).

    Parameters
    ----------
    model : Model
        The arm and its kernels.
    gains : Gains
        The PD gains of eq. (18), which the filters' closed-loop model includes.
    bank_kg : list of float
        The hypotheses (kg): payloads (absolute reading) or variations about a_hat (incremental).
    dt : float
        Control period (s).
    initial_estimate : float
        a_hat at t0 (kg).
    probability_floor : float
        Lower bound of every probability, in (0, 1/K).
    process_noise : float or list of float
        The filters' torque-noise strength Q (N^2 m^2 s), scalar or per joint.
    friction : bool
        Whether the model (and the plant) has friction.
    reading : {"absolute", "incremental"}
        How the hypotheses are read.
    direction : {"none", "paper", "score"}
        The sign rule f(r) of eq. 16 (incremental reading only).
    forcing : bool
        Filters include their hypothesis' payload forcing term.
    model_payload : {"estimate", "hypothesis"}
        Where each filter's F and G are evaluated: at a_hat, or at its own a_j (the paper).
    estimate : {"interpolated", "mean"}
        How a_hat is formed (absolute reading).
    likelihood_memory_s : float
        Memory of the interpolated estimate's log-likelihood sums (s).
    measured_joints : list of int, optional
        Joints (1-based) whose encoders feed the bank; all by default.
    window_memories_s, window_gamma
        The windowed estimate's memories (s) and interval half-width (see :class:`BankPosterior`).
    start_covariance : {"zero", "quantization"}
        P(t0) (see :func:`initial_covariance`).
    filter_model : {"closed-loop", "torque", "desired"}
        The filters' model: the paper's closed loop F = F' - G K (eqs. 19-23), or the arm's F' driven
        by the torque actually applied (its excess over what the desired motion needs with a_hat), with
        the regressor at the desired motion.  ``torque`` evaluates F' at the measured state (the
        differenced, quantized velocity) and holds the desired motion's torque over the period;
        ``desired`` linearises the arm about the desired motion (F' there too, as the tracking error's
        expansion is) and ramps the desired torque linearly to the next sample's (a first-order hold:
        the desired motion's own change over the period leaves the residuals).
    restart_memory_s : float
        A change the windowed estimate detects, falling back to a window of shorter memory (s), restarts
        it: the windows are cleared and the filters' states moved to the state at the new estimate
        (with ``model_payload = "estimate"`` only, where the states are affine in the hypothesis); 0: never.
    friction_gate_kg : float
        g (kg) of the excitation gate (:func:`friction_gate`): each sample's evidence counts w = g^2 / (g^2 + d^2)
        of a sample (:meth:`BankPosterior.weigh`), d the payload the friction band can hide; 0: off.

    Attributes
    ----------
    estimate : float
        a_hat (kg) after the last update.
    probabilities : ndarray, shape (K,)
        Hypothesis probabilities after the last update.
    loglik, mahalanobis : ndarray, shape (K,)
        Each filter's log-likelihood and r' A^-1 r at the last update.
    residuals : ndarray, shape (K, n)
        Each filter's residual z - H x- (rad) at the last update.
    """

    name = "mmbc"  # its registry name (estimators.registry)

    fused_kernel = "mmbc"

    @classmethod
    def from_setup(cls, setup: Setup) -> DeltaMMAE:
        """The bank the scenario's ``estimator`` table describes.

        Parameters
        ----------
        setup : Setup
            The arm, gains, period and scenario of the run.

        Returns
        -------
        DeltaMMAE
            A fresh estimator at its initial estimate.
        """
        est, sc = setup.settings.estimator, setup.settings
        return cls(model=setup.model, gains=setup.gains, bank_kg=est.bank_kg, dt=setup.dt,
                   initial_estimate=sc.controller.initial_estimate_kg,
                   probability_floor=est.probability_floor, process_noise=est.process_noise,
                   friction=sc.friction, reading=est.reading, direction=est.direction,
                   forcing=est.forcing, model_payload=est.model_payload, estimate=est.estimate,
                   likelihood_memory_s=est.likelihood_memory_s, measured_joints=est.measured_joints,
                   window_memories_s=est.window_memories_s, window_gamma=est.window_gamma,
                   start_covariance=est.start_covariance, filter_model=est.filter_model,
                   restart_memory_s=est.restart_memory_s, friction_gate_kg=est.friction_gate_kg)

    def __init__(self, *, model: Model, gains: Gains, bank_kg: list[float], dt: float, initial_estimate: float = 0.0,
                 probability_floor: float = 1e-3, process_noise: float | list[float] = DEFAULT_PROCESS_NOISE,
                 friction: bool = True,
                 reading: str = "absolute", direction: str = "none", forcing: bool = True,
                 model_payload: str = "estimate", estimate: str = DEFAULT_ESTIMATE, likelihood_memory_s: float = 0.3,
                 measured_joints: list[int] | None = None,
                 window_memories_s: tuple[float, ...] = DEFAULT_WINDOWS_S, window_gamma: float = DEFAULT_WINDOW_GAMMA,
                 start_covariance: str = DEFAULT_START_COVARIANCE, filter_model: str = DEFAULT_FILTER_MODEL,
                 restart_memory_s: float = DEFAULT_RESTART_MEMORY_S, friction_gate_kg: float = 0.0) -> None:
        for name, value, allowed in (("reading", reading, READINGS), ("direction", direction, DIRECTIONS),
                                     ("model_payload", model_payload, MODEL_PAYLOADS),
                                     ("estimate", estimate, ESTIMATES),
                                     ("start_covariance", start_covariance, START_COVARIANCES),
                                     ("filter_model", filter_model, FILTER_MODELS)):
            if value not in allowed:
                raise ValidationError(f"estimator.{name}", f"got {value!r}; allowed: {', '.join(allowed)}")
        n = self.n = model.n
        self.bank = np.array(bank_kg, dtype=float)
        self.K = len(self.bank)
        self.reading, self.direction, self.forcing = reading, direction, forcing
        self.model_payload = model_payload
        self.max_kg = model.params.payload_max_kg
        self.estimate = float(initial_estimate)
        self.sign = 1.0
        self._middle = self.K // 2
        self._nearest_zero = int(np.argmin(np.abs(self.bank)))
        # The filters read states xs[0] and write xs[1]; the bank's update writes them back into xs[0] (moved
        # to the state at the new estimate where it restarts), so no state is copied through Python.
        self._xs = np.zeros((2, self.K, 2 * n))
        self._posterior = BankPosterior(model, self.bank, probability_floor, likelihood_memory_s, dt,
                                        estimate if reading == "absolute" else "mean",
                                        [f"{a:g} kg" for a in self.bank.tolist()], window_memories_s, window_gamma,
                                        restart_memory_s if model_payload == "estimate" else 0.0,
                                        (self._xs[1].T, self._xs[0].T))
        self.probabilities = self._posterior.probabilities
        self.loglik, self.mahalanobis = self._posterior.loglik, self._posterior.mahalanobis
        self.residuals = np.zeros((self.K, n))
        self._score = np.zeros(self.K)

        # Inputs shared by every filter, written once per step.
        ks = model.kernels
        self._torque_model = filter_model != "closed-loop"
        self._about_desired = filter_model == "desired"
        shared = {"z": np.zeros(n), "q": np.zeros(n), "qd": np.zeros(n), "tau": np.zeros(n), "yp": np.zeros(n),
                  "tau_des0": np.zeros(n), "payload_estimate": np.zeros(1), "yp_des_next": np.zeros(n),
                  "tau_des0_next": np.zeros(n),
                  **filter_constants(model, gains, process_noise, dt, friction, measured_joints, filter_model)}
        # the regressor where the model is linearised: the closed loop's at the measured state; the torque
        # model's at the desired motion with the payload-free torque there (the loop's precomputed
        # Sample.yp_des, Sample.tau_des0, or this kernel when a caller gives none)
        self._yp = ks.fresh("payload_regressor", yp=shared["yp"])
        self._desired = ks.fresh("desired_terms", yp_des=shared["yp"], tau_des0=shared["tau_des0"],
                                 friction_scale=shared["friction_scale"])
        self._q, self._qd = shared["q"], shared["qd"]
        self._z, self._tau = shared["z"], shared["tau"]
        self._yp_lin, self._tau_des0, self._a_hat = shared["yp"], shared["tau_des0"], shared["payload_estimate"]
        self._yp_next, self._tau_des0_next = shared["yp_des_next"], shared["tau_des0_next"]
        self._hyp_payload = np.zeros(self.K)
        self._mismatch = np.zeros(self.K)
        # Two bindings per filter, one reading covariance 0 and writing covariance 1, one the reverse
        # (ping-pong): a step moves no filter state through Python.
        p0 = initial_covariance(model.params, start_covariance, measured_joints)
        self._ps = [[p0.copy(order="F") for _ in range(self.K)] for _ in range(2)]
        self._bindings: list[list] = [[], []]
        for side in (0, 1):
            for j in range(self.K):
                self._bindings[side].append(ks.fresh(
                    "filter_step", **shared,
                    xhat=self._xs[0, j], P=self._ps[side][j], xhat_new=self._xs[1, j], P_new=self._ps[1 - side][j],
                    payload=self._hyp_payload[j:j + 1], mismatch=self._mismatch[j:j + 1],
                    loglik=self.loglik[j:j + 1], mahalanobis=self.mahalanobis[j:j + 1], score=self._score[j:j + 1],
                    residual=self.residuals[j]))
        self._side = 0
        self.friction_gate_kg = friction_gate_kg
        self._coulomb = coulomb_band(model.params) if friction else np.zeros(n)
        self._smoothing = model.params.coulomb_smoothing_rad_s
        self.weight = 1.0

    @property
    def xhat(self) -> np.ndarray:
        """(K, 2n) filter states after the last update."""
        return self._xs[0]

    @property
    def P(self) -> np.ndarray:  # noqa: N802 - the covariance's usual name
        """(K, 2n, 2n) filter covariances after the last update."""
        return np.array(self._ps[self._side])

    @property
    def log_p(self) -> np.ndarray:
        """Log hypothesis probabilities after the last update."""
        return self._posterior.log_p.copy()

    def hypotheses(self) -> tuple[np.ndarray, np.ndarray]:
        """What each filter assumes now.

        Returns
        -------
        (ndarray, ndarray), each shape (K,)
            The payload each filter assumes, and its mismatch against a_hat used for the forcing (kg).
        """
        if self.reading == "absolute":
            pay = self.bank.copy()
        else:
            pay = np.clip(self.estimate + self.sign * self.bank, 0.0, self.max_kg)
        mismatch = pay - self.estimate if self.forcing else np.zeros(self.K)
        return pay, mismatch

    def update(self, sample: Sample) -> float:
        """Run the K filters on ``sample``, then update the probabilities and a_hat.

        Parameters
        ----------
        sample : Sample
            This sample's error and the previous sample's state.

        Returns
        -------
        float
            The new payload estimate a_hat (kg).
        """
        if not self._torque_model:  # the regressor at the measured state
            yk = self._yp.inp
            yk["q"][:], yk["qd"][:], yk["qdd"][:] = sample.q, sample.qd, sample.qdd_des
            self._yp()
        elif sample.yp_des is not None and sample.tau_des0 is not None:  # precomputed by the loop
            self._yp_lin[:], self._tau_des0[:] = sample.yp_des, sample.tau_des0
        else:
            d = self._desired.inp
            d["q_des"][:], d["qd_des"][:], d["qdd_des"][:] = sample.q_des, sample.qd_des, sample.qdd_des
            self._desired()
        if self._about_desired:  # the desired terms at sample k too: only the loop knows them
            if sample.yp_des_next is None or sample.tau_des0_next is None:
                raise ValidationError("estimator.filter_model", "'desired' needs the desired terms of sample k "
                                      "(Sample.yp_des_next, Sample.tau_des0_next), which the loop provides")
            self._yp_next[:], self._tau_des0_next[:] = sample.yp_des_next, sample.tau_des0_next
        self._a_hat[0] = self.estimate
        # F' where the model is linearised: about the desired motion, or at the measured state
        self._q[:], self._qd[:] = (sample.q_des, sample.qd_des) if self._about_desired else (sample.q, sample.qd)
        self._z[:] = sample.z
        self._tau[:] = sample.tau
        pay, mismatch = self.hypotheses()
        self._hyp_payload[:] = self.estimate if self.model_payload == "estimate" else pay
        self._mismatch[:] = mismatch
        for binding in self._bindings[self._side]:
            binding()
        self._side = 1 - self._side
        if self.friction_gate_kg:
            self.weight = friction_gate(self.friction_gate_kg, self._coulomb, self._smoothing, sample.qd_des,
                                        self._yp_lin)
            self._posterior.weigh(self.weight)
        estimate, mean = self._posterior.update(sample.t)
        if self.reading == "absolute":
            self.estimate = estimate
        else:
            f = {"paper": -self.residuals[self._middle, 1 if self.n > 1 else 0],
                 "score": self._score[self._nearest_zero], "none": 1.0}[self.direction]
            if f != 0.0:
                self.sign = 1.0 if f > 0 else -1.0
            self.estimate = min(max(self.estimate + self.sign * mean, 0.0), self.max_kg)  # eq. 16
        return self.estimate
