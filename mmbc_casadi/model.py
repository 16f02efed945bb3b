"""The numpy-facing model: ``load_model("puma560")``.

Angles in radians in the paper's convention (ready pose = (0, -pi/2, pi/2)), SI units,
``payload`` in kg, arrays of shape (n,) or (n, n).  Every method validates its arguments
(shape, finiteness, payload range) and names the argument that is wrong.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mmbc_casadi.arm.params import ArmParams, load_params
from mmbc_casadi.errors import SimulationError, ValidationError, did_you_mean
from mmbc_casadi.kernels.declaration import KERNELS_BY_NAME
from mmbc_casadi.runtime.loader import BACKENDS, KernelSet, load_kernels
from mmbc_casadi.validate import arm_source, boolean, number, one_of, optional_text, vector

# Public argument names of kernel ports.
_API_NAME = {"qd": "qdot", "qdd": "qddot", "friction_scale": "friction"}

MAX_DRIFT_S = 3600.0
"""The longest run :meth:`Model.energy_drift` makes (s)."""
MAX_DRIFT_STEPS = 1_000_000
"""The most steps :meth:`Model.energy_drift` takes."""
MAX_STEP_S = 1.0
"""s; the longest ``dt`` (or RK4 sub-step ``h``) the API integrates over: the period of the slowest sample rate."""

_STEP_PORTS = ("dt", "h")


def _check_kernel_args(kernel: str, ports: list[str], args: dict[str, object]) -> None:
    """Raise ValidationError for an unknown kernel, a missing argument or one the kernel does not take."""
    if kernel not in KERNELS_BY_NAME:
        raise ValidationError("kernel", f"unknown {kernel!r}{did_you_mean(str(kernel), KERNELS_BY_NAME)}; "
                              f"allowed: {', '.join(KERNELS_BY_NAME)}")
    names = [_API_NAME.get(p, p) for p in ports]
    for name in names:
        if name not in args:
            raise ValidationError(name, f"missing: {kernel} takes {', '.join(names)}")
    for name in args:
        if name not in names:
            raise ValidationError(name, f"{kernel} takes no such argument{did_you_mean(name, names)}; "
                                  f"it takes {', '.join(names)}")


def _check_finite_result(kernel: str, outputs: list[np.ndarray], args: dict[str, object]) -> None:
    """Raise SimulationError when a kernel's result is not finite (e.g. an RK4 step far too long)."""
    if all(np.all(np.isfinite(v)) for v in outputs):
        return
    step = next((f" over dt = {args[p]} s" for p in _STEP_PORTS if p in args), "")
    raise SimulationError(f"{kernel}: the result is not finite{step}; the inputs are outside what the model "
                          "integrates (use a shorter step)")


class Model:
    """Dynamics of one arm evaluated by its kernels (compiled C, or the VM fallback).

    Made by :func:`load_model`.  Angles in radians in the paper's convention, SI units; ``n`` is
    the number of joints.  Every method checks its arguments and raises
    :class:`~mmbc_casadi.errors.ValidationError` naming the one that is wrong.

    Parameters
    ----------
    params : ArmParams
        The arm's parameters, as read from its parameter file.
    kernels : KernelSet
        The arm's kernels, bound and ready (see :func:`mmbc_casadi.runtime.loader.load_kernels`).

    Attributes
    ----------
    params : ArmParams
        As given.
    kernels : KernelSet
        As given; ``kernels[name]`` is one kernel with its buffers.
    n : int
        Number of joints (degrees of freedom).
    """

    def __init__(self, params: ArmParams, kernels: KernelSet) -> None:
        self.params = params
        self.kernels = kernels
        self.n = params.dof
        self._workspace: dict[str, Any] = {}  # this Model's own bindings of the kernels it has called

    def copy(self) -> Model:
        """A Model of the same arm and library with a workspace of its own: one per thread.

        A Model's methods write into buffers it owns (its workspace, as Pinocchio's ``Data``), so two
        Models, even of one arm, never share a buffer; one Model is not to be called from two threads at once.

        Returns
        -------
        Model
            The same parameters and kernel library, an empty workspace.
        """
        return Model(self.params, self.kernels)

    @property
    def backend(self) -> str:
        """Where the kernels run: ``"compiled"`` (C through ctypes) or ``"vm"`` (CasADi's virtual machine)."""
        return self.kernels.backend

    def _call(self, kernel: str, **args: object) -> list[np.ndarray]:
        k = self._workspace.get(kernel)
        if k is None:
            self.kernels[kernel]  # an unknown name raises here, as before
            k = self._workspace[kernel] = self.kernels.fresh(kernel)
        _check_kernel_args(kernel, list(k.inp), args)
        for port, buf in k.inp.items():
            name = _API_NAME.get(port, port)
            value = args[name]
            if port == "payload":
                buf[:] = number("payload", value, 0.0, self.params.payload_max_kg, unit="kg")
            elif port == "friction_scale":
                buf[:] = 1.0 if boolean("friction", value) else 0.0
            elif port in _STEP_PORTS:
                buf[:] = number(name, value, 0.0, MAX_STEP_S, open_low=True, unit="s")
            elif buf.size == 1:
                buf[:] = number(name, value)
            elif buf.ndim == 1:
                buf[:] = vector(name, value, buf.shape[0])
            else:
                arr = np.asarray(value, dtype=float)
                if arr.shape != buf.shape or not np.all(np.isfinite(arr)):
                    raise ValidationError(name, f"expected a finite array of shape {buf.shape}")
                buf[:] = arr
        k()
        res = [np.array(v) for v in k.out.values()]
        _check_finite_result(kernel, res, args)
        return res

    def along(self, kernel: str, **args: object) -> list[np.ndarray]:
        """Evaluate ``kernel`` at N points: each argument a constant or an array with N rows.

        Arguments are checked once, as whole arrays.

        Parameters
        ----------
        kernel : str
            Name of a declared kernel, e.g. ``"inverse_dynamics"``.
        **args : float, bool or array_like
            The kernel's inputs by their public names (``q``, ``qdot``, ``qddot``, ``tau``, ``payload``,
            ``friction``, ...): each either one value of the input's shape, used at every point, or an
            array of N such values stacked along a first axis.  All stacked arrays have the same N.

        Returns
        -------
        list of ndarray
            One array per output of the kernel, in its declared order, each of shape (N, ...) with the
            output's shape after the first axis (N = 1 when no argument is stacked).
        """
        if kernel not in KERNELS_BY_NAME:
            _check_kernel_args(kernel, [], args)
        k = self.kernels.fresh(kernel)
        _check_kernel_args(kernel, list(k.inp), args)
        rows: dict[str, np.ndarray] = {}
        count = None
        for port, buf in k.inp.items():
            name = _API_NAME.get(port, port)
            raw = args[name]
            value = (np.array(float(boolean("friction", raw))) if port == "friction_scale"
                     else np.asarray(raw, dtype=float))
            if not np.all(np.isfinite(value)):
                raise ValidationError(name, "must be finite")
            if port == "payload" and not (np.all(value >= 0) and np.all(value <= self.params.payload_max_kg)):
                raise ValidationError("payload", f"must be in [0, {self.params.payload_max_kg:g}] kg")
            if port in _STEP_PORTS and not (np.all(value > 0) and np.all(value <= MAX_STEP_S)):
                raise ValidationError(name, f"must be in (0, {MAX_STEP_S:g}] s")
            if value.shape == buf.shape or value.size == buf.size == 1:
                buf[...] = value.reshape(buf.shape)
            elif value.shape[1:] == buf.shape and (count is None or value.shape[0] == count):
                rows[port], count = value, value.shape[0]
            else:
                raise ValidationError(name, f"expected shape {buf.shape} or (N, *{buf.shape}), got {value.shape}")
        count = 1 if count is None else count

        def column_major(a: np.ndarray) -> np.ndarray:  # rows whose memory is each matrix in column-major order
            return np.ascontiguousarray(np.swapaxes(a, 1, 2)) if a.ndim == 3 else np.ascontiguousarray(a)

        logs = {port: column_major(v) for port, v in rows.items()}
        outs = {o: np.empty((count, *buf.shape[::-1])) for o, buf in k.out.items()}
        k.schedule({**logs, **outs}, 0, count - 1)
        res = [np.swapaxes(v, 1, 2) if v.ndim == 3 else v for v in outs.values()]
        _check_finite_result(kernel, res, args)
        return res

    def mass_matrix(self, q: np.ndarray, payload: float = 0.0) -> np.ndarray:
        """M(q; a) = D + N^2 M (kg m^2), symmetric positive definite.

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        payload : float, optional
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``; default 0.

        Returns
        -------
        ndarray, shape (n, n)
            The joint-space inertia matrix, the motors' reflected inertia N^2 M on its diagonal.
        """
        return self._call("mass_matrix", q=q, payload=payload)[0]

    def coriolis(self, q: np.ndarray, qdot: np.ndarray, payload: float = 0.0) -> np.ndarray:
        """Coriolis/centripetal torque vector C(q, qdot) qdot (N m).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        qdot : array_like, shape (n,)
            Joint velocities (rad/s).
        payload : float, optional
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``; default 0.

        Returns
        -------
        ndarray, shape (n,)
            C(q, qdot) qdot (N m).
        """
        return self._call("coriolis", q=q, qdot=qdot, payload=payload)[0]

    def coriolis_matrix(self, q: np.ndarray, qdot: np.ndarray, payload: float = 0.0) -> np.ndarray:
        """C(q, qdot) from the Christoffel symbols of M (Mdot - 2C is skew-symmetric).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        qdot : array_like, shape (n,)
            Joint velocities (rad/s).
        payload : float, optional
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``; default 0.

        Returns
        -------
        ndarray, shape (n, n)
            C(q, qdot) (N m s/rad), with C(q, qdot) qdot equal to :meth:`coriolis`.
        """
        return self._call("coriolis_matrix", q=q, qdot=qdot, payload=payload)[0]

    def gravity(self, q: np.ndarray, payload: float = 0.0) -> np.ndarray:
        """Torque that holds the arm still against gravity, g(q; a) (N m).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        payload : float, optional
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``; default 0.

        Returns
        -------
        ndarray, shape (n,)
            g(q; a) (N m).
        """
        return self._call("gravity", q=q, payload=payload)[0]

    def friction(self, qdot: np.ndarray, friction: bool = True) -> np.ndarray:
        """Viscous + Coulomb friction torque (N m); zero where ``friction`` is False.

        Parameters
        ----------
        qdot : array_like, shape (n,)
            Joint velocities (rad/s).
        friction : bool, optional
            False gives zeros (default True).

        Returns
        -------
        ndarray, shape (n,)
            The friction torque (N m), of the sign of ``qdot``: what the motors add to overcome it
            (the Coulomb part smoothed near zero speed).
        """
        return self._call("friction", qdot=qdot, friction=friction)[0]

    def inverse_dynamics(self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray, payload: float = 0.0,
                         friction: bool = True) -> np.ndarray:
        """tau = M qddot + C qdot + g + friction (N m), eq. (1).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        qdot : array_like, shape (n,)
            Joint velocities (rad/s).
        qddot : array_like, shape (n,)
            Joint accelerations (rad/s^2).
        payload : float, optional
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``; default 0.
        friction : bool, optional
            Include the joints' viscous and Coulomb friction (default True).

        Returns
        -------
        ndarray, shape (n,)
            The joint torques tau (N m) that give ``qddot``.
        """
        return self._call("inverse_dynamics", q=q, qdot=qdot, qddot=qddot, payload=payload, friction=friction)[0]

    def forward_dynamics(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload: float = 0.0,
                         friction: bool = True) -> np.ndarray:
        """qddot = M^-1 (tau - C qdot - g - friction) (rad/s^2), eq. (2).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        qdot : array_like, shape (n,)
            Joint velocities (rad/s).
        tau : array_like, shape (n,)
            Applied joint torques (N m).
        payload : float, optional
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``; default 0.
        friction : bool, optional
            Include the joints' viscous and Coulomb friction (default True).

        Returns
        -------
        ndarray, shape (n,)
            The joint accelerations qddot (rad/s^2).
        """
        return self._call("forward_dynamics", q=q, qdot=qdot, tau=tau, payload=payload, friction=friction)[0]

    def payload_regressor(self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray) -> np.ndarray:
        """Y_p = d tau / d payload (N m per kg).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        qdot : array_like, shape (n,)
            Joint velocities (rad/s).
        qddot : array_like, shape (n,)
            Joint accelerations (rad/s^2).

        Returns
        -------
        ndarray, shape (n,)
            Y_p (N m/kg): the torque is affine in the payload, tau(a) = tau(0) + a Y_p.
        """
        return self._call("payload_regressor", q=q, qdot=qdot, qddot=qddot)[0]

    def payload_split(self, q: np.ndarray, qdot: np.ndarray, friction: bool = True) -> dict[str, np.ndarray]:
        """The affine split ``M = M0 + a Mp``, ``n = n0 + a np`` (n = C qdot + g + friction).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        qdot : array_like, shape (n,)
            Joint velocities (rad/s).
        friction : bool, optional
            Include the joints' viscous and Coulomb friction (default True).

        Returns
        -------
        dict of str to ndarray
            ``"M0"`` and ``"Mp"``, shape (n, n) (kg m^2, kg m^2/kg); ``"n0"`` and ``"np"``, shape (n,)
            (N m, N m/kg).
        """
        m0, mp, n0, np_ = self._call("payload_split", q=q, qdot=qdot, friction=friction)
        return {"M0": m0, "Mp": mp, "n0": n0, "np": np_}

    def perturbation_jacobian(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload: float = 0.0,
                              friction: bool = True) -> np.ndarray:
        """F' = d[qdot; f] / d[q; qdot] at fixed tau, (2n, 2n).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        qdot : array_like, shape (n,)
            Joint velocities (rad/s).
        tau : array_like, shape (n,)
            Joint torques (N m).
        payload : float, optional
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``; default 0.
        friction : bool, optional
            Include the joints' viscous and Coulomb friction (default True).

        Returns
        -------
        ndarray, shape (2n, 2n)
            The Jacobian of the state derivative, f the forward dynamics of eq. (2).
        """
        return self._call("perturbation_jacobian", q=q, qdot=qdot, tau=tau, payload=payload, friction=friction)[0]

    def noise_input(self, q: np.ndarray, payload: float = 0.0) -> np.ndarray:
        """G = [0; M^-1] of eq. (20), (2n, n).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        payload : float, optional
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``; default 0.

        Returns
        -------
        ndarray, shape (2n, n)
            How a torque disturbance enters the state derivative.
        """
        return self._call("noise_input", q=q, payload=payload)[0]

    def closed_loop_matrix(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload: float,
                           kp: np.ndarray, kv: np.ndarray, friction: bool = True) -> np.ndarray:
        """F = F' - G [diag(kp) diag(kv)] of eq. (19).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        qdot : array_like, shape (n,)
            Joint velocities (rad/s).
        tau : array_like, shape (n,)
            Joint torques (N m).
        payload : float
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``.
        kp : array_like, shape (n,)
            Position gains (N m/rad).
        kv : array_like, shape (n,)
            Velocity gains (N m s/rad).
        friction : bool, optional
            Include the joints' viscous and Coulomb friction (default True).

        Returns
        -------
        ndarray, shape (2n, 2n)
            The linearised closed-loop state matrix F.
        """
        return self._call("closed_loop_matrix", q=q, qdot=qdot, tau=tau, payload=payload, kp=kp, kv=kv,
                          friction=friction)[0]

    def transition(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload: float, kp: np.ndarray,
                   kv: np.ndarray, qw: np.ndarray, dt: float, friction: bool = True) -> tuple[np.ndarray, ...]:
        """(Phi, Qd, Gamma): eq. (22), eq. (23) with Q = diag(qw), and (I dt + F dt^2/2) G.

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        qdot : array_like, shape (n,)
            Joint velocities (rad/s).
        tau : array_like, shape (n,)
            Joint torques (N m).
        payload : float
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``.
        kp : array_like, shape (n,)
            Position gains (N m/rad).
        kv : array_like, shape (n,)
            Velocity gains (N m s/rad).
        qw : array_like, shape (n,)
            Diagonal of the process-noise intensity Q (N^2 m^2 s).
        dt : float
            Sample period (s), in (0, 1].
        friction : bool, optional
            Include the joints' viscous and Coulomb friction (default True).

        Returns
        -------
        Phi : ndarray, shape (2n, 2n)
            State transition over ``dt``: the second-order series I + F dt + F^2 dt^2 / 2.
        Qd : ndarray, shape (2n, 2n)
            Discrete process-noise covariance, G Q G' dt.
        Gamma : ndarray, shape (2n, n)
            How a torque held over ``dt`` enters the state, (I dt + F dt^2/2) G.
        """
        return tuple(self._call("transition", q=q, qdot=qdot, tau=tau, payload=payload, kp=kp, kv=kv, qw=qw,
                                closed_loop=1.0,
                                dt=dt, friction=friction))

    def plant_step(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload: float, dt: float,
                   friction: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Integrate eq. (1) over ``dt`` with ``tau`` held (RK4, PLANT_SUBSTEPS sub-steps).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        qdot : array_like, shape (n,)
            Joint velocities (rad/s).
        tau : array_like, shape (n,)
            Joint torques (N m), held over the step.
        payload : float
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``.
        dt : float
            Step length (s), in (0, MAX_STEP_S] = (0, 1].
        friction : bool, optional
            Include the joints' viscous and Coulomb friction (default True).

        Returns
        -------
        q : ndarray, shape (n,)
            Joint angles after ``dt`` (rad).
        qdot : ndarray, shape (n,)
            Joint velocities after ``dt`` (rad/s).

        Raises
        ------
        ValidationError
            A bad argument, ``dt`` outside (0, 1] s included.
        SimulationError
            The integration's result is not finite (the step is too long for the motion).
        """
        x = np.concatenate([vector("q", q, self.n), vector("qdot", qdot, self.n)])
        (out,) = self._call("plant_step", x=x, tau=tau, payload=payload, dt=dt, friction=friction)
        return out[: self.n], out[self.n:]

    def payload_position(self, q: np.ndarray) -> np.ndarray:
        """Position of the payload (the wrist centre) in the base frame (m).

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.

        Returns
        -------
        ndarray, shape (3,)
            x, y, z of the payload's centre of mass (m).
        """
        return self._call("payload_position", q=q)[0]

    def energy(self, q: np.ndarray, qdot: np.ndarray, payload: float = 0.0) -> tuple[float, float]:
        """(kinetic, potential) energy (J), potential zero at the shoulder height.

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.
        qdot : array_like, shape (n,)
            Joint velocities (rad/s).
        payload : float, optional
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``; default 0.

        Returns
        -------
        kinetic : float
            Kinetic energy (J), the motors' reflected inertia included.
        potential : float
            Gravitational potential energy (J), zero at the base frame's origin (the shoulder height).
        """
        kinetic, potential = self._call("energy", q=q, qdot=qdot, payload=payload)
        return float(kinetic[0]), float(potential[0])

    def energy_drift(self, q: np.ndarray, qdot: np.ndarray, payload: float, seconds: float = 1.0,
                     dt: float = 1 / 142) -> tuple[float, float]:
        """(largest |E(t) - E(0)|, E(0)) in J over an unforced, frictionless ``plant_step`` run.

        Parameters
        ----------
        q : array_like, shape (n,)
            Initial joint angles (rad).
        qdot : array_like, shape (n,)
            Initial joint velocities (rad/s).
        payload : float
            Payload mass (kg), from 0 to the arm's ``payload_max_kg``.
        seconds : float, optional
            Length of the run (s), default 1.
        dt : float, optional
            Step of :meth:`plant_step` (s), default 1/142 (the paper's sample period).

        Returns
        -------
        drift : float
            The largest deviation of the total energy from its initial value (J).
        e0 : float
            The initial total energy (J).

        Raises
        ------
        ValidationError
            Before any step: ``seconds`` not in (0, :data:`MAX_DRIFT_S`] s, ``dt`` not in (0, ``MAX_STEP_S``] s,
            more than :data:`MAX_DRIFT_STEPS` steps, or a bad ``q``, ``qdot`` or ``payload``.
        """
        seconds = number("seconds", seconds, 0.0, MAX_DRIFT_S, open_low=True, unit="s")
        dt = number("dt", dt, 0.0, MAX_STEP_S, open_low=True, unit="s")
        if seconds / dt > MAX_DRIFT_STEPS:
            raise ValidationError("dt", f"{seconds:g} s in steps of {dt:g} s is more than {MAX_DRIFT_STEPS} steps; "
                                  "take a larger dt or fewer seconds")
        e0 = sum(self.energy(q, qdot, payload))
        drift = 0.0
        tau = np.zeros(self.n)
        for _ in range(max(round(seconds / dt), 1)):
            q, qdot = self.plant_step(q, qdot, tau, payload, dt, friction=False)
            drift = max(drift, abs(sum(self.energy(q, qdot, payload)) - e0))
        return drift, e0

    def paper_to_dh(self, q: np.ndarray) -> np.ndarray:
        """The paper's joint angles to standard-DH angles (rad): s * q + offset.

        Parameters
        ----------
        q : array_like, shape (n,)
            Joint angles (rad), the paper's convention.

        Returns
        -------
        ndarray, shape (n,)
            The same pose as standard-DH joint angles (rad).
        """
        return self.params.paper_sign * vector("q", q, self.n) + self.params.paper_offset

    def dh_to_paper(self, q: np.ndarray) -> np.ndarray:
        """Standard-DH joint angles to the paper's (rad): (q_dh - offset) / s.

        Parameters
        ----------
        q : array_like, shape (n,)
            Standard-DH joint angles (rad).

        Returns
        -------
        ndarray, shape (n,)
            The same pose in the paper's convention (rad).
        """
        return (vector("q", q, self.n) - self.params.paper_offset) / self.params.paper_sign


def load_model(name: str | Path = "puma560", backend: str = "auto", *, tip: str | None = None) -> Model:
    """Load an arm: a built-in name (``"puma560"``, ``"ur5"``, ``"panda"``), an arm file or a URDF.

    The compiled backend builds a shared library from the generated C once, into the kernel
    cache (``$MMBC_CACHE_DIR``, else ``~/.cache/mmbc_casadi``): the shipped C for a built-in arm,
    C generated into the same cache for another parameter file.  Later loads reuse it.

    Parameters
    ----------
    name : str or Path, optional
        A built-in model's name (default ``"puma560"``), the path of a DH parameter file or URDF
        sidecar (``.toml``), or of a ``.urdf`` (read with its sidecar ``<stem>.toml`` beside it,
        if any: see :mod:`mmbc_casadi.arm.urdf`).
    backend : {"auto", "compiled", "vm"}, optional
        ``"auto"`` (default): compiled C, falling back to CasADi's VM with one
        ``KernelBackendWarning`` when no compiler works; ``"compiled"``: C or an error;
        ``"vm"``: CasADi's VM (slower, no compiler needed, the same numbers).
    tip : str, optional
        A URDF arm's last link: the chain runs from the URDF's root to it (default: the sidecar's).

    Returns
    -------
    Model
        The arm's dynamics, ready to evaluate.

    Raises
    ------
    ValidationError
        A ``name`` that is not a string or path, an unknown model name, a bad parameter file or URDF
        (the message names the element), or an unknown ``backend``.
    KernelError
        No working compiler with ``backend="compiled"``; or generated kernels that are missing or stale.
    """
    one_of("backend", backend, BACKENDS)
    params = load_params(arm_source("name", name), tip=optional_text("tip", tip))
    return Model(params, load_kernels(params, backend))

