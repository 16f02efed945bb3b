"""The results of a run: each controller's time series (:class:`Run`) and their metrics (:class:`Result`).

Errors are desired minus actual position, e = q_des - q (the plant's true position).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mmbc_casadi.errors import ValidationError
from mmbc_casadi.files import check_output_file, check_replaceable_folder, write_folder_atomic
from mmbc_casadi.sim.controller import Gains

if TYPE_CHECKING:
    from mmbc_casadi.loop.replay import Log

RUN_FILES = ("metrics.json", "timeseries.csv", "plot.png", "log.csv", "estimate.csv", "estimate.png")
"""What a run's folder holds: :meth:`Result.write`'s files, the figure ``mmbc simulate --plot`` adds, the log
``--log`` adds, and what ``mmbc estimate`` writes."""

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
    q_measured : ndarray, shape (samples, n), or None
        The encoders' reading the controller got (rad).
    qd_des, qdd_des : ndarray, shape (samples, n), or None
        Desired joint velocities (rad/s) and accelerations (rad/s^2).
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
    q_measured: np.ndarray | None = None  # rad, the encoders' reading
    qd_des: np.ndarray | None = None  # rad/s
    qdd_des: np.ndarray | None = None  # rad/s^2

    def __repr__(self) -> str:
        """One line: the controller, its samples and joints, its final estimate and RMS errors (not its arrays)."""
        rms = np.degrees(np.sqrt(np.mean(self.error ** 2, axis=0)))
        return (f"Run({self.controller!r}, {len(self.t)} samples over {self.t[-1]:.3f} s, {self.q.shape[1]} joints, "
                f"final a_hat {float(self.payload_estimate[-1]):.3f} kg, RMS error (deg) "
                f"[{', '.join(f'{v:.4f}' for v in rms)}])")

    @property
    def error(self) -> np.ndarray:
        """e = q_des - q (rad)."""
        return self.q_des - self.q

    def metrics(self, events: list[dict], hold_from_s: float | None = None) -> dict[str, Any]:
        """This controller's numbers, as in ``metrics.json``.

        Parameters
        ----------
        events : list of dict
            The scenario's payload events (``time_s``, ``mass_kg``), for the recovery times.
        hold_from_s : float, optional
            When the move ends and the arm holds its pose (s): the hold phase's estimate error is
            reported from then on.

        Returns
        -------
        dict
            ``joints`` (peak, RMS and final error per joint, deg), ``payload_estimate_kg`` (final,
            lock time in s, and over the hold phase the mean of a_hat - a and of its magnitude in
            kg, None without a hold), ``events`` (each with its ``recovery_time_s``),
            ``saturated_samples``.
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
        hold = self.t >= hold_from_s if hold_from_s is not None else np.zeros(len(self.t), dtype=bool)
        miss_kg = self.payload_estimate[hold] - self.payload_true[hold]
        return {
            "joints": joints,
            "payload_estimate_kg": {"final": float(self.payload_estimate[-1]),
                                    "lock_time_s": _settle_time(self.t, miss),
                                    "hold_bias_kg": float(np.mean(miss_kg)) if hold.any() else None,
                                    "hold_abs_error_kg": float(np.mean(np.abs(miss_kg))) if hold.any() else None},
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

    def __repr__(self) -> str:
        """A few lines: the scenario's arm and payload, then each run's :meth:`Run.__repr__`."""
        sc = self.scenario
        head = (f"Result(model {sc.model!r}, payload {sc.payload.mass_kg:g} kg, {len(self.runs)} controller"
                f"{'s' if len(self.runs) != 1 else ''}")
        return head + "".join(f"\n  {run!r}" for run in self.runs.values()) + ")"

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
                "controllers": {name: run.metrics(events, self.scenario.trajectory.duration_s)
                                for name, run in self.runs.items()}}

    def desired(self) -> tuple[np.ndarray, np.ndarray]:
        """The desired position and velocity at every sample: the scenario's trajectory, as the loop tracked it.

        Returns
        -------
        q_des : ndarray, shape (samples, n)
            Desired joint positions (rad).
        qd_des : ndarray, shape (samples, n)
            Desired joint velocities (rad/s).
        """
        q, qd, _ = self.scenario.trajectory.motion().table(next(iter(self.runs.values())).t)
        return q, qd

    def columns(self) -> dict[str, dict[str, np.ndarray]]:
        """Every run's time series by column name, the columns of ``timeseries.csv`` (degrees, N m, kg, m).

        Returns
        -------
        dict of str to dict of str to ndarray
            controller -> column -> array of shape (samples,): ``t_s``, ``q<i>_deg``, ``q_des<i>_deg``,
            ``qdot_des<i>_deg_s``, ``e<i>_deg`` (e = q_des − q), ``tau<i>_nm``, ``payload_true_kg``,
            ``payload_estimate_kg``, and where the controller has them ``offset_estimate_m`` and
            ``p1``..``pK`` (its hypothesis probabilities, in the bank's order).
        """
        q_des, qd_des = self.desired()
        out: dict[str, dict[str, np.ndarray]] = {}
        for name, run in self.runs.items():
            n = run.q.shape[1]
            cols: dict[str, np.ndarray] = {"t_s": run.t}
            cols.update({f"q{i + 1}_deg": np.degrees(run.q[:, i]) for i in range(n)})
            cols.update({f"q_des{i + 1}_deg": np.degrees(q_des[:, i]) for i in range(n)})
            cols.update({f"qdot_des{i + 1}_deg_s": np.degrees(qd_des[:, i]) for i in range(n)})
            cols.update({f"e{i + 1}_deg": np.degrees(run.error[:, i]) for i in range(n)})
            cols.update({f"tau{i + 1}_nm": run.tau[:, i] for i in range(n)})
            cols["payload_true_kg"] = np.asarray(run.payload_true, dtype=float)
            cols["payload_estimate_kg"] = run.payload_estimate
            if run.offset_estimate is not None:
                cols["offset_estimate_m"] = run.offset_estimate
            if run.probabilities is not None:
                cols.update({f"p{j + 1}": run.probabilities[:, j] for j in range(run.probabilities.shape[1])})
            out[name] = cols
        return out

    def timeseries_csv(self) -> str:
        """Every run's time series as CSV text, one row per controller and sample.

        Returns
        -------
        str
            The columns of :meth:`columns` after ``t_s, controller``; a column a controller does not have
            (another's probabilities, the offset) is empty in its rows.  Every number is written with
            full precision (``repr``: it reads back to the same float), floats always with a decimal point.
        """
        cols = self.columns()
        header: list[str] = []
        for c in cols.values():
            header += [k for k in c if k not in header]
        extra = [k for k in header if k == "offset_estimate_m" or (k[0] == "p" and k[1:].isdigit())]
        header = [k for k in header if k not in extra]
        extra.sort(key=lambda k: (k != "offset_estimate_m", int(k[1:]) if k[1:].isdigit() else 0))
        header = [header[0], "controller", *header[1:], *extra]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header)
        for name, c in cols.items():
            table = [c.get(k) for k in header]
            for i in range(len(c["t_s"])):
                w.writerow([name if k == "controller" else "" if col is None else repr(float(col[i]))
                            for k, col in zip(header, table)])
        return buf.getvalue()

    def to_pandas(self) -> Any:
        """Every run's time series as one tidy :class:`pandas.DataFrame` (``pip install 'mmbc-casadi[pandas]'``).

        Returns
        -------
        pandas.DataFrame
            One row per controller and sample: a ``controller`` column (categorical, the scenario's order)
            and the columns of :meth:`columns` (NaN where a controller has no such column).

        Raises
        ------
        ImportError
            When pandas is not installed, naming the extra to install.
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Result.to_pandas needs pandas: pip install 'mmbc-casadi[pandas]'") from None
        frames = [pd.DataFrame({"controller": name, **c}) for name, c in self.columns().items()]
        df = pd.concat(frames, ignore_index=True)
        df["controller"] = pd.Categorical(df["controller"], categories=list(self.runs))
        return df

    def log(self, controller: str) -> Log:
        """One controller's run as a recorded run: what a real arm's log holds (:mod:`mmbc_casadi.loop.replay`).

        Parameters
        ----------
        controller : str
            One of :attr:`runs`.

        Returns
        -------
        Log
            The encoders' readings, the applied torques and the desired motion at every sample;
            ``Log.write(path)`` writes it as CSV, ``mmbc estimate`` reads it.
        """
        from mmbc_casadi.loop.replay import Log

        if controller not in self.runs:
            raise ValidationError("controller", f"{controller!r} is not one of the run's {list(self.runs)}")
        run = self.runs[controller]
        if run.q_measured is None or run.qd_des is None or run.qdd_des is None:
            raise ValidationError("controller", f"the run of {controller!r} has no encoder readings")
        return Log(run.t, run.q_measured, run.tau, run.q_des, run.qd_des, run.qdd_des)

    def plot(self, path: str | Path | None = None) -> Any:
        """A figure of every controller of the run: errors, torques, payload estimates, probabilities.

        Parameters
        ----------
        path : str or Path, optional
            Also write the figure here (PNG, SVG or PDF, from the suffix), replacing a file there.

        Returns
        -------
        matplotlib.figure.Figure
            Rows: each joint's tracking error (deg) and torque (N m); every controller's payload
            estimate over the true payload (kg); the hypothesis probabilities of every controller
            that has them.  One colour and line style per controller, as in every figure of the package.

        Raises
        ------
        ValidationError
            Before drawing: ``path`` is a folder, a device, a FIFO or a symlink, or its folder is a file or
            cannot be written (:func:`mmbc_casadi.files.check_output_file`, as the CLI checks its outputs).
        """
        from mmbc_casadi.loop.plotting import run_figure, save_figure

        if path is not None:
            if not isinstance(path, (str, os.PathLike)):
                raise ValidationError("path", f"expected a file path or None, got {type(path).__name__} {path!r:.60}")
            check_output_file(path, "path")
        fig = run_figure(self)
        if path is not None:
            save_figure(fig, Path(path))
        return fig

    def write(self, out: Path, replace: bool = False, plot: bool = False, log: str | None = None) -> list[Path]:
        """Write ``metrics.json`` and ``timeseries.csv`` (and ``plot.png``, ``log.csv``) into the folder ``out``, as
        one set.

        Both files are written into a temporary folder beside ``out``, renamed to ``out`` at the
        end (:func:`mmbc_casadi.files.write_folder_atomic`): a reader sees the previous set or the
        new one, never a mix, and a writer killed half-way leaves no partial ``out``.

        Parameters
        ----------
        out : Path
            The run's folder (created; its parents too).
        replace : bool
            Replace an existing, non-empty ``out`` as a whole, when it holds only a run's files
            (:data:`RUN_FILES`); else it must be missing or empty.
        plot : bool
            Also write ``plot.png`` (:meth:`plot`), in the same set: a figure that fails leaves nothing written.
        log : str, optional
            Also write ``log.csv``, this controller's run as a recorded run (:meth:`log`), in the same set.

        Returns
        -------
        list of Path
            The files written.

        Raises
        ------
        ValidationError
            Before writing, as the CLI's ``--out`` (:func:`mmbc_casadi.files.check_replaceable_folder`): ``out``
            is a symlink, a file, a device, under a file or unwritable; or it is not empty and ``replace`` is
            False; or it holds anything but a run's regular files.
        """
        if not isinstance(out, (str, os.PathLike)):
            raise ValidationError("out", f"expected a folder path, got {type(out).__name__} {out!r:.60}")
        check_replaceable_folder(out, RUN_FILES, replace, "out", "replace=True")
        files = {"metrics.json": (json.dumps(self.metrics(), indent=2) + "\n").encode(),
                 "timeseries.csv": self.timeseries_csv().encode()}
        if log is not None:
            files["log.csv"] = self.log(log).csv().encode()
        if plot:
            files["plot.png"] = self._png()
        return write_folder_atomic(Path(out), files, replace=replace)

    def _png(self) -> bytes:
        """:meth:`plot`'s figure as PNG bytes (drawn and saved as every figure of the package is)."""
        import matplotlib.pyplot as plt

        from mmbc_casadi.loop.plotting import run_figure, save_figure

        fig = run_figure(self)
        try:
            with tempfile.TemporaryDirectory() as tmp:
                (path,) = save_figure(fig, Path(tmp) / "plot.png")
                return path.read_bytes()
        finally:
            plt.close(fig)
