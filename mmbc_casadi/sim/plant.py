"""The simulated arm: eq. (1) integrated by RK4 with the torque held over each period.

Torque is saturated at the joint limits, then white Gaussian torque noise of strength Q
(N^2 m^2 s) is added as a piecewise-constant sample of variance Q / dt (the ``actuate``
kernel).  Positions are measured through encoders: rounded to whole counts, the paper's
uniform +-1/2-count noise (the ``measure`` kernel).  Every formula is a compiled kernel, the
same ones the fused engine's sample kernels call.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mmbc_casadi.kernels.declaration import PLANT_SUBSTEPS
from mmbc_casadi.model import Model

FRICTION_MODELS = ("smooth", "stiction")
"""``simulation.friction_model``: the plant's Coulomb law (see :class:`Plant`)."""

EVENT_TIME_TOLERANCE_S = 1e-12
"""A payload event applies from the first sample at or after its time, less this (s)."""


def draw_torque_noise(rng: np.random.Generator, steps: int, n: int, strength: float, dt: float) -> np.ndarray:
    """The whole run's torque noise (N m), one row per period.

    Parameters
    ----------
    rng : numpy.random.Generator
        The run's generator.
    steps : int
        Control periods.
    n : int
        Joints.
    strength : float
        Q (N^2 m^2 s); white noise held over each period has variance Q / dt.
    dt : float
        Control period (s).

    Returns
    -------
    ndarray, shape (steps, n)
        Drawn at once, the same numbers as one draw per period; zeros when Q = 0.
    """
    if strength <= 0:
        return np.zeros((steps, n))
    return np.sqrt(strength / dt) * rng.standard_normal((steps, n))


def payload_schedule(payload: Any, t: np.ndarray) -> np.ndarray:
    """True payload (kg) at each time of ``t``.

    Parameters
    ----------
    payload : Payload
        The scenario's ``payload`` table (:class:`mmbc_casadi.config.scenario.Payload`): ``mass_kg`` at
        t0, then each of ``events`` (``time_s``, ``mass_kg``).
    t : ndarray
        Sample times (s).

    Returns
    -------
    ndarray
        The mass carried at each time (kg).
    """
    mass = np.full(len(t), payload.mass_kg, dtype=float)
    for ev in payload.events:
        mass[t >= ev.time_s - EVENT_TIME_TOLERANCE_S] = ev.mass_kg
    return mass


class Plant:
    """The arm over a run: encoders, actuators (saturation and noise), RK4 integration.

    Parameters
    ----------
    model : Model
        The arm and its kernels.
    q0 : ndarray, shape (n,)
        Initial position (rad), at rest.
    dt : float
        Control period (s).
    substeps : int
        RK4 sub-steps per period (``plant_step`` fuses PLANT_SUBSTEPS of them).
    friction : bool
        Viscous and Coulomb friction in the arm.
    quantization : bool
        Measure whole encoder counts (else the exact position).
    noise : ndarray, shape (steps, n)
        Torque noise of each period (N m), e.g. from :func:`draw_torque_noise`.
    payload_offset : float
        The payload's centre-of-mass offset beyond the wrist centre (m).
    friction_model : {"smooth", "stiction"}
        The Coulomb friction law: the arm's own, Fc tanh(qdot / eps) (the model the controller assumes), or
        dry friction that can hold a joint still, found implicitly at each sub-step's start and held over it
        (the ``rk4_substep_stiction`` kernel); the same levels and viscous friction.

    Attributes
    ----------
    x : ndarray, shape (2n,)
        State [q; qdot] (rad, rad/s).
    applied : ndarray, shape (n,)
        The torque applied over the current period, after saturation, before noise (N m).
    """

    def __init__(self, model: Model, q0: np.ndarray, dt: float, substeps: int, friction: bool, quantization: bool,
                 noise: np.ndarray, payload_offset: float = 0.0, friction_model: str = "smooth") -> None:
        if friction_model not in FRICTION_MODELS:
            raise ValueError(f"friction_model {friction_model!r} is not one of {', '.join(FRICTION_MODELS)}")
        self._init_encoders_and_actuators(model, q0, quantization, noise)
        ks = model.kernels
        name = "plant_step" if substeps == PLANT_SUBSTEPS else "rk4_substep"
        if friction_model == "stiction":
            name += "_stiction"
        if payload_offset:
            name += "_offset"
        fused = name.startswith("plant_step")
        self._k = ks.fresh(name, tau=self._actuate.out["tau_plant"])
        if payload_offset:
            self._k.inp["payload_offset"][0] = payload_offset
        self._repeat = 1 if fused else substeps  # sub-steps called from here
        self._k.inp["dt" if fused else "h"][:] = dt if fused else dt / substeps
        self._k.inp["friction_scale"][:] = 1.0 if friction else 0.0

    def _init_encoders_and_actuators(self, model: Model, q0: np.ndarray, quantization: bool,
                                     noise: np.ndarray) -> None:
        """The state at rest at ``q0`` (rad), the encoders and the actuators: what every plant shares.

        Parameters
        ----------
        model : Model
            The arm and its kernels.
        q0 : ndarray, shape (n,)
            Initial position (rad).
        quantization : bool
            Measure whole encoder counts (else the exact position).
        noise : ndarray, shape (steps, n)
            Torque noise of each period (N m).
        """
        n = self.n = model.n
        ks = model.kernels
        self.x = np.concatenate([np.asarray(q0, dtype=float), np.zeros(n)])
        self._noise = np.vstack([np.asarray(noise, dtype=float).reshape(-1, n), np.zeros((1, n))])
        self._measure = ks.fresh("measure", x=self.x, quantum=model.params.quantum.copy(),
                                 quantize=np.array([1.0 if quantization else 0.0]))
        self._actuate = ks.fresh("actuate", limit=model.params.array("torque_limit_nm"), noise=self._noise[0])
        self.applied = self._actuate.out["tau_applied"]
        self._period = 0

    @property
    def q(self) -> np.ndarray:
        """Joint positions (rad)."""
        return self.x[: self.n]

    @property
    def qd(self) -> np.ndarray:
        """Joint velocities (rad/s)."""
        return self.x[self.n:]

    def measure(self, q_des: np.ndarray | None = None) -> np.ndarray:
        """Encoder reading of the joint positions (rad); also sets ``z`` = reading - ``q_des``.

        Parameters
        ----------
        q_des : ndarray, shape (n,), optional
            The desired position now (rad); the last one given is kept.

        Returns
        -------
        ndarray, shape (n,)
            The kernel's output buffer, overwritten by the next call (copy it to keep it).
        """
        if q_des is not None:
            self._measure.inp["q_des"][:] = q_des
        self._measure()
        return self._measure.out["q_meas"]

    @property
    def z(self) -> np.ndarray:
        """The last measurement's position error, reading - q_des (rad); the kernel's buffer."""
        return self._measure.out["z"]

    def actuate(self, tau_command: np.ndarray) -> bool:
        """Saturate the command into ``applied`` and add this period's noise (the ``actuate`` kernel).

        Parameters
        ----------
        tau_command : ndarray, shape (n,)
            The controller's torque (N m).

        Returns
        -------
        bool
            Whether any joint's command exceeded its limit.
        """
        self._actuate.inp["tau"][:] = tau_command
        self._actuate.point("noise", self._noise[self._period])
        self._actuate()
        return bool(self._actuate.out["saturated"][0])

    def integrate(self, payload: float) -> None:
        """Integrate one control period with the actuated torque held.

        Parameters
        ----------
        payload : float
            The payload carried over the period (kg).
        """
        k = self._k
        k.inp["payload"][0] = payload
        k.inp["x"][:] = self.x
        for _ in range(self._repeat):
            k()
            k.inp["x"][:] = k.out["x_next"]
        self.x[:] = k.out["x_next"]
        self._period += 1

    def step(self, tau_command: np.ndarray, payload: float) -> bool:
        """:meth:`actuate` then :meth:`integrate`: one control period.

        Parameters
        ----------
        tau_command : ndarray, shape (n,)
            The controller's torque (N m).
        payload : float
            The payload carried over the period (kg).

        Returns
        -------
        bool
            Whether any joint's command exceeded its limit.
        """
        saturated = self.actuate(tau_command)
        self.integrate(payload)
        return saturated
