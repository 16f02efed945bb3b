"""The numpy-facing model: ``load_model("puma560")``.

Angles in radians in the paper's convention (ready pose = (0, -pi/2, pi/2)), SI units,
``payload`` in kg, arrays of shape (n,) or (n, n).  Every method validates its arguments
(shape, finiteness, payload range) and names the argument that is wrong.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mmbc_casadi.arm.params import ArmParams, load_params
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.runtime.loader import KernelSet, load_kernels
from mmbc_casadi.validate import number, vector

# Public argument names of kernel ports.
_API_NAME = {"qd": "qdot", "qdd": "qddot", "friction_scale": "friction"}


class Model:
    """Dynamics of one arm evaluated by its kernels (compiled C, or the VM fallback)."""

    def __init__(self, params: ArmParams, kernels: KernelSet) -> None:
        self.params = params
        self.kernels = kernels
        self.n = params.dof

    @property
    def backend(self) -> str:
        return self.kernels.backend

    def _call(self, kernel: str, **args: object) -> list[np.ndarray]:
        k = self.kernels[kernel]
        for port, buf in k.inp.items():
            name = _API_NAME.get(port, port)
            value = args[name]
            if port == "payload":
                buf[:] = number("payload", value, 0.0, self.params.payload_max_kg, unit="kg")
            elif port == "friction_scale":
                buf[:] = 1.0 if value else 0.0
            elif buf.size == 1:
                buf[:] = number(name, value, 0.0 if port in ("dt", "h") else -np.inf)
            elif buf.ndim == 1:
                buf[:] = vector(name, value, buf.shape[0])
            else:
                arr = np.asarray(value, dtype=float)
                if arr.shape != buf.shape or not np.all(np.isfinite(arr)):
                    raise ValidationError(name, f"expected a finite array of shape {buf.shape}")
                buf[:] = arr
        k()
        return [np.array(v) for v in k.out.values()]

    def along(self, kernel: str, **args: object) -> list[np.ndarray]:
        """Evaluate ``kernel`` at N points: each argument a constant or an array with N rows.

        Arguments are checked once, as whole arrays; returns one (N, ...) array per output.
        Names as in the methods below (``q``, ``qdot``, ``payload``, ``friction``, ...).
        """
        k = self.kernels.fresh(kernel)
        rows: dict[str, np.ndarray] = {}
        count = None
        for port, buf in k.inp.items():
            name = _API_NAME.get(port, port)
            raw = args[name]
            value = np.array(float(bool(raw))) if port == "friction_scale" else np.asarray(raw, dtype=float)
            if not np.all(np.isfinite(value)):
                raise ValidationError(name, "must be finite")
            if port == "payload" and not (np.all(value >= 0) and np.all(value <= self.params.payload_max_kg)):
                raise ValidationError("payload", f"must be in [0, {self.params.payload_max_kg:g}] kg")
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
        return [np.swapaxes(v, 1, 2) if v.ndim == 3 else v for v in outs.values()]

    def mass_matrix(self, q: np.ndarray, payload: float = 0.0) -> np.ndarray:
        """M(q; a) = D + N^2 M (kg m^2), symmetric positive definite."""
        return self._call("mass_matrix", q=q, payload=payload)[0]

    def coriolis(self, q: np.ndarray, qdot: np.ndarray, payload: float = 0.0) -> np.ndarray:
        """Coriolis/centripetal torque vector C(q, qdot) qdot (N m)."""
        return self._call("coriolis", q=q, qdot=qdot, payload=payload)[0]

    def coriolis_matrix(self, q: np.ndarray, qdot: np.ndarray, payload: float = 0.0) -> np.ndarray:
        """C(q, qdot) from the Christoffel symbols of M (Mdot - 2C is skew-symmetric)."""
        return self._call("coriolis_matrix", q=q, qdot=qdot, payload=payload)[0]

    def gravity(self, q: np.ndarray, payload: float = 0.0) -> np.ndarray:
        """Torque that holds the arm still against gravity, g(q; a) (N m)."""
        return self._call("gravity", q=q, payload=payload)[0]

    def friction(self, qdot: np.ndarray, friction: bool = True) -> np.ndarray:
        """Viscous + Coulomb friction torque (N m); zero where ``friction`` is False."""
        return self._call("friction", qdot=qdot, friction=friction)[0]

    def inverse_dynamics(self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray, payload: float = 0.0,
                         friction: bool = True) -> np.ndarray:
        """tau = M qddot + C qdot + g + friction (N m), eq. (1)."""
        return self._call("inverse_dynamics", q=q, qdot=qdot, qddot=qddot, payload=payload, friction=friction)[0]

    def forward_dynamics(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload: float = 0.0,
                         friction: bool = True) -> np.ndarray:
        """qddot = M^-1 (tau - C qdot - g - friction) (rad/s^2), eq. (2)."""
        return self._call("forward_dynamics", q=q, qdot=qdot, tau=tau, payload=payload, friction=friction)[0]

    def payload_regressor(self, q: np.ndarray, qdot: np.ndarray, qddot: np.ndarray) -> np.ndarray:
        """Y_p = d tau / d payload (N m per kg)."""
        return self._call("payload_regressor", q=q, qdot=qdot, qddot=qddot)[0]

    def payload_split(self, q: np.ndarray, qdot: np.ndarray, friction: bool = True) -> dict[str, np.ndarray]:
        """The affine split ``M = M0 + a Mp``, ``n = n0 + a np`` (n = C qdot + g + friction)."""
        m0, mp, n0, np_ = self._call("payload_split", q=q, qdot=qdot, friction=friction)
        return {"M0": m0, "Mp": mp, "n0": n0, "np": np_}

    def perturbation_jacobian(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload: float = 0.0,
                              friction: bool = True) -> np.ndarray:
        """F' = d[qdot; f] / d[q; qdot] at fixed tau, (2n, 2n)."""
        return self._call("perturbation_jacobian", q=q, qdot=qdot, tau=tau, payload=payload, friction=friction)[0]

    def noise_input(self, q: np.ndarray, payload: float = 0.0) -> np.ndarray:
        """G = [0; M^-1] of eq. (20), (2n, n)."""
        return self._call("noise_input", q=q, payload=payload)[0]

    def closed_loop_matrix(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload: float,
                           kp: np.ndarray, kv: np.ndarray, friction: bool = True) -> np.ndarray:
        """F = F' - G [diag(kp) diag(kv)] of eq. (19)."""
        return self._call("closed_loop_matrix", q=q, qdot=qdot, tau=tau, payload=payload, kp=kp, kv=kv,
                          friction=friction)[0]

    def transition(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload: float, kp: np.ndarray,
                   kv: np.ndarray, qw: np.ndarray, dt: float, friction: bool = True) -> tuple[np.ndarray, ...]:
        """(Phi, Qd, Gamma): eq. (22), eq. (23) with Q = diag(qw), and (I dt + F dt^2/2) G."""
        return tuple(self._call("transition", q=q, qdot=qdot, tau=tau, payload=payload, kp=kp, kv=kv, qw=qw,
                                dt=dt, friction=friction))

    def plant_step(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload: float, dt: float,
                   friction: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Integrate eq. (1) over ``dt`` with ``tau`` held (RK4, PLANT_SUBSTEPS sub-steps)."""
        x = np.concatenate([vector("q", q, self.n), vector("qdot", qdot, self.n)])
        (out,) = self._call("plant_step", x=x, tau=tau, payload=payload, dt=dt, friction=friction)
        return out[: self.n], out[self.n:]

    def payload_position(self, q: np.ndarray) -> np.ndarray:
        """Position of the payload (the wrist centre) in the base frame (m)."""
        return self._call("payload_position", q=q)[0]

    def energy(self, q: np.ndarray, qdot: np.ndarray, payload: float = 0.0) -> tuple[float, float]:
        """(kinetic, potential) energy (J), potential zero at the shoulder height."""
        kinetic, potential = self._call("energy", q=q, qdot=qdot, payload=payload)
        return float(kinetic[0]), float(potential[0])

    def energy_drift(self, q: np.ndarray, qdot: np.ndarray, payload: float, seconds: float = 1.0,
                     dt: float = 1 / 142) -> tuple[float, float]:
        """(largest |E(t) - E(0)|, E(0)) in J over an unforced, frictionless ``plant_step`` run."""
        e0 = sum(self.energy(q, qdot, payload))
        drift = 0.0
        tau = np.zeros(self.n)
        for _ in range(round(seconds / dt)):
            q, qdot = self.plant_step(q, qdot, tau, payload, dt, friction=False)
            drift = max(drift, abs(sum(self.energy(q, qdot, payload)) - e0))
        return drift, e0

    def paper_to_dh(self, q: np.ndarray) -> np.ndarray:
        """The paper's joint angles to standard-DH angles (rad): s * q + offset."""
        return self.params.paper_sign * vector("q", q, self.n) + self.params.paper_offset

    def dh_to_paper(self, q: np.ndarray) -> np.ndarray:
        """Standard-DH joint angles to the paper's (rad): (q_dh - offset) / s."""
        return (vector("q", q, self.n) - self.params.paper_offset) / self.params.paper_sign


def load_model(name: str | Path = "puma560", backend: str = "auto") -> Model:
    """Load an arm: a built-in name (``"puma560"``) or a parameter-file path.

    ``backend``: ``"auto"`` (compiled C, VM fallback with one warning), ``"compiled"``, ``"vm"``.
    """
    params = load_params(name)
    return Model(params, load_kernels(params, backend))
