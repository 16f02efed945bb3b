"""Running sweeps: ``mmbc sweep``, resumable, on any executor; the summaries of their results.

The cases come from :func:`mmbc_casadi.config.sweep.load_sweep`.  Each case writes
``OUT/cases/<id>/metrics.json`` (and ``timeseries.csv`` when asked) through a temporary file
and a rename as it finishes, ``metrics.json`` last, so a valid ``metrics.json`` (and, when
asked, a ``timeseries.csv``) marks the case done and a killed sweep resumes with nothing lost or
duplicated; a finished case whose files are unreadable is run again.  A case that raises
writes ``error.json`` instead and the sweep goes on.  ``OUT/index.json`` lists the cases.  One
sweep at a time may run in a folder (a lock, ``OUT/.sweep.lock``, released when its process
ends however it ends).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import signal
from collections.abc import Iterator
from concurrent.futures import Executor, Future, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from mmbc_casadi.config.sweep import Case, case_id
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.files import write_atomic
from mmbc_casadi.loop.closed_loop import simulate
from mmbc_casadi.model import load_model
from mmbc_casadi.studies.progress import bar as progress_bar

CASES_DIR = "cases"
TIMESERIES_CSV = "timeseries.csv"
LOCK_FILE = ".sweep.lock"


def case_folder(out: str | Path, case: Case) -> Path:
    """The folder of ``case``'s files in the sweep folder ``out``: ``out/cases/<id>``."""
    return Path(out) / CASES_DIR / case.id


def run_case(case: Case, timeseries: bool = False) -> dict[str, Any]:
    """Simulate one case in this process (kernels loaded once per process).

    Parameters
    ----------
    case : Case
        The case to run.
    timeseries : bool
        Also return the run's ``timeseries.csv`` text.

    Returns
    -------
    dict
        ``{"metrics": the Result's metrics with "case": {"id", "labels"}, "timeseries": str or None}``.
    """
    scenario = case.resolve()
    result = simulate(scenario, model=load_model(scenario.model))
    metrics = result.metrics()
    metrics["case"] = {"id": case.id, "labels": case.labels}
    return {"metrics": metrics, "timeseries": result.timeseries_csv() if timeseries else None}


def _run_and_write(case: Case, out: str, timeseries: bool) -> tuple[str, str | None]:
    """Worker entry point: simulate ``case`` and write its files atomically; (id, error or None)."""
    folder = case_folder(out, case)
    try:
        res = run_case(case, timeseries)
    except Exception as exc:  # recorded, and the sweep goes on
        msg = f"{type(exc).__name__}: {exc}"
        write_atomic(folder / "error.json", (json.dumps({"id": case.id, "labels": case.labels, "error": msg},
                                                        indent=2) + "\n").encode())
        return case.id, msg
    if res["timeseries"] is not None:
        write_atomic(folder / TIMESERIES_CSV, res["timeseries"].encode())
    # metrics.json last: its presence marks the case done
    write_atomic(folder / "metrics.json", (json.dumps(res["metrics"], indent=2) + "\n").encode())
    (folder / "error.json").unlink(missing_ok=True)
    return case.id, None


def _valid_metrics(data: Any, case: Case) -> bool:
    """Whether ``data`` (a parsed ``metrics.json``) is a finished run of ``case``: its id, each controller's numbers."""
    try:
        if data["case"]["id"] != case.id or case_id(data["scenario"]) != case.id:  # the scenario it ran is this case's
            return False
        controllers = data["controllers"]
        if list(controllers) != list(data["scenario"]["controller"]["controllers"]):
            return False
        for c in controllers.values():
            for j in c["joints"]:
                for key in ("peak_abs_error_deg", "rms_error_deg", "final_error_deg"):
                    float(j[key])
            float(c["payload_estimate_kg"]["final"])
    except (KeyError, TypeError, ValueError, AttributeError):
        return False
    return True


def read_metrics(out: str | Path, case: Case) -> dict[str, Any] | None:
    """``case``'s metrics from its ``metrics.json``; None when missing, unreadable or not a finished run of it.

    Parameters
    ----------
    out : str or Path
        The sweep folder.
    case : Case
        The case.

    Returns
    -------
    dict or None
        The parsed file.
    """
    path = case_folder(out, case) / "metrics.json"
    try:
        data = json.loads(path.read_bytes())
    except (OSError, ValueError):
        return None
    return data if _valid_metrics(data, case) else None


def _timeseries_present(out: str | Path, case: Case) -> bool:
    """Whether ``case``'s ``timeseries.csv`` is a regular file with its header and at least one row."""
    try:
        with (case_folder(out, case) / TIMESERIES_CSV).open("rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return head.startswith(b"t_s,controller,") and head.count(b"\n") >= 2


def is_done(out: str | Path, case: Case, timeseries: bool = False) -> bool:
    """Whether ``case`` has finished in the sweep folder ``out``.

    Parameters
    ----------
    out : str or Path
        The sweep folder.
    case : Case
        The case.
    timeseries : bool
        Also require its ``timeseries.csv``.

    Returns
    -------
    bool
        A valid ``metrics.json`` of this case (and, with ``timeseries``, a ``timeseries.csv``).
    """
    return read_metrics(out, case) is not None and (not timeseries or _timeseries_present(out, case))


@contextlib.contextmanager
def sweep_lock(out: str | Path) -> Iterator[None]:
    """Hold the sweep folder ``out`` for this process: a second sweep in it is refused, never run twice.

    The lock is an ``flock`` on ``out/.sweep.lock``: the system releases it when the process ends,
    however it ends, so a killed sweep never leaves the folder locked.

    Parameters
    ----------
    out : str or Path
        The sweep folder (created).

    Yields
    ------
    None
        While the folder is held.

    Raises
    ------
    ValidationError
        Another process holds the folder.
    """
    import fcntl

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fd = os.open(out / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise ValidationError(str(out), f"another sweep (pid {holder}) is running in this folder; wait for it to "
                                  "finish, or use another folder") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)


def ignore_interrupts() -> None:
    """Worker initializer: SIGINT is the parent's to handle, so an interrupted sweep prints no worker tracebacks."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_sweep(cases: list[Case], out: str | Path, executor: Executor | None = None, progress: bool = True,
              timeseries: bool = False) -> dict[str, Any]:
    """Run every case not done yet in ``out``.

    Each case's files are written as it finishes (temporary file + rename), so a killed
    sweep resumes where it stopped, with nothing lost and nothing duplicated.  A case counts as
    done when its ``metrics.json`` is a valid run of it and, with ``timeseries``, its
    ``timeseries.csv`` is there; any other case runs (again).  The folder is locked for the
    sweep (:func:`sweep_lock`).  On KeyboardInterrupt the cases not started are cancelled.

    Parameters
    ----------
    cases : list of Case
        From :func:`mmbc_casadi.config.sweep.load_sweep`.
    out : str or Path
        The sweep folder; rerun with the same one to resume.
    executor : concurrent.futures.Executor, optional
        A process pool, a Dask client's executor, ...; None runs the cases here, one after
        another.
    progress : bool
        Show a progress bar.
    timeseries : bool
        Also write each case's ``timeseries.csv``.

    Returns
    -------
    dict
        ``{"done": cases run now, "skipped": cases already done, "failed": {id: error}}``.
        The metrics are in the files: :func:`load_results`.

    Raises
    ------
    ValidationError
        Another sweep holds ``out``.
    """
    out = Path(out)
    with sweep_lock(out):
        todo = [c for c in cases if not is_done(out, c, timeseries)]
        failed: dict[str, str] = {}
        bar = progress_bar(total=len(cases), initial=len(cases) - len(todo), desc="cases", unit="case",
                           disable=not progress, smoothing=0.1)
        write_atomic(out / "index.json", (json.dumps([{"id": c.id, **_plain(c.labels)} for c in cases], indent=2)
                                          + "\n").encode())
        futures: list[Future] = []
        try:
            if executor is None:
                for case in todo:
                    _, err = _run_and_write(case, str(out), timeseries)
                    if err:
                        failed[case.id] = err
                    bar.update()
            else:
                futures = [executor.submit(_run_and_write, c, str(out), timeseries) for c in todo]
                for fut in as_completed(futures):
                    cid, err = fut.result()
                    if err:
                        failed[cid] = err
                    bar.update()
        except KeyboardInterrupt:
            for fut in futures:  # cases not started are dropped; a running case finishes, its files whole
                fut.cancel()
            raise
        finally:
            bar.close()
    return {"done": len(todo) - len(failed), "skipped": len(cases) - len(todo), "failed": failed}


def _plain(labels: dict[str, Any]) -> dict[str, Any]:
    """Labels for tables: a table-valued axis (e.g. a whole trajectory) becomes its index-free JSON text."""
    return {k: (json.dumps(v, sort_keys=True) if isinstance(v, (dict, list)) else v) for k, v in labels.items()}


def load_results(out: str | Path, cases: list[Case]) -> list[tuple[Case, dict]]:
    """The metrics of every finished case, read from its ``metrics.json``.

    Parameters
    ----------
    out : str or Path
        The sweep folder.
    cases : list of Case
        The sweep's cases.

    Returns
    -------
    list of (Case, dict)
        In sweep order; a case not finished (not run, failed, or with an unreadable ``metrics.json``)
        is left out.
    """
    res = []
    for c in cases:
        m = read_metrics(out, c)
        if m is not None:
            res.append((c, m))
    return res


def read_timeseries(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Read a ``timeseries.csv`` (a sweep case's with ``--timeseries``, or ``mmbc simulate``'s) back.

    The file is :meth:`mmbc_casadi.loop.closed_loop.Result.timeseries_csv`: one row per
    controller and control sample, the controllers one after another, columns ``t_s``,
    ``controller``, ``q<i>_deg`` (true position), ``e<i>_deg`` (error q_d - q), ``tau<i>_nm``,
    ``payload_true_kg``, ``payload_estimate_kg`` and ``p<j>`` (the bank's probabilities, MMBC
    only).  The numbers are rounded to 9 significant digits (``t_s`` to 1 µs,
    ``payload_true_kg`` and ``p<j>`` to 6); this is the one reader of the format.

    Parameters
    ----------
    path : str or Path
        The CSV file, e.g. ``case_folder(out, case) / TIMESERIES_CSV``.

    Returns
    -------
    dict
        Controller name -> column name -> float array, one value per sample, in the units of
        the column names; an empty cell (``p<j>`` of a controller without a bank) is NaN.
    """
    with Path(path).open(newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows: dict[str, list[list[str]]] = {}
        for row in reader:
            rows.setdefault(row[1], []).append(row)
    numeric = [i for i, name in enumerate(header) if name != "controller"]
    return {controller: {header[i]: np.array([float(r[i]) if r[i] else np.nan for r in mine]) for i in numeric}
            for controller, mine in rows.items()}


def summary(results: list[tuple[Case, dict]], axes: list[str], joint: int = 1) -> list[dict[str, Any]]:
    """Per axis value: mean and sigma of each controller's RMS error of ``joint``, MMBC lock time and recovery.

    recovery = (SMBC RMS - MMBC RMS) / (SMBC RMS - informed RMS): the share of the payload
    error that MMBC removes (1 = as good as the informed SMBC), where all three ran.

    Parameters
    ----------
    results : list of (Case, dict)
        From :func:`load_results`.
    axes : list of str
        Label names to group by (axis names and ``"seed"``).
    joint : int
        0-based joint index (1: joint 2, the paper's figures).

    Returns
    -------
    list of dict
        One row per (axis, value); the columns of :data:`SUMMARY_COLUMNS` that apply.
    """
    rows = []
    for axis in axes:
        values: dict[str, list] = {}
        for case, m in results:
            values.setdefault(json.dumps(case.labels[axis], sort_keys=True), []).append(m)
        for value, ms in values.items():
            row: dict[str, Any] = {"axis": axis, "value": json.loads(value), "cases": len(ms)}
            ctrl: dict[str, list[float]] = {}
            for m in ms:
                for name, c in m["controllers"].items():
                    ctrl.setdefault(name, []).append(c["joints"][joint]["rms_error_deg"])
            for name, v in ctrl.items():
                row[f"{name}_rms_mean_deg"] = float(np.mean(v))
                row[f"{name}_rms_std_deg"] = float(np.std(v))
            locks = [m["controllers"]["mmbc"]["payload_estimate_kg"]["lock_time_s"] for m in ms
                     if "mmbc" in m["controllers"]]
            if locks:
                got = [x for x in locks if x is not None]
                row["mmbc_lock_time_mean_s"] = float(np.mean(got)) if got else None
                row["mmbc_never_locked"] = len(locks) - len(got)
            rec = [(m["controllers"]["smbc"]["joints"][joint]["rms_error_deg"]
                    - m["controllers"]["mmbc"]["joints"][joint]["rms_error_deg"])
                   / max(m["controllers"]["smbc"]["joints"][joint]["rms_error_deg"]
                         - m["controllers"]["smbc-informed"]["joints"][joint]["rms_error_deg"], 1e-12)
                   for m in ms if {"mmbc", "smbc", "smbc-informed"} <= set(m["controllers"])]
            if rec:
                row["recovery_mean"] = float(np.mean(rec))
            rows.append(row)
    return rows


SUMMARY_COLUMNS = ("axis", "value", "cases", "mmbc_rms_mean_deg", "mmbc_rms_std_deg", "smbc-informed_rms_mean_deg",
                   "smbc-informed_rms_std_deg", "smbc_rms_mean_deg", "smbc_rms_std_deg", "mmbc_lock_time_mean_s",
                   "mmbc_never_locked", "recovery_mean")


def write_summary(out: str | Path, rows: list[dict[str, Any]]) -> list[Path]:
    """Write ``summary.csv`` and ``summary.md`` of :func:`summary` rows (atomic writes).

    Parameters
    ----------
    out : str or Path
        The sweep folder.
    rows : list of dict
        From :func:`summary`.

    Returns
    -------
    list of Path
        The two files written.
    """
    cols = [c for c in SUMMARY_COLUMNS if any(c in r for r in rows)]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)

    def cell(v: Any) -> str:
        if v is None:
            return ""
        if isinstance(v, float):
            return f"{v:.6g}"
        return json.dumps(v) if isinstance(v, (dict, list)) else str(v)

    for r in rows:
        w.writerow([cell(r.get(c)) for c in cols])
    md = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    md += ["| " + " | ".join(cell(r.get(c)).replace("|", "/") for c in cols) + " |" for r in rows]
    paths = [Path(out) / "summary.csv", Path(out) / "summary.md"]
    write_atomic(paths[0], buf.getvalue().encode())
    write_atomic(paths[1], ("\n".join(md) + "\n").encode())
    return paths
