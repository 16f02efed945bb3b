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
        """(q, qdot, qddot) at each of ``times``, each of shape (len(times), n)."""
        rows = [self.sample(float(t)) for t in times]
        return tuple(np.array([r[i] for r in rows]) for i in range(3))  # type: ignore[return-value]
