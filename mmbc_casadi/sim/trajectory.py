"""Desired joint motions: rest-to-rest moves, sampled arrays, CSV files and via points.

Every trajectory gives the desired position (rad), velocity (rad/s) and acceleration (rad/s^2)
at any time from 0 (:meth:`Trajectory.table`), in the model's joint coordinates.  Time starts at
0 s.  A trajectory that ends at rest holds its last pose after its end; one that ends moving
refuses a time past its end.

- :meth:`Trajectory.rest_to_rest`: ``"quintic"`` (zero velocity and acceleration at both ends; the
  default) or ``"cubic"`` (zero velocity at both ends) between two poses;
- :meth:`Trajectory.from_arrays`: samples from a planner, derivatives optional (a natural cubic
  spline supplies them);
- :meth:`Trajectory.from_csv`: the same from a CSV file (``t_s, q1_deg, ...``);
- :meth:`Trajectory.via_points`: a smooth motion through poses at given times, at rest at both ends.

Between samples, :meth:`from_arrays` and :meth:`via_points` interpolate with quintic Hermite
polynomials matching position, velocity and acceleration at every sample: the motion is twice
continuously differentiable, and a sampled quintic or cubic is reproduced exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mmbc_casadi.errors import ValidationError
from mmbc_casadi.files import read_csv_numbers

PROFILES = ("quintic", "cubic")

AT_REST = 1e-9
"""rad/s and rad/s^2: a trajectory whose last velocity and acceleration are within this ends at rest (and holds)."""

MAX_SAMPLES = 1_000_000
"""The most samples :meth:`Trajectory.from_arrays` accepts."""


def _shape(profile: str, s: np.ndarray | float) -> tuple:
    """Normalised position, and its first and second derivatives in s, for s in [0, 1]."""
    if profile == "quintic":
        return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4, 60 * s - 180 * s**2 + 120 * s**3
    return 3 * s**2 - 2 * s**3, 6 * s - 6 * s**2, 6 - 12 * s


class Trajectory:
    """A desired joint motion from t = 0; build one with the class methods.

    Attributes
    ----------
    n : int
        Joints.
    duration : float
        The time of its last pose (s).
    ends_at_rest : bool
        It holds its last pose after ``duration``.
    """

    n: int
    duration: float
    ends_at_rest: bool

    def table(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired (q, qd, qdd) at each of ``times`` (s).

        Parameters
        ----------
        times : ndarray, shape (m,)
            Times from 0 (s).

        Returns
        -------
        q, qd, qdd : ndarray, each shape (m, n)
            Position (rad), velocity (rad/s), acceleration (rad/s^2).

        Raises
        ------
        ValidationError
            A time past the end of a trajectory that does not end at rest, naming it.
        """
        raise NotImplementedError

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired (q, qd, qdd) at one time.

        Parameters
        ----------
        t : float
            The time (s).

        Returns
        -------
        q, qd, qdd : ndarray, each shape (n,)
            Position (rad), velocity (rad/s), acceleration (rad/s^2).
        """
        q, qd, qdd = self.table(np.array([float(t)]))
        return q[0], qd[0], qdd[0]

    def _check_within(self, times: np.ndarray) -> None:
        if not self.ends_at_rest and len(times) and float(np.max(times)) > self.duration * (1 + 1e-12):
            k = int(np.argmax(times > self.duration * (1 + 1e-12)))
            raise ValidationError("trajectory", f"ends moving at t = {self.duration:g} s, before the sample at "
                                  f"t = {times[k]:g} s (sample {k}); extend it or end it at rest")

    @staticmethod
    def rest_to_rest(start: np.ndarray, end: np.ndarray, duration: float, profile: str = "quintic") -> RestToRest:
        """A move between two poses, at rest at both ends.

        Parameters
        ----------
        start, end : ndarray, shape (n,)
            The poses (rad).
        duration : float
            Move time (s); the end pose holds afterwards.
        profile : {"quintic", "cubic"}
            Zero velocity and acceleration at both ends, or zero velocity only.

        Returns
        -------
        RestToRest
        """
        return RestToRest(np.asarray(start, dtype=float), np.asarray(end, dtype=float), float(duration), profile)

    @staticmethod
    def from_arrays(t: np.ndarray, q: np.ndarray, qd: np.ndarray | None = None,
                    qdd: np.ndarray | None = None) -> Sampled:
        """A sampled motion, e.g. a planner's output.

        Parameters
        ----------
        t : ndarray, shape (m,)
            Sample times (s): from 0, strictly increasing, at least two.
        q : ndarray, shape (m, n)
            Positions (rad).
        qd, qdd : ndarray, shape (m, n), optional
            Velocities (rad/s) and accelerations (rad/s^2).  Missing ones are the derivatives of a
            natural cubic spline through ``q`` (or, for ``qdd`` alone, through ``qd``).

        Returns
        -------
        Sampled
            Interpolated between samples by quintic Hermite polynomials.

        Raises
        ------
        ValidationError
            Shapes that disagree, non-finite values, times not from 0 or not increasing, named.
        """
        times = _finite("trajectory.t", t, 1)
        if times.shape[0] < 2 or times.shape[0] > MAX_SAMPLES:
            raise ValidationError("trajectory.t", f"expected 2 to {MAX_SAMPLES} samples, got {times.shape[0]}")
        if times[0] != 0.0:
            raise ValidationError("trajectory.t", f"must start at 0 s, got {times[0]:g}")
        steps = np.diff(times)
        if not (steps > 0).all():
            k = int(np.argmax(steps <= 0)) + 1
            raise ValidationError("trajectory.t", f"must increase: sample {k} at {times[k]:g} s follows "
                                  f"{times[k - 1]:g} s")
        pos = _finite("trajectory.q", q, 2, times.shape[0])
        vel = _spline_derivatives(times, pos)[0] if qd is None else _finite("trajectory.qd", qd, 2, *pos.shape)
        acc = (_spline_derivatives(times, vel)[0] if qd is not None else _spline_derivatives(times, pos)[1]) \
            if qdd is None else _finite("trajectory.qdd", qdd, 2, *pos.shape)
        return Sampled(times, pos, vel, acc)

    @staticmethod
    def from_csv(path: str | Path) -> Sampled:
        """A sampled motion from a CSV file with a header row.

        Columns: ``t_s``, ``q1_deg`` .. ``qn_deg``, and optionally ``qd1_deg_s`` .. ``qdn_deg_s`` and
        ``qdd1_deg_s2`` .. ``qddn_deg_s2`` (degrees in files, as in scenarios).

        Parameters
        ----------
        path : str or Path
            The file (at most 1 MiB).

        Returns
        -------
        Sampled
            As :meth:`from_arrays` makes it, in radians.

        Raises
        ------
        ValidationError
            An unreadable file, a missing or unknown column, or a bad value, naming the row and column.
        """
        p = Path(path)
        header, rows = read_csv_numbers(p)
        n = sum(1 for h in header if h.startswith("q") and h.endswith("_deg") and h[1:-4].isdigit())
        groups = {"q": [f"q{j}_deg" for j in range(1, n + 1)], "qd": [f"qd{j}_deg_s" for j in range(1, n + 1)],
                  "qdd": [f"qdd{j}_deg_s2" for j in range(1, n + 1)]}
        known = {"t_s", *groups["q"], *groups["qd"], *groups["qdd"]}
        for h in header:
            if h not in known:
                raise ValidationError(f"{p}: column {h!r}", f"unknown; expected t_s, q1_deg..q{n}_deg, "
                                      f"optionally qd<j>_deg_s and qdd<j>_deg_s2")
        if "t_s" not in header or n == 0:
            raise ValidationError(str(p), "expected the columns t_s and q1_deg, ...")
        values = np.array(rows).reshape(len(rows), len(header))

        def columns(group: str) -> np.ndarray | None:
            names = groups[group]
            present = [h in header for h in names]
            if not any(present):
                return None
            if not all(present):
                raise ValidationError(str(p), f"has some but not all of {', '.join(names)}")
            return np.radians(values[:, [header.index(h) for h in names]])

        try:
            return Trajectory.from_arrays(values[:, header.index("t_s")], columns("q"), columns("qd"),  # type: ignore[arg-type]
                                          columns("qdd"))
        except ValidationError as exc:
            raise ValidationError(f"{p}: {exc.field}", str(exc).split(": ", 1)[1]) from None

    @staticmethod
    def via_points(times: np.ndarray, poses: np.ndarray) -> Sampled:
        """A smooth motion through ``poses`` (rad) at ``times`` (s), at rest at the first and the last.

        The velocities at the interior poses are those of the clamped cubic spline (zero velocity
        at both ends), the accelerations the spline's, zero at both ends; between poses the motion is
        the quintic Hermite polynomial of those: twice continuously differentiable.

        Parameters
        ----------
        times : ndarray, shape (m,)
            From 0, strictly increasing, at least two.
        poses : ndarray, shape (m, n)
            Joint positions (rad).

        Returns
        -------
        Sampled
            The motion, at rest at ``times[0]`` and ``times[-1]``.
        """
        base = Trajectory.from_arrays(times, poses, np.zeros_like(np.asarray(poses, dtype=float)),
                                      np.zeros_like(np.asarray(poses, dtype=float)))
        vel, acc = _spline_derivatives(base.t, base.q, clamped=True)
        acc[[0, -1]] = 0.0
        return Sampled(base.t, base.q, vel, acc)


@dataclass(frozen=True, eq=False)
class RestToRest(Trajectory):
    """A rest-to-rest move (:meth:`Trajectory.rest_to_rest`).

    Attributes
    ----------
    start, end : ndarray, shape (n,)
        The poses (rad).
    duration : float
        Move time (s).
    profile : str
        ``"quintic"`` or ``"cubic"``.
    """

    start: np.ndarray
    end: np.ndarray
    duration: float
    profile: str = "quintic"

    @property
    def n(self) -> int:  # type: ignore[override]
        return len(self.start)

    ends_at_rest = True

    def table(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(times, dtype=float)
        s = np.clip(t / self.duration, 0.0, 1.0)
        p, v, a = _shape(self.profile, s)
        inside = ((t > 0.0) & (t < self.duration))[:, None]
        delta = (self.end - self.start)[None, :]
        q = self.start + np.where(inside, p[:, None], (t >= self.duration)[:, None] * 1.0) * delta
        return q, inside * v[:, None] / self.duration * delta, inside * a[:, None] / self.duration**2 * delta


@dataclass(frozen=True, eq=False)
class Sampled(Trajectory):
    """A motion given at samples, quintic Hermite between them (:meth:`Trajectory.from_arrays`).

    Attributes
    ----------
    t : ndarray, shape (m,)
        Sample times (s).
    q, qd, qdd : ndarray, shape (m, n)
        Position (rad), velocity (rad/s), acceleration (rad/s^2) at each.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    @property
    def n(self) -> int:  # type: ignore[override]
        return self.q.shape[1]

    @property
    def duration(self) -> float:  # type: ignore[override]
        return float(self.t[-1])

    @property
    def ends_at_rest(self) -> bool:  # type: ignore[override]
        return bool(np.abs(self.qd[-1]).max() <= AT_REST and np.abs(self.qdd[-1]).max() <= AT_REST)

    def table(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(times, dtype=float)
        self._check_within(t)
        tc = np.clip(t, 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t, tc, side="right") - 1, 0, len(self.t) - 2)
        h = (self.t[i + 1] - self.t[i])[:, None]
        s = ((tc - self.t[i])[:, None]) / h
        p0, v0, a0 = self.q[i], self.qd[i] * h, self.qdd[i] * h * h
        p1, v1, a1 = self.q[i + 1], self.qd[i + 1] * h, self.qdd[i + 1] * h * h
        # quintic Hermite basis on s in [0, 1] and its derivatives
        s2, s3, s4, s5 = s * s, s**3, s**4, s**5
        b = [1 - 10 * s3 + 15 * s4 - 6 * s5, s - 6 * s3 + 8 * s4 - 3 * s5, 0.5 * (s2 - 3 * s3 + 3 * s4 - s5),
             0.5 * (s3 - 2 * s4 + s5), -4 * s3 + 7 * s4 - 3 * s5, 10 * s3 - 15 * s4 + 6 * s5]
        d = [-30 * s2 + 60 * s3 - 30 * s4, 1 - 18 * s2 + 32 * s3 - 15 * s4, 0.5 * (2 * s - 9 * s2 + 12 * s3 - 5 * s4),
             0.5 * (3 * s2 - 8 * s3 + 5 * s4), -12 * s2 + 28 * s3 - 15 * s4, 30 * s2 - 60 * s3 + 30 * s4]
        dd = [-60 * s + 180 * s2 - 120 * s3, -36 * s + 96 * s2 - 60 * s3, 0.5 * (2 - 18 * s + 36 * s2 - 20 * s3),
              0.5 * (6 * s - 24 * s2 + 20 * s3), -24 * s + 84 * s2 - 60 * s3, 60 * s - 180 * s2 + 120 * s3]
        coeffs = (p0, v0, a0, a1, v1, p1)
        q = sum(c * w for c, w in zip(coeffs, b))
        qd = sum(c * w for c, w in zip(coeffs, d)) / h
        qdd = sum(c * w for c, w in zip(coeffs, dd)) / (h * h)
        after = (t > self.duration)[:, None]  # held at rest after the end (checked above)
        return q, np.where(after, 0.0, qd), np.where(after, 0.0, qdd)  # type: ignore[return-value]


def _finite(name: str, value: object, ndim: int, *shape: int) -> np.ndarray:
    """``value`` as a float array of ``ndim`` dimensions (leading ``shape``), every entry finite."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValidationError(name, f"expected numbers, got {type(value).__name__}") from None
    if arr.ndim != ndim or (shape and arr.shape[:len(shape)] != shape):
        want = " x ".join(str(s) for s in shape) if shape else f"{ndim}-dimensional"
        raise ValidationError(name, f"expected shape {want}{' x n' if ndim > len(shape) else ''}, got {arr.shape}")
    if not np.isfinite(arr).all():
        k = int(np.argmax(~np.isfinite(arr).reshape(arr.shape[0], -1).all(axis=1)))
        raise ValidationError(name, f"sample {k} is not finite")
    return arr


def _spline_derivatives(t: np.ndarray, y: np.ndarray, clamped: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivatives at the knots of the cubic spline through (t, y), y of shape (m, n).

    Natural (zero second derivative at both ends), or ``clamped`` (zero first derivative at both ends).
    The spline's second derivatives M solve a tridiagonal system (Thomas algorithm, O(m)).
    """
    m = len(t)
    h = np.diff(t)[:, None]
    slope = np.diff(y, axis=0) / h
    lower, diag, upper = np.zeros((m, 1)), np.ones((m, 1)), np.zeros((m, 1))
    rhs = np.zeros_like(y)
    lower[1:-1], diag[1:-1], upper[1:-1] = h[:-1], 2 * (h[:-1] + h[1:]), h[1:]
    rhs[1:-1] = 6 * (slope[1:] - slope[:-1])
    if clamped:  # s'(t0) = 0 and s'(tm) = 0
        diag[0], upper[0], rhs[0] = 2 * h[0], h[0], 6 * slope[0]
        lower[-1], diag[-1], rhs[-1] = h[-1], 2 * h[-1], -6 * slope[-1]
    c, d = np.zeros_like(diag), np.zeros_like(rhs)
    c[0], d[0] = upper[0] / diag[0], rhs[0] / diag[0]
    for k in range(1, m):
        denom = diag[k] - lower[k] * c[k - 1]
        c[k] = upper[k] / denom
        d[k] = (rhs[k] - lower[k] * d[k - 1]) / denom
    acc = np.zeros_like(rhs)
    acc[-1] = d[-1]
    for k in range(m - 2, -1, -1):
        acc[k] = d[k] - c[k] * acc[k + 1]
    vel = np.empty_like(y)
    vel[:-1] = slope - h * (2 * acc[:-1] + acc[1:]) / 6
    vel[-1] = slope[-1] + h[-1] * (acc[-2] + 2 * acc[-1]) / 6
    return vel, acc


