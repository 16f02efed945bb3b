"""The payload estimator on a recorded run: check it on a real arm's logs before closing the loop with it.

A log is a CSV file with a header row and one row per control sample, at a constant rate from
t = 0 (degrees in files, as in scenarios)::

    t_s, q_meas1_deg .. q_measn_deg, tau1_nm .. taun_nm,
    q_des1_deg .. q_desn_deg, qd_des1_deg_s .. qd_desn_deg_s, qdd_des1_deg_s2 .. qdd_desn_deg_s2

``q_meas`` is the encoders' reading at the sample, ``tau`` the torque applied from that sample to
the next (after saturation), and the desired motion the one the controller tracked (the filters'
model of the closed loop needs it).  :func:`write_log` writes one from a simulated run
(:meth:`mmbc_casadi.Result.write_log`); :func:`estimate_log` runs a :class:`~.controller.Controller`'s
estimator over one (:meth:`Controller.observe`), with the gains designed as the controller's are.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mmbc_casadi.errors import ValidationError
from mmbc_casadi.files import check_output_file, read_csv_numbers, write_atomic
from mmbc_casadi.loop.controller import Controller
from mmbc_casadi.model import Model
from mmbc_casadi.sim.controller import Gains
from mmbc_casadi.sim.trajectory import Trajectory

RATE_TOLERANCE = 1e-6
"""Relative spread of the sample periods a log may have (s / s): the estimator assumes a constant rate."""


def log_columns(n: int) -> list[str]:
    """The header of a log of an ``n``-joint arm."""
    names = ["t_s"]
    for prefix, unit in (("q_meas", "deg"), ("tau", "nm"), ("q_des", "deg"), ("qd_des", "deg_s"),
                         ("qdd_des", "deg_s2")):
        names += [f"{prefix}{j}_{unit}" for j in range(1, n + 1)]
    return names


@dataclass(frozen=True, eq=False)
class Log:
    """A recorded run, in SI units (rad, rad/s, rad/s^2, N m), one row per sample.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Sample times (s).
    q_meas, tau, q_des, qd_des, qdd_des : ndarray, shape (m, n)
        Measured positions, applied torques, desired positions, velocities and accelerations.
    """

    t: np.ndarray
    q_meas: np.ndarray
    tau: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    qdd_des: np.ndarray

    def csv(self) -> str:
        """The log as CSV text.

        Returns
        -------
        str
            The header of :func:`log_columns` and one row per sample (degrees, N m), every value to full precision.
        """
        n = self.q_meas.shape[1]
        table = np.column_stack([self.t, np.degrees(self.q_meas), self.tau, np.degrees(self.q_des),
                                 np.degrees(self.qd_des), np.degrees(self.qdd_des)])
        return _csv_text(log_columns(n), table)

    def write(self, path: str | Path) -> Path:
        """Write :meth:`csv` to ``path`` atomically (a reader sees the old file or the new one).

        Parameters
        ----------
        path : str or Path
            The file.

        Returns
        -------
        Path
            ``path``.

        Raises
        ------
        ValidationError
            ``path`` is a folder, a device, a FIFO or a symlink, or cannot be written.
        """
        target = check_output_file(path, "path")
        write_atomic(target, self.csv().encode())
        return target

    @classmethod
    def read(cls, path: str | Path, n: int) -> Log:
        """Read a log of an ``n``-joint arm.

        Parameters
        ----------
        path : str or Path
            The CSV file (at most 1 MiB).
        n : int
            The arm's joints.

        Returns
        -------
        Log
            In SI units.

        Raises
        ------
        ValidationError
            An unreadable file, a header that is not :func:`log_columns`, a bad value (naming row and column),
            fewer than two rows, or times not from 0 at a constant rate.
        """
        p = Path(path)
        header, rows = read_csv_numbers(p)
        expected = log_columns(n)
        if header != expected:
            raise ValidationError(str(p), f"expected the header {', '.join(expected[:3])}, ... ({len(expected)} "
                                  f"columns for {n} joints), got {', '.join(header[:4])}, ...")
        if len(rows) < 2:
            raise ValidationError(str(p), f"expected at least two samples, got {len(rows)}")
        values = np.array(rows)
        t = values[:, 0]
        steps = np.diff(t)
        if t[0] != 0.0 or steps.min() <= 0 or steps.max() - steps.min() > RATE_TOLERANCE * steps.mean():
            raise ValidationError(f"{p}: column t_s", "expected times from 0 s at a constant rate")
        cols = [values[:, 1 + i * n:1 + (i + 1) * n] for i in range(5)]
        return cls(t, np.radians(cols[0]), cols[1], np.radians(cols[2]), np.radians(cols[3]), np.radians(cols[4]))


@dataclass(frozen=True, eq=False)
class Estimates:
    """An estimator's output over a log.

    Attributes
    ----------
    t : ndarray, shape (m,)
        Sample times (s).
    payload_estimate : ndarray, shape (m,)
        The estimate at each sample (kg).
    probabilities : ndarray, shape (m, K), or None
        The hypothesis probabilities (a multiple-model estimator).
    bank_kg : tuple of float, or None
        The payload hypotheses the probabilities are of (kg), where the estimator's bank is the mass bank.
    """

    t: np.ndarray
    payload_estimate: np.ndarray
    probabilities: np.ndarray | None
    bank_kg: tuple[float, ...] | None = None

    def csv(self) -> str:
        """The estimates as CSV text.

        Returns
        -------
        str
            ``t_s, payload_estimate_kg, p1, ...``, one row per sample, full precision.
        """
        k = 0 if self.probabilities is None else self.probabilities.shape[1]
        table = np.column_stack([self.t, self.payload_estimate, *([] if k == 0 else [self.probabilities])])
        return _csv_text(["t_s", "payload_estimate_kg", *[f"p{j}" for j in range(1, k + 1)]], table)


def _csv_text(header: list[str], table: np.ndarray) -> str:
    """``header`` and the rows of ``table`` as CSV text, every value to full precision (what
    :func:`~mmbc_casadi.files.read_csv_numbers` reads back exactly)."""
    out = io.StringIO()
    out.write(",".join(header) + "\n")
    for row in table:
        out.write(",".join(repr(float(v)) for v in row) + "\n")
    return out.getvalue()


def estimate_log(model: Model, log: Log, *, estimator: str = "mmbc", settings: dict[str, Any] | None = None,
                 options: Any = None, gains: Gains | None = None, friction: bool = True) -> Estimates:
    """Run an estimator over a recorded run, as it would have run in the loop.

    Parameters
    ----------
    model : Model
        The arm.
    log : Log
        The recorded run (:meth:`Log.read`).
    estimator, settings, options, gains, friction
        As for :class:`~.controller.Controller`; the rate is the log's.

    Returns
    -------
    Estimates
        The estimate and probabilities at every sample.
    """
    rate = (len(log.t) - 1) / float(log.t[-1])
    motion = Trajectory.from_arrays(log.t, log.q_des, log.qd_des, log.qdd_des)
    ctrl = Controller(model, motion, estimator=estimator, rate_hz=rate, settings=settings, options=options,
                      gains=gains, friction=friction)
    estimate = np.zeros(len(log.t))
    probabilities = None if ctrl.probabilities is None else np.zeros((len(log.t), len(ctrl.probabilities)))
    for k in range(len(log.t)):
        estimate[k] = ctrl.observe(log.q_meas[k], log.tau[k])
        if probabilities is not None:
            probabilities[k] = ctrl.probabilities
    bank = ctrl.settings.estimator.bank_kg
    return Estimates(log.t.copy(), estimate, probabilities,
                     bank if probabilities is not None and len(bank) == probabilities.shape[1] else None)
