"""The model-based controller of eq. (18) and its constant PD gains.

tau = M(q; a_hat) qdd_des + C(q, qdot; a_hat) qdot + g(q; a_hat) + friction(qdot_des)
      + Kv (qdot_des - qdot) + Kp (q_des - q)

with q the measured (quantized) positions and qdot their backward difference over one
control period.  Kp = wn^2 J_min, Kv = 2 zeta wn J_min per joint, J_min the smallest
diagonal entry of M(q; 0) along the trajectory: critical damping (zeta = 1) in the
minimal-inertia configuration with no payload, as the paper's gains were designed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mmbc_casadi.errors import ValidationError
from mmbc_casadi.model import Model

STABILITY_MARGIN = 1.0 - 1e-6
"""Largest closed-loop pole radius accepted for the sampled PD loop: unstable from 1 on (less a rounding margin)."""


@dataclass(frozen=True)
class Gains:
    """The PD gains of eq. (18), per joint; read-only arrays, shared by every controller of a run.

    Attributes
    ----------
    kp : ndarray, shape (n,)
        Proportional gains (N m/rad).
    kv : ndarray, shape (n,)
        Derivative gains (N m s/rad).
    j_min : ndarray, shape (n,)
        The inertias they were designed for (kg m^2).
    """

    kp: np.ndarray
    kv: np.ndarray
    j_min: np.ndarray

    def __post_init__(self) -> None:
        for name in ("kp", "kv", "j_min"):  # an estimator's code cannot change another controller's gains
            value = np.array(getattr(self, name), dtype=float)
            value.flags.writeable = False
            object.__setattr__(self, name, value)


def sampled_pole_radius(natural_frequency: float, damping_ratio: float, dt: float, inertia_ratio: float = 1.0) -> float:
    """Largest closed-loop pole radius of one joint's sampled PD loop.

    The joint is a double integrator J qdd = u (eq. 18's model terms cancel the rest) with the
    torque held over each period; u_k = -Kp e_k - Kv (e_k - e_{k-1}) / dt uses the sampled error
    and its backward difference, as the controller does.  With Kp = wn^2 J_min and
    Kv = 2 zeta wn J_min, the loop depends on wn dt, zeta and J_min / J.

    Parameters
    ----------
    natural_frequency : float
        The design natural frequency wn (rad/s).
    damping_ratio : float
        The design damping ratio zeta.
    dt : float
        Control period (s).
    inertia_ratio : float
        J_min / J, the design inertia over the joint's actual inertia (1 at the design point).

    Returns
    -------
    float
        The spectral radius of the three-state closed-loop matrix; below 1 is stable.
    """
    kp = inertia_ratio * natural_frequency**2 * dt**2  # Kp dt^2 / J
    kv = inertia_ratio * 2 * damping_ratio * natural_frequency * dt  # Kv dt / J
    # state [e_k, dt * edot_k, e_{k-1}]
    a = np.array([[1 - (kp + kv) / 2, 1.0, kv / 2],
                  [-(kp + kv), 1.0, kv],
                  [1.0, 0.0, 0.0]])
    return float(np.max(np.abs(np.linalg.eigvals(a))))


def max_stable_frequency(damping_ratio: float, dt: float) -> float:
    """The largest natural frequency (rad/s) whose sampled loop at the design point is within the margin.

    Parameters
    ----------
    damping_ratio : float
        The design damping ratio.
    dt : float
        Control period (s).

    Returns
    -------
    float
        wn (rad/s), by bisection to 0.1 %.
    """
    lo, hi = 0.0, math.pi / dt
    while hi - lo > 1e-3 * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if sampled_pole_radius(mid, damping_ratio, dt) <= STABILITY_MARGIN else (lo, mid)
    return lo


def check_sampled_loop(natural_frequency: float, damping_ratio: float, dt: float,
                       inertia_ratios: np.ndarray | tuple[float, ...] = (1.0,),
                       field: str = "controller.natural_frequency_rad_s") -> None:
    """Refuse PD gains whose sampled closed loop is unstable.

    Parameters
    ----------
    natural_frequency : float
        wn (rad/s).
    damping_ratio : float
        zeta.
    dt : float
        Control period (s).
    inertia_ratios : array_like
        J_min / J at which to check (1: the design point).
    field : str
        The name the error starts with.

    Raises
    ------
    ValidationError
        A pole radius above :data:`STABILITY_MARGIN`, with the largest frequency allowed.
    """
    worst = max(sampled_pole_radius(natural_frequency, damping_ratio, dt, float(r)) for r in inertia_ratios)
    if worst > STABILITY_MARGIN:
        raise ValidationError(field, f"{natural_frequency:g} rad/s with damping {damping_ratio:g} at "
                              f"{1 / dt:g} Hz makes the sampled loop unstable (a closed-loop pole at radius "
                              f"{worst:.3g}, not below 1); at most "
                              f"{max_stable_frequency(damping_ratio, dt):.1f} rad/s at this rate and damping")


def design_gains(model: Model, q_path: np.ndarray, natural_frequency: float, damping_ratio: float,
                 dt: float | None = None) -> Gains:
    """PD gains for ``natural_frequency`` (rad/s) and ``damping_ratio`` at the minimal inertia on ``q_path``.

    Parameters
    ----------
    model : Model
        The arm.
    q_path : ndarray, shape (samples, n)
        The desired positions (rad).
    natural_frequency : float
        wn (rad/s).
    damping_ratio : float
        zeta.
    dt : float, optional
        Control period (s): when given, the sampled loop's poles are checked for every joint from
        its inertia with no payload to its inertia with the heaviest payload along the path.

    Returns
    -------
    Gains
        Kp = wn^2 J_min, Kv = 2 zeta wn J_min.

    Raises
    ------
    ValidationError
        With ``dt``: gains that make the sampled loop unstable (:func:`check_sampled_loop`).
    """
    (m,) = model.along("mass_matrix", q=np.asarray(q_path), payload=0.0)
    j_min = np.diagonal(m, axis1=1, axis2=2).min(axis=0)
    if dt is not None:
        (m_max,) = model.along("mass_matrix", q=np.asarray(q_path), payload=model.params.payload_max_kg)
        j_max = np.diagonal(m_max, axis1=1, axis2=2).max(axis=0)
        ratios = np.geomspace(float(np.min(j_min / j_max)), 1.0, 9)
        check_sampled_loop(natural_frequency, damping_ratio, dt, ratios)
    return Gains(kp=natural_frequency**2 * j_min, kv=2 * damping_ratio * natural_frequency * j_min, j_min=j_min)


def desired_terms(model: Model, q_des: np.ndarray, qd_des: np.ndarray, qdd_des: np.ndarray,
                  friction: bool) -> tuple[np.ndarray, np.ndarray]:
    """What a control sample needs of the desired motion alone, for every sample, before the run.

    The ``desired_terms`` kernel along the desired motion: the payload regressor Y_p(q_des, qd_des,
    qdd_des) and the payload-free torque ID(q_des, qd_des, qdd_des; 0) (with friction when ``friction``).
    The inverse dynamics is affine in the payload, so the torque the desired motion needs with an
    estimate a_hat is ``tau_des0 + a_hat * yp_des``: the filters' torque model needs no inverse
    dynamics per sample.

    Parameters
    ----------
    model : Model
        The arm and its kernels.
    q_des, qd_des, qdd_des : ndarray, shape (samples, n)
        Desired position (rad), velocity (rad/s) and acceleration (rad/s^2) at every sample.
    friction : bool
        Whether the model has friction.

    Returns
    -------
    (ndarray, ndarray), each shape (samples, n)
        ``yp_des`` (N m/kg) and ``tau_des0`` (N m) at every sample.
    """
    yp_des, tau_des0 = model.along("desired_terms", q_des=q_des, qd_des=qd_des, qdd_des=qdd_des, friction=friction)
    return yp_des, tau_des0


class ControlLaw:
    """Eq. (18) through the compiled ``control_law`` kernel, with preallocated buffers."""

    def __init__(self, model: Model, gains: Gains, friction: bool, with_offset: bool = False) -> None:
        self._k = model.kernels.fresh("control_law_offset" if with_offset else "control_law")
        self._offset = self._k.inp.get("payload_offset")
        inp = self._k.inp
        inp["kp"][:] = gains.kp
        inp["kv"][:] = gains.kv
        inp["friction_scale"][:] = 1.0 if friction else 0.0
        self._q, self._qd = inp["q"], inp["qd"]
        self._qdes, self._qddes, self._qdddes = inp["q_des"], inp["qd_des"], inp["qdd_des"]
        self._a = inp["payload"]
        self._tau = self._k.out["tau"]

    def __call__(self, q: np.ndarray, qd: np.ndarray, q_des: np.ndarray, qd_des: np.ndarray,
                 qdd_des: np.ndarray, payload_estimate: float, offset_estimate: float = 0.0) -> np.ndarray:
        """Commanded torque (N m); the returned array is the kernel's buffer (copy to keep it).

        ``offset_estimate`` (m) is used only by a law built ``with_offset``."""
        self._q[:] = q
        self._qd[:] = qd
        self._qdes[:] = q_des
        self._qddes[:] = qd_des
        self._qdddes[:] = qdd_des
        self._a[0] = payload_estimate
        if self._offset is not None:
            self._offset[0] = offset_estimate
        self._k()
        return self._tau
