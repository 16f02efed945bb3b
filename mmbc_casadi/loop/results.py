"""The results of a run: each controller's time series (:class:`Run`) and their metrics (:class:`Result`).

Errors are desired minus actual position, e = q_des - q (the plant's true position).
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mmbc_casadi.files import write_folder_atomic
from mmbc_casadi.sim.controller import Gains

LOCK_TOLERANCE_KG = 0.3
"""An estimate within this of the true payload counts as locked (the paper's figure-2 claim)."""


@dataclass
class Run:
    """Time series of one controller, one row per control sample.

    Attributes
    ----------
    controller : str
        The controller's name.
    t : ndarray, shape (samples,)
        Sample times (s).
    q, q_des : ndarray, shape (samples, n)
        True and desired joint positions (rad).
    tau : ndarray, shape (samples, n)
        Applied torque, after saturation, before noise (N m).
    payload_true, payload_estimate : ndarray, shape (samples,)
        The plant's payload and the a_hat eq. (18) used (kg).
    probabilities : ndarray, shape (samples, K), or None
        Hypothesis probabilities of a multiple-model estimator.
    saturated : int
        Samples with a saturated joint torque.
    offset_estimate : ndarray, shape (samples,), or None
        The centre-of-mass offset eq. (18) used (m), for controllers that use one.
    """

    controller: str
    t: np.ndarray  # s
    q: np.ndarray  # rad, true position
    q_des: np.ndarray  # rad
    tau: np.ndarray  # N m, applied (after saturation, before noise)
    payload_true: np.ndarray  # kg
    payload_estimate: np.ndarray  # kg, the a_hat used by the controller
    probabilities: np.ndarray | None = None  # (samples, K), MMBC only
    saturated: int = 0  # samples with a saturated joint torque
    offset_estimate: np.ndarray | None = None  # m, the centre-of-mass offset the controller used

    @property
    def error(self) -> np.ndarray:
        """e = q_des - q (rad)."""
        return self.q_des - self.q

    def metrics(self, events: list[dict]) -> dict[str, Any]:
        """This controller's numbers, as in ``metrics.json``.

        Parameters
        ----------
        events : list of dict
            The scenario's payload events (``time_s``, ``mass_kg``), for the recovery times.

        Returns
        -------
        dict
            ``joints`` (peak, RMS and final error per joint, deg), ``payload_estimate_kg`` (final,
            lock time in s), ``events`` (each with its ``recovery_time_s``), ``saturated_samples``.
        """
        e = np.degrees(self.error)
        joints = [{"peak_abs_error_deg": float(np.max(np.abs(e[:, i]))),
                   "rms_error_deg": float(np.sqrt(np.mean(e[:, i] ** 2))),
                   "final_error_deg": float(e[-1, i])} for i in range(e.shape[1])]
        miss = np.abs(self.payload_estimate - self.payload_true) > LOCK_TOLERANCE_KG
        ev_out = []
        for i, ev in enumerate(events):
            t0 = ev["time_s"]
            t1 = events[i + 1]["time_s"] if i + 1 < len(events) else math.inf
            window = (self.t >= t0) & (self.t < t1)
            settle = _settle_time(self.t[window], miss[window])
            ev_out.append({**ev, "recovery_time_s": None if settle is None else settle - t0})
        return {
            "joints": joints,
            "payload_estimate_kg": {"final": float(self.payload_estimate[-1]),
                                    "lock_time_s": _settle_time(self.t, miss)},
            "events": ev_out,
            "saturated_samples": int(self.saturated),
            **({"offset_estimate_m": {"final": float(self.offset_estimate[-1])}}
               if self.offset_estimate is not None else {}),
        }


def _settle_time(t: np.ndarray, miss: np.ndarray) -> float | None:
    """First time after which ``miss`` stays False to the end of ``t``; None if it never does."""
    if len(t) == 0 or miss[-1]:
        return None
    bad = np.flatnonzero(miss)
    return float(t[0]) if len(bad) == 0 else float(t[bad[-1] + 1])


@dataclass
class Result:
    """Every controller's run of one scenario.

    Attributes
    ----------
    scenario : Scenario
        The resolved scenario (:class:`mmbc_casadi.config.scenario.Scenario`).
    gains : Gains
        The PD gains every controller used.
    runs : dict of str to Run
        Each controller's time series, in the scenario's order.
    """

    scenario: Any
    gains: Gains
    runs: dict[str, Run] = field(default_factory=dict)

    def metrics(self) -> dict[str, Any]:
        """The run's numbers, as written to ``metrics.json``.

        Returns
        -------
        dict
            ``scenario``, ``gains`` and, per controller, each joint's peak, RMS and final error
            (deg), the payload estimate's final value and lock time (s), each event's recovery
            time (s) and the saturated samples.
        """
        scenario = self.scenario.to_dict()
        events = scenario["payload"]["events"]
        return {"scenario": scenario,
                "gains": {"kp_nm_rad": self.gains.kp.tolist(), "kv_nm_s_rad": self.gains.kv.tolist(),
                          "j_min_kg_m2": self.gains.j_min.tolist()},
                "controllers": {name: run.metrics(events) for name, run in self.runs.items()}}

    def timeseries_csv(self) -> str:
        """Every run's time series as CSV text.

        Returns
        -------
        str
            One row per controller and sample: time (s), positions and errors (deg), torques (N m),
            true and estimated payload (kg), the hypothesis probabilities where there are some.
        """
        n = next(iter(self.runs.values())).q.shape[1]
        k = max((r.probabilities.shape[1] for r in self.runs.values() if r.probabilities is not None), default=0)
        header = (["t_s", "controller"] + [f"q{i + 1}_deg" for i in range(n)] + [f"e{i + 1}_deg" for i in range(n)]
                  + [f"tau{i + 1}_nm" for i in range(n)] + ["payload_true_kg", "payload_estimate_kg"]
                  + [f"p{j + 1}" for j in range(k)])
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header)
        for name, run in self.runs.items():
            qd, ed = np.degrees(run.q), np.degrees(run.error)
            for i in range(len(run.t)):
                probs = [f"{p:.6g}" for p in run.probabilities[i]] if run.probabilities is not None else [""] * k
                w.writerow([f"{run.t[i]:.6f}", name, *(f"{v:.9g}" for v in qd[i]), *(f"{v:.9g}" for v in ed[i]),
                            *(f"{v:.9g}" for v in run.tau[i]), f"{run.payload_true[i]:.6g}",
                            f"{run.payload_estimate[i]:.9g}", *probs])
        return buf.getvalue()

    def write(self, out: Path, replace: bool = False) -> list[Path]:
        """Write ``metrics.json`` and ``timeseries.csv`` into the folder ``out``, as one set.

        Both files are written into a temporary folder beside ``out``, renamed to ``out`` at the
        end (:func:`mmbc_casadi.files.write_folder_atomic`): a reader sees the previous set or the
        new one, never a mix, and a writer killed half-way leaves no partial ``out``.

        Parameters
        ----------
        out : Path
            The run's folder (created; its parents too).
        replace : bool
            Replace an existing, non-empty ``out`` as a whole; else it must be missing or empty.

        Returns
        -------
        list of Path
            The files written.

        Raises
        ------
        FileExistsError
            ``out`` is not empty and ``replace`` is False.
        """
        files = {"metrics.json": (json.dumps(self.metrics(), indent=2) + "\n").encode(),
                 "timeseries.csv": self.timeseries_csv().encode()}
        return write_folder_atomic(Path(out), files, replace=replace)
