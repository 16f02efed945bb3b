"""Rest-to-rest joint-space trajectories in the paper's angles.

``profile``: ``"quintic"`` (zero velocity and acceleration at both ends; the default)
or ``"cubic"`` (zero velocity at both ends).  Before t = 0 and after the duration the
trajectory holds its end points.  Angles in rad, time in s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PROFILES = ("quintic", "cubic")


def _shape(profile: str, s: float) -> tuple[float, float, float]:
    """Normalised position, and its first and second derivatives in s, for s in [0, 1]."""
    if profile == "quintic":
        return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4, 60 * s - 180 * s**2 + 120 * s**3
    return 3 * s**2 - 2 * s**3, 6 * s - 6 * s**2, 6 - 12 * s


@dataclass(frozen=True)
class Trajectory:
    start: np.ndarray  # rad
    end: np.ndarray  # rad
    duration: float  # s
    profile: str = "quintic"

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired (q, qdot, qddot) at time ``t`` (s)."""
        delta = self.end - self.start
        if t <= 0.0:
            return self.start.copy(), np.zeros_like(delta), np.zeros_like(delta)
        if t >= self.duration:
            return self.end.copy(), np.zeros_like(delta), np.zeros_like(delta)
        p, v, a = _shape(self.profile, t / self.duration)
        return self.start + p * delta, v / self.duration * delta, a / self.duration**2 * delta

    def table(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qdot, qddot) at each of ``times``, each of shape (len(times), n); the same as ``sample``."""
        t = np.asarray(times, dtype=float)
        s = np.clip(t / self.duration, 0.0, 1.0)
        p, v, a = _shape(self.profile, s)  # type: ignore[arg-type]
        inside = ((t > 0.0) & (t < self.duration))[:, None]
        delta = (self.end - self.start)[None, :]
        q = self.start + np.where(inside, p[:, None], (t >= self.duration)[:, None] * 1.0) * delta
        return q, inside * v[:, None] / self.duration * delta, inside * a[:, None] / self.duration**2 * delta
