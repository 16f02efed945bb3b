"""``Controller``: MMBC (or any registered estimator with eq. 18) stepped in the user's own loop.

One object holds everything a control sample needs: the desired motion sampled at the control
rate, what depends on it alone (``desired_terms``), the gains, the estimator and eq. (18).  Each
call of :meth:`Controller.step` takes the encoder reading of this sample and returns the torque to
hold until the next one, saturated at the arm's limits.  The first sample, the velocity estimate
(a backward difference), the estimator's one-sample history and its look-ahead are handled
inside.  The package's own simulation (:func:`mmbc_casadi.simulate`, Python engine) drives this
same object against its plant::

    ctrl = Controller(model, Trajectory.rest_to_rest(q0, q1, 1.5))
    for k in range(ctrl.samples):
        tau = ctrl.step(read_encoders())   # rad -> N m, held for 1 / rate_hz s
        apply(tau)

Sample k is at t = k / rate_hz.  Nothing is allocated per step.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from mmbc_casadi.config.scenario import Scenario
from mmbc_casadi.config.settings import ControlSettings
from mmbc_casadi.errors import MMBCError, SimulationError, ValidationError
from mmbc_casadi.estimators.base import Estimator, Sample, Setup, estimator_options
from mmbc_casadi.estimators.registry import lookup, register
from mmbc_casadi.model import Model
from mmbc_casadi.sim.controller import ControlLaw, Gains, design_gains, desired_terms
from mmbc_casadi.sim.plant import payload_schedule
from mmbc_casadi.sim.trajectory import Trajectory


class Controller:
    """A model-based controller with a payload estimator, for any loop: a real arm, MuJoCo, ROS.

    Parameters
    ----------
    model : Model
        The arm (:func:`mmbc_casadi.load_model`).
    trajectory : Trajectory
        The desired motion, in the model's joint coordinates (rad).
    estimator : str or Estimator subclass
        A registered estimator (``"mmbc"``, ``"smbc"``, ``"slotine-li"``, ...), ``"module:Class"``,
        ``"file.py:Class"``, or the class itself.
    rate_hz : float
        Control rate (Hz): :meth:`step` is called every 1 / rate_hz s.
    settings : Mapping, optional
        Scenario tables for the built-in estimators and the design, validated as in a scenario file:
        ``{"estimator": {"bank_kg": [0, 1, 2, 3]}, "controller": {"initial_estimate_kg": 1.0}}``
        (tables ``controller``, ``estimator``, ``comparators``).
    options : Options instance or Mapping, optional
        The estimator's own options (its ``Options`` class, as a scenario's ``[estimators.<name>]``
        table gives them), e.g. a user's estimator's gain; an estimator without an ``Options`` takes none.
    gains : Gains, optional
        The PD gains; by default designed as in a scenario (``controller.natural_frequency_rad_s``,
        ``controller.damping_ratio`` at the smallest inertia along the trajectory), with the
        sampled loop's stability checked.
    friction : bool
        The model compensates the arm's friction (eq. 18 and the filters).
    duration_s : float, optional
        How long the controller runs (s); default the trajectory's duration.  A trajectory that
        ends at rest is held after its end.
    true_payload_kg : float or ndarray, optional
        The true payload (kg), constant or one value per sample: only for ``"smbc-informed"``, the
        one controller that is told the truth.
    true_offset_m : float
        The true payload's centre-of-mass offset (m), with ``true_payload_kg``.
    fused : bool, optional
        Run each MMBC sample as one compiled call of the fused step ``mmbc_step_k<K>`` (the fused
        engine's kernel; the same numbers to 1e-12).  Default: where the estimator allows (the
        built-in ``mmbc`` itself, the default estimator configuration, K in 1, 3, 5, 9, 17);
        ``False``: the estimator's kernels one by one, as :func:`mmbc_casadi.simulate`'s Python engine.

    Attributes
    ----------
    estimator : Estimator
        The estimator (its own state; read :attr:`estimate` for what eq. 18 used).
    gains : Gains
        The PD gains (read-only arrays).
    settings : ControlSettings
        The validated scenario tables.
    options : object or None
        The estimator's validated own options (``setup.options`` in its ``from_setup``).
    dt : float
        Control period (s).
    samples : int
        Samples the controller has a desired motion for (``k = 0 .. samples - 1``).
    fused : bool
        Whether each MMBC sample is the fused step (then :attr:`estimator` holds the configuration
        and its initial state only: read :attr:`estimate` and :attr:`probabilities`).

    Raises
    ------
    ValidationError
        A bad argument or option, named; a trajectory that does not fit the arm.
    """

    def __init__(self, model: Model, trajectory: Trajectory, *, estimator: str | type[Estimator] = "mmbc",
                 rate_hz: float = 142.0, settings: Mapping[str, Any] | None = None, options: Any = None,
                 gains: Gains | None = None,
                 friction: bool = True, duration_s: float | None = None,
                 true_payload_kg: float | np.ndarray | None = None, true_offset_m: float = 0.0,
                 fused: bool | None = None) -> None:
        if not isinstance(model, Model):
            raise ValidationError("model", f"expected a Model (load_model(...)), got {type(model).__name__}")
        if not isinstance(trajectory, Trajectory):
            raise ValidationError("trajectory", f"expected a Trajectory (Trajectory.rest_to_rest, .from_arrays, "
                                  f".from_csv, .via_points), got {type(trajectory).__name__}")
        if trajectory.n != model.n:
            raise ValidationError("trajectory", f"has {trajectory.n} joints, the arm {model.params.name!r} {model.n}")
        cls = _estimator_class(estimator)
        control = ControlSettings.build(model.params, cls.name, rate_hz=rate_hz, friction=friction, tables=settings)
        own = estimator_options(cls, options, "options")
        until = trajectory.duration if duration_s is None else duration_s
        if not isinstance(until, (int, float)) or not math.isfinite(until) or until < 0:
            raise ValidationError("duration_s", f"expected a time of at least 0 s, got {until!r}")
        t = np.arange(round(until * control.sample_rate_hz) + 1) * control.dt
        self._setup(model, cls, control, own, t, trajectory.table(t), gains, None, true_payload_kg, true_offset_m,
                    fused)

    @classmethod
    def from_scenario(cls, scenario: Scenario, model: Model | None = None, estimator: str | None = None,
                      gains: Gains | None = None, fused: bool | None = None) -> Controller:
        """The controller of one of a scenario's controllers, over the scenario's whole run.

        Parameters
        ----------
        scenario : Scenario
            A validated scenario (:func:`mmbc_casadi.parse_scenario`).
        model : Model, optional
            The arm, if already loaded (else the scenario's ``model``).
        estimator : str, optional
            Which of ``controller.controllers``; default the first.
        gains : Gains, optional
            The PD gains; by default designed from the scenario's ``[controller]`` table.
        fused : bool, optional
            As for :class:`Controller`.

        Returns
        -------
        Controller
            With the scenario's settings and desired motion; the informed SMBC is told the
            scenario's payload.
        """
        from mmbc_casadi.loop.motion import desired_motion  # the scenario's sampled motion, one definition
        from mmbc_casadi.model import load_model

        if not isinstance(scenario, Scenario):
            raise ValidationError("scenario", f"expected a Scenario (parse_scenario(...)), got "
                                  f"{type(scenario).__name__}")
        name = scenario.controller.controllers[0] if estimator is None else estimator
        if name not in scenario.controller.controllers:
            raise ValidationError("estimator", f"{name!r} is not one of the scenario's controllers "
                                  f"{list(scenario.controller.controllers)}")
        if model is not None:
            if not isinstance(model, Model):
                raise ValidationError("model", f"expected a Model (load_model(...)) or None, got "
                                      f"{type(model).__name__}")
            scenario.check_arm(model.params)
        t, desired = desired_motion(scenario)
        return cls._for_run(model or load_model(scenario.model), lookup(name), scenario, t, desired, gains, None,
                            payload_schedule(scenario.payload, t), fused)

    @classmethod
    def _for_run(cls, model: Model, estimator: type[Estimator], scenario: Scenario, t: np.ndarray,
                 desired: tuple[np.ndarray, np.ndarray, np.ndarray], gains: Gains | None,
                 terms: tuple[np.ndarray, np.ndarray] | None, truth: np.ndarray,
                 fused: bool | None = False) -> Controller:
        """A scenario's controller from what a simulation computed once for all its controllers (the Python
        engine's: its kernels one by one, unless ``fused``)."""
        self = cls.__new__(cls)
        self._setup(model, estimator, ControlSettings.from_scenario(scenario), scenario.options_of(estimator.name), t,
                    desired, gains, terms, truth, scenario.payload.offset_m, fused)
        return self

    def _setup(self, model: Model, cls: type[Estimator], settings: ControlSettings, options: Any, t: np.ndarray,
               desired: tuple[np.ndarray, np.ndarray, np.ndarray], gains: Gains | None,
               terms: tuple[np.ndarray, np.ndarray] | None, true_payload_kg: float | np.ndarray | None,
               true_offset_m: float, fused: bool | None = None) -> None:
        """Everything that depends on the desired motion alone, once (unless given); then :meth:`reset`."""
        ctl = settings.controller
        self.model, self.settings, self.dt = model, settings, settings.dt
        self._cls, self.options = cls, options
        self._q_des, self._qd_des, self._qdd_des = (np.ascontiguousarray(a, dtype=float) for a in desired)
        self.samples = len(t)
        if gains is None:
            gains = design_gains(model, self._q_des, ctl.natural_frequency_rad_s, ctl.damping_ratio, self.dt)
        elif not isinstance(gains, Gains):
            raise ValidationError("gains", f"expected Gains (design_gains(...)) or None, got {type(gains).__name__}")
        self.gains = gains
        terms = desired_terms(model, *desired, settings.friction) if terms is None else terms
        self._yp_des, self._tau_des0 = (np.ascontiguousarray(a, dtype=float) for a in terms)
        truth = None
        if true_payload_kg is not None:
            truth = np.broadcast_to(np.asarray(true_payload_kg, dtype=float), t.shape).copy()
            if not np.isfinite(truth).all() or (truth < 0).any():
                raise ValidationError("true_payload_kg", "must be finite and at least 0 kg")
        self._truth, self._offset_true = truth, float(true_offset_m)
        self._limit = model.params.array("torque_limit_nm")
        reason = _why_not_fused(cls, settings, options)
        if fused and reason:
            raise ValidationError("fused", f"the fused step runs the built-in mmbc's default configuration only: "
                                  f"{reason}")
        self.fused = reason is None if fused is None else bool(fused)
        self.reset()

    def reset(self) -> None:
        """Start again at sample 0: a fresh estimator at its initial estimate, no history.

        Raises
        ------
        SimulationError
            The estimator's ``from_setup`` raised, or returned something other than an instance of its class.
        """
        model, n = self.model, self.model.n
        setup = Setup(model=model, gains=self.gains, dt=self.dt, settings=self.settings,
                      true_payload_kg=self._truth, true_offset_m=self._offset_true, options=self.options)
        try:
            est = self._cls.from_setup(setup)
        except MMBCError:  # a built-in's own refusal (the informed SMBC without the truth), as it is
            raise
        except (Exception, SystemExit) as exc:  # the user's code: a failed run, named, never an exit
            raise SimulationError(f"{self._cls.name}: t = 0.0000 s: from_setup raised "
                                  f"{type(exc).__name__}: {_first_line(exc)}") from exc
        if not isinstance(est, self._cls):
            raise SimulationError(f"{self._cls.name}: t = 0.0000 s: from_setup returned {type(est).__name__}, not "
                                  f"a {self._cls.__name__}")
        self.estimator = est
        self._max_kg = float(model.params.payload_max_kg)
        self._law = ControlLaw(model, self.gains, self.settings.friction, with_offset=self.estimator.uses_offset)
        self._velocity = model.kernels.fresh("velocity_estimate", dt=np.array([self.dt]), first=np.ones(1))
        self._actuate = model.kernels.fresh("actuate", limit=self._limit, noise=np.zeros(n))
        self._q = self._velocity.inp["q_meas"]
        self._q_prev = self._velocity.inp["q_prev"]
        self._qd = self._velocity.out["qd_est"]
        self._first = self._velocity.inp["first"]
        self._tau_cmd = self._actuate.inp["tau"]
        self.torque = self._actuate.out["tau_applied"]
        self._sample = Sample(t=0.0, z=np.zeros(n), q=np.zeros(n), qd=np.zeros(n), tau=np.zeros(n),
                              qdd_des=np.zeros(n), q_des=np.zeros(n), qd_des=np.zeros(n), yp_des=np.zeros(n),
                              tau_des0=np.zeros(n), yp_des_next=np.zeros(n), tau_des0_next=np.zeros(n))
        self.sample = 0
        self._held = 0  # samples whose estimator update a missed measurement withholds
        self._predicted = np.zeros(n)
        self._check_outputs(0)
        self.estimate, self.offset_estimate = float(est.estimate), float(est.offset_estimate)
        self.saturated = False
        if self.fused:
            self._reset_fused()

    def _reset_fused(self) -> None:
        """The fused step bound once: its constant ports set, its history ports aimed at this controller's
        history, the bank's state at t0 (the fused engine's :func:`~.fused.mmbc_start`)."""
        from mmbc_casadi.loop import fused

        est = self.settings.estimator
        step = self.model.kernels.fresh(f"mmbc_step_k{len(est.bank_kg)}",
                                        **fused.mmbc_constants(self.model, est, self.gains, self.dt,
                                                               self.settings.friction))
        s = self._sample
        for port, array in (("q_prev", s.q), ("qd_prev", s.qd), ("tau_prev", s.tau), ("q_meas", self._q)):
            step.point(port, array)
        # the desired motion and its terms: rows of the controller's tables, aimed at (no copy) every sample
        self._aim_now = [step.aimer(port, table) for port, table in (
            ("q_des", self._q_des), ("qd_des", self._qd_des), ("qdd_des", self._qdd_des), ("yp_des", self._yp_des),
            ("tau_des0", self._tau_des0))]
        self._aim_before = [step.aimer(port, table) for port, table in (
            ("q_des_prev", self._q_des), ("qd_des_prev", self._qd_des), ("yp_prev", self._yp_des),
            ("tau_des0_prev", self._tau_des0))]
        start = fused.mmbc_start(self.model, est)
        inp = step.inp
        inp["log_p"][:], inp["support"][:], inp["best"][:] = start["log_p"], start["support"], start["best"]
        inp["windows"].ravel(order="F")[:] = start["windows"]
        inp["P"].ravel(order="F")[:] = start["P"]
        inp["bank_xhat"][:] = 0.0
        inp["payload"][0] = self.estimator.estimate
        self._step = step
        self._state = [(step.out[f"{name}_new"], inp[name]) for name in
                       ("bank_xhat", "P", "log_p", "support", "windows", "best", "payload")]
        self.estimator.probabilities = np.exp(start["log_p"])  # the bank's probabilities at t0, as the Python bank

    @property
    def time(self) -> float:
        """The time of the next sample (s)."""
        return self.sample * self.dt

    @property
    def probabilities(self) -> np.ndarray | None:
        """The estimator's hypothesis probabilities after the last step (a multiple-model estimator), else None."""
        if self.fused and self.sample > 1:
            return self._step.out["probabilities"]
        return self.estimator.probabilities

    @property
    def desired_motion(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The desired position (rad), velocity (rad/s) and acceleration (rad/s^2) at every sample, each of shape
        (samples, n) (read-only views)."""
        views = tuple(a.view() for a in (self._q_des, self._qd_des, self._qdd_des))
        for v in views:
            v.flags.writeable = False
        return views  # type: ignore[return-value]

    @property
    def desired(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The desired position (rad), velocity (rad/s) and acceleration (rad/s^2) of the next sample."""
        k = min(self.sample, self.samples - 1)
        return self._q_des[k], self._qd_des[k], self._qdd_des[k]

    def skip(self) -> np.ndarray:
        """A sample whose measurement is missing: predict it, and hold the estimate.

        The position is predicted from the last sample's by its velocity estimate,
        ``q_prev + dt * qd_prev``; eq. (18) runs on that prediction (the velocity estimate is then
        the last one), and the estimator is not updated at this sample nor at the next one (whose
        history is this prediction): the estimate and probabilities hold, and the estimator resumes
        from its last state with the second real measurement after the gap.

        Returns
        -------
        ndarray, shape (n,)
            The torque (N m), saturated, as :meth:`step` returns it.

        Raises
        ------
        SimulationError
            At the first sample (there is nothing to predict from), or past the last sample.
        """
        if self.sample == 0:
            raise SimulationError(f"{self._cls.name}: sample 0 (t = 0.0000 s): the first measurement cannot be "
                                  "skipped (nothing to predict it from)")
        np.multiply(self._qd, self.dt, out=self._predicted)
        self._predicted += self._q_prev
        self._held = 2
        return self.step(self._predicted)

    def step(self, q_meas: np.ndarray | None) -> np.ndarray:
        """One control sample: the torque to hold until the next one.

        Parameters
        ----------
        q_meas : ndarray, shape (n,), or None
            The measured joint positions at this sample (rad, the model's joint coordinates); None
            for a missed measurement (:meth:`skip`).

        Returns
        -------
        ndarray, shape (n,)
            The torque (N m), saturated at the arm's limits (:attr:`saturated` says whether any
            joint was).  The controller's own buffer, overwritten by the next step: copy it to keep it.

        Raises
        ------
        ValidationError
            ``q_meas`` of the wrong shape.
        SimulationError
            A non-finite measurement, or a step past the last sample, naming the sample.
        """
        if q_meas is None:
            return self.skip()
        if self.fused and self.sample > 0 and not self._held:
            k, tau = self._fused_sample(q_meas)
        else:
            k = self._observe(q_meas)
            q, qd, est = self._q, self._qd, self.estimator
            q_des, qd_des, qdd_des = self._q_des[k], self._qd_des[k], self._qdd_des[k]
            try:  # the estimator may be the user's code: whatever it raises is a failed run at this sample
                tau = est.torque(q, qd, q_des, qd_des, qdd_des)
            except (Exception, SystemExit) as exc:
                raise self._failure(k, exc) from exc
            if tau is None:
                tau = self._law(q, qd, q_des, qd_des, qdd_des, self.estimate, est.offset_estimate)
        self._tau_cmd[:] = tau
        self._actuate()
        self.saturated = bool(self._actuate.out["saturated"][0])
        self._remember(k, self.torque)
        return self.torque

    def observe(self, q_meas: np.ndarray, tau_applied: np.ndarray) -> float:
        """One sample of a recorded run: update the estimator as :meth:`step` would, with the torque the log says
        was applied over the next period instead of eq. (18)'s.

        Parameters
        ----------
        q_meas : ndarray, shape (n,)
            The measured joint positions at this sample (rad).
        tau_applied : ndarray, shape (n,)
            The torque applied from this sample to the next (N m, after saturation).

        Returns
        -------
        float
            The estimate at this sample (kg), as :attr:`estimate`.

        Raises
        ------
        ValidationError
            An estimator with a torque law of its own (Slotine-Li: its estimate adapts in its law), or bad shapes.
        SimulationError
            A non-finite value, or a sample past the last, naming it.
        """
        if type(self.estimator).torque is not Estimator.torque:
            raise ValidationError("estimator", f"{self.estimator.name!r} adapts inside its own torque law: it cannot "
                                  "be run on a recorded run")
        if self.fused and self.sample > 0 and not self._held:
            k, _ = self._fused_sample(q_meas)
        else:
            k = self._observe(q_meas)
        try:
            self._tau_cmd[:] = tau_applied
        except (ValueError, TypeError):
            raise ValidationError("tau_applied", f"expected {self.model.n} joint torques (N m), got "
                                  f"{np.shape(tau_applied)}") from None
        self._remember(k, self._tau_cmd)
        return self.estimate

    def _fused_sample(self, q_meas: np.ndarray) -> tuple[int, np.ndarray]:
        """Sample k >= 1 as the fused step: the velocity estimate, the bank's update and eq. (18) in one call."""
        k = self._checked_measurement(q_meas)
        step = self._step
        for aim in self._aim_now:
            aim(k)
        for aim in self._aim_before:
            aim(k - 1)
        step()
        if step.out["valid"][0] != 1.0:
            raise SimulationError(f"{self._cls.name}: sample {k} (t = {k * self.dt:.4f} s): a filter gave a "
                                  "non-finite likelihood")
        for new, old in self._state:
            old[:] = new
        self._qd[:] = step.out["qd_est"]
        self.estimate = float(step.out["payload_new"][0])
        return k, step.out["tau"]

    def _checked_measurement(self, q_meas: np.ndarray) -> int:
        """This sample's index, once ``q_meas`` (its shape, finite values) is in the measurement buffer."""
        k = self.sample
        if k >= self.samples:
            raise SimulationError(f"{self._cls.name}: sample {k} (t = {k * self.dt:.4f} s) is past the "
                                  f"controller's last, {self.samples - 1}; make it with a longer duration_s")
        q = self._q
        try:
            q[:] = q_meas
        except (ValueError, TypeError):
            raise ValidationError("q_meas", f"expected {self.model.n} joint positions (rad), got "
                                  f"{np.shape(q_meas)}") from None
        total = float(q.sum())
        if total - total != 0.0:  # NaN or inf, without allocating
            raise SimulationError(f"{self._cls.name}: sample {k} (t = {k * self.dt:.4f} s): the measurement is not "
                                  f"finite: {q_meas}")
        return k

    def _observe(self, q_meas: np.ndarray) -> int:
        """This sample's measurement, velocity estimate and estimator update; returns the sample's index."""
        k = self._checked_measurement(q_meas)
        q, sample = self._q, self._sample
        self._velocity()
        est = self.estimator
        if self._held:
            self._held -= 1
        elif k > 0:
            sample.t = k * self.dt
            np.subtract(q, self._q_des[k], out=sample.z)
            try:  # the estimator may be the user's code: whatever it raises is a failed run at this sample
                est.update(sample)
                self._check_outputs(k)
            except (Exception, SystemExit) as exc:
                raise self._failure(k, exc) from exc
        if not self.fused:
            self.estimate, self.offset_estimate = est.estimate, est.offset_estimate  # what eq. 18 uses now
        return k

    def _failure(self, k: int, exc: BaseException) -> SimulationError:
        """What the estimator's code raised at sample ``k``, as a failed run naming the controller and the time."""
        if isinstance(exc, SimulationError):
            text = str(exc)
            return SimulationError(text if text.startswith(f"{self._cls.name}: ") else f"{self._cls.name}: {text}")
        return SimulationError(f"{self._cls.name}: sample {k} (t = {k * self.dt:.4f} s): the estimator raised "
                               f"{type(exc).__name__}: {_first_line(exc)}")

    def _check_outputs(self, k: int) -> None:
        """Refuse an estimator's outputs that eq. (18) cannot use, naming the controller and the time.

        The estimate must be a real number in [0, the arm's ``payload_max_kg``] (kg), the offset
        estimate a finite real (m), the probabilities (if any) an array of finite numbers.  No
        allocation but a scalar: it runs every sample.

        Parameters
        ----------
        k : int
            The sample the outputs are of.

        Raises
        ------
        SimulationError
            The first output that is not, with its value.
        """
        est = self.estimator
        a, offset, p = est.estimate, est.offset_estimate, est.probabilities
        why = None
        if not isinstance(a, _REALS) or isinstance(a, bool) or not 0.0 <= a <= self._max_kg:
            why = f"estimate {a!r} is not a payload in [0, {self._max_kg:g}] kg (the arm's payload_max_kg)"
        elif not isinstance(offset, _REALS) or isinstance(offset, bool) or offset - offset != 0.0:
            why = f"offset_estimate {offset!r} is not a finite number (m)"
        elif p is not None:
            if not isinstance(p, np.ndarray):
                why = f"probabilities are a {type(p).__name__}, not an ndarray"
            else:
                total = float(p.sum()) if p.dtype.kind in "fiu" else math.nan
                if total - total != 0.0:
                    why = f"probabilities {p} are not finite numbers"
        if why is not None:
            raise SimulationError(f"{self._cls.name}: sample {k} (t = {k * self.dt:.4f} s): the {why}")

    def _remember(self, k: int, tau_applied: np.ndarray) -> None:
        """Sample ``k`` becomes the next one's history: its measurement, velocity, applied torque and desired motion."""
        sample, nxt = self._sample, min(k + 1, self.samples - 1)
        self._q_prev[:] = self._q
        self._first[0] = 0.0
        sample.q[:], sample.qd[:], sample.tau[:] = self._q, self._qd, tau_applied
        if self.fused:  # the fused step reads the desired motion's rows itself
            self.sample = k + 1
            return
        sample.qdd_des[:] = self._qdd_des[k]
        sample.q_des[:], sample.qd_des[:] = self._q_des[k], self._qd_des[k]
        sample.yp_des[:], sample.tau_des0[:] = self._yp_des[k], self._tau_des0[k]  # type: ignore[index]
        sample.yp_des_next[:], sample.tau_des0_next[:] = self._yp_des[nxt], self._tau_des0[nxt]  # type: ignore[index]
        self.sample = k + 1


_REALS = (int, float, np.integer, np.floating)
"""What an estimate may be (a bool is an int, and is refused apart)."""


def _first_line(exc: BaseException) -> str:
    """The first line of an exception's text (its exit code for a SystemExit)."""
    return (str(exc).strip().splitlines() or [""])[0][:200]


def _estimator_class(estimator: object) -> type[Estimator]:
    """The estimator class named by ``estimator`` (a name or the class itself)."""
    if isinstance(estimator, type) and issubclass(estimator, Estimator):
        if "name" not in vars(estimator):  # as a scenario's "module:Class" name registers it
            register(f"{estimator.__module__}:{estimator.__qualname__}")(estimator)
        return estimator
    if not isinstance(estimator, str):
        raise ValidationError("estimator", f"expected an estimator name or an Estimator subclass, got "
                              f"{type(estimator).__name__}")
    return lookup(estimator)


def _why_not_fused(cls: type[Estimator], settings: ControlSettings, options: Any) -> str | None:
    """Why the fused step cannot run ``cls`` with ``settings``, or None."""
    from mmbc_casadi.estimators.base import fused_family
    from mmbc_casadi.loop import fused

    if fused_family(cls) != "mmbc":
        return f"{cls.name!r} is not the built-in mmbc"
    if options is not None:
        return "the estimator has options of its own"
    return fused.unsupported_estimator(settings.estimator)
