"""The simulated arm: eq. (1) integrated by RK4 with the torque held over each period.

Torque is saturated at the joint limits, then white Gaussian torque noise of strength Q
(N^2 m^2 s) is added as a piecewise-constant sample of variance Q / dt.  Positions are
measured through encoders: rounded to whole counts (the paper's uniform +-1/2-count noise).
"""

from __future__ import annotations

import numpy as np

from mmbc_casadi.kernels.declaration import PLANT_SUBSTEPS
from mmbc_casadi.model import Model


def draw_torque_noise(rng: np.random.Generator, steps: int, n: int, strength: float, dt: float) -> np.ndarray | None:
    """The whole run's torque noise (N m), one row per period: white noise of strength Q held
    over each period, i.e. variance Q / dt; drawn at once, the same numbers as one draw per
    period.  None when Q = 0."""
    if strength <= 0:
        return None
    return np.sqrt(strength / dt) * rng.standard_normal((steps, n))


class Plant:
    def __init__(self, model: Model, q0: np.ndarray, dt: float, substeps: int, friction: bool,
                 torque_noise: float, quantization: bool, rng: np.random.Generator, steps: int,
                 payload_offset: float = 0.0) -> None:
        n = model.n
        self.n = n
        self.limit = model.params.array("torque_limit_nm")
        self.quantum = model.params.quantum
        self.quantization = quantization
        self.noise = draw_torque_noise(rng, steps, n, torque_noise, dt)
        self._k_step = 0
        name = "plant_step" if substeps == PLANT_SUBSTEPS else "rk4_substep"
        if payload_offset:
            name += "_offset"
        self._k = model.kernels.fresh(name)
        if payload_offset:
            self._k.inp["payload_offset"][0] = payload_offset
        self._repeat = 1 if substeps == PLANT_SUBSTEPS else substeps  # sub-steps called from here
        inp = self._k.inp
        fused = name.startswith("plant_step")
        inp["dt" if fused else "h"][:] = dt if fused else dt / substeps
        inp["friction_scale"][:] = 1.0 if friction else 0.0
        self._x, self._tau, self._a = inp["x"], inp["tau"], inp["payload"]
        self._x_next = self._k.out["x_next"]
        self.x = np.concatenate([q0, np.zeros(n)])
        self.applied = np.zeros(n)

    @property
    def q(self) -> np.ndarray:
        return self.x[: self.n]

    @property
    def qd(self) -> np.ndarray:
        return self.x[self.n:]

    def measure(self, out: np.ndarray | None = None) -> np.ndarray:
        """Encoder reading of the joint positions (rad), into ``out`` if given."""
        out = np.empty(self.n) if out is None else out
        if not self.quantization:
            out[:] = self.q
            return out
        np.divide(self.q, self.quantum, out=out)
        np.round(out, out=out)
        out *= self.quantum
        return out

    def step(self, tau_command: np.ndarray, payload: float) -> None:
        """Apply ``tau_command`` (saturated, plus this period's noise) for one control period."""
        np.clip(tau_command, -self.limit, self.limit, out=self.applied)
        self._tau[:] = self.applied
        if self.noise is not None:
            self._tau += self.noise[self._k_step]
        self._k_step += 1
        self._a[0] = payload
        self._x[:] = self.x
        for _ in range(self._repeat):
            self._k()
            self._x[:] = self._x_next
        self.x[:] = self._x_next
