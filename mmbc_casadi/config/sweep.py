"""Sweep files: a base scenario, axes of scenario fields, and seeds -> a list of cases.

A sweep file (TOML) has ``base`` (a scenario file, relative to the sweep file) or an inline
``[base]`` table, ``seeds = N`` (each case runs with seeds s, s+1, ..., s+N-1, s the base
scenario's seed), and ``[axes]``: scenario fields by dotted name, each a list of values or a
range ``{start, stop, step}`` of numbers (stop included; integers if all three are).  The
cases are the cartesian product of the axes times the seeds; each has a stable id, a hash of
its resolved scenario.  An axis over ``simulation.seed`` gives each case its seed (then
``seeds`` must be 1 or absent).  Every case is validated before anything runs, two cases may
not resolve to the same scenario (a repeated axis value), and an error names the field.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mmbc_casadi.config.scenario import load_scenario, read_toml, set_dotted
from mmbc_casadi.errors import ValidationError, reject_unknown

SWEEP_KEYS = ("base", "seeds", "axes", "description")
MAX_CASES = 1_000_000
SEED_FIELD = "simulation.seed"


@dataclass(frozen=True)
class Case:
    """One case of a sweep: its id, its labels and its resolved scenario.

    ``labels`` maps each axis name to the case's value, and ``"seed"`` to its noise seed (an
    axis over ``simulation.seed`` is labelled ``"seed"`` only).
    """

    id: str
    labels: dict[str, Any]
    scenario: dict[str, Any]


def case_id(scenario: Mapping[str, Any]) -> str:
    """A stable 16-hex-digit id of a resolved scenario."""
    return hashlib.sha256(json.dumps(scenario, sort_keys=True).encode()).hexdigest()[:16]


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _axis_values(name: str, spec: Any) -> list[Any]:
    field = f"axes.{name}"
    if isinstance(spec, Mapping):
        reject_unknown(field, spec, ("start", "stop", "step"))
        for key in ("start", "stop", "step"):
            if key not in spec:
                raise ValidationError(f"{field}.{key}", "missing (a range needs start, stop, step)")
            if not _is_number(spec[key]):
                raise ValidationError(f"{field}.{key}", f"expected a number, got {type(spec[key]).__name__} "
                                      f"{spec[key]!r}")
        start, stop, step = (spec[k] for k in ("start", "stop", "step"))
        if not all(math.isfinite(v) for v in (start, stop, step)) or step <= 0 or stop < start:
            raise ValidationError(field, f"need finite start <= stop and step > 0, got {dict(spec)}")
        if all(isinstance(v, int) for v in (start, stop, step)):
            count = (stop - start) // step + 1
            if count > MAX_CASES:
                raise ValidationError(field, f"{count} values is too many")
            return [start + i * step for i in range(count)]
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > MAX_CASES:
            raise ValidationError(field, f"{count} values is too many")
        return [round(start + i * step, 12) for i in range(count)]
    if not isinstance(spec, list) or not spec:
        raise ValidationError(field, f"expected a non-empty list or a {{start, stop, step}} range, got {spec!r}")
    return list(spec)


def _sets_seed(name: str, values: list[Any]) -> bool:
    """Whether the axis ``name`` sets the noise seed (``simulation.seed``, or ``simulation`` tables with a seed)."""
    return name == SEED_FIELD or (name == "simulation" and any(isinstance(v, Mapping) and "seed" in v
                                                                for v in values))


def _check_overlap(names: list[str]) -> None:
    for a in names:
        for b in names:
            if b.startswith(a + "."):
                raise ValidationError(f"axes.{b}", f"overlaps the axis {a!r} (both set {b}); give one of them")


def _duplicate(names: list[str], first: tuple[dict, tuple], second: tuple[dict, tuple]) -> ValidationError:
    """The error for two combinations of axis values that resolve to the same scenario."""
    (la, ia), (lb, ib) = first, second
    k = next(n for n, (i, j) in enumerate(zip(ia, ib)) if i != j)
    axis, a, b = names[k], la[names[k]], lb[names[k]]
    where = f"entries {ia[k] + 1} and {ib[k] + 1}"
    if json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True):
        what = f"the value {json.dumps(a, sort_keys=True)} is repeated ({where})"
    else:
        what = f"the values {json.dumps(a, sort_keys=True)} and {json.dumps(b, sort_keys=True)} ({where}) give the " \
               "same scenario"
    return ValidationError(f"axes.{axis}", f"{what}: the sweep would run the same case twice; give each value once")


def load_sweep(source: str | Path | Mapping[str, Any], seeds: int | None = None,
               quick: bool = False) -> tuple[dict[str, Any], list[Case]]:
    """Read and validate a sweep file: its base scenario and every case, before anything runs.

    Parameters
    ----------
    source : str, Path or mapping
        A sweep TOML file, or its content as a dict (``base`` is then relative to the
        current folder).
    seeds : int, optional
        Overrides the file's ``seeds``.
    quick : bool
        Keep one seed and the first and last value of each axis (smoke tests).

    Returns
    -------
    base : dict
        The resolved base scenario.
    cases : list of Case
        In sweep order: the cartesian product of the axes, each value times the seeds.

    Raises
    ------
    ValidationError
        Naming the field: an unknown key, a bad axis or range, a case that does not
        validate, ``seeds > 1`` together with an axis over ``simulation.seed``, overlapping
        axes, or two cases that resolve to the same scenario (a repeated value).
    """
    if isinstance(source, Mapping):
        raw, folder = dict(source), Path.cwd()
    else:
        raw, folder = read_toml(source), Path(source).parent
    reject_unknown("", raw, SWEEP_KEYS)
    base_spec = raw.get("base", {})
    if isinstance(base_spec, str):
        base = load_scenario(folder / base_spec)
    elif isinstance(base_spec, Mapping):
        base = load_scenario(base_spec)
    else:
        raise ValidationError("base", "expected a scenario file name or a [base] table")
    n_seeds = raw.get("seeds", 1) if seeds is None else seeds
    if isinstance(n_seeds, bool) or not isinstance(n_seeds, int) or n_seeds < 1:
        raise ValidationError("seeds", f"expected an integer >= 1, got {n_seeds!r}")
    axes_raw = raw.get("axes", {})
    if not isinstance(axes_raw, Mapping):
        raise ValidationError("axes", "expected a table of field = values")
    axes = {name: _axis_values(name, spec) for name, spec in axes_raw.items()}
    names = list(axes)
    _check_overlap(names)
    seed_axes = [k for k in names if _sets_seed(k, axes[k])]
    if seed_axes and n_seeds != 1:
        raise ValidationError("seeds", f"give either seeds = N or an axis over {SEED_FIELD}, not both (seeds = "
                              f"{n_seeds} and the axis {seed_axes[0]!r})")
    if quick:
        n_seeds = 1
        axes = {k: [v[i] for i in sorted({0, len(v) - 1})] for k, v in axes.items()}
    total = math.prod(len(v) for v in axes.values()) * n_seeds
    if total > MAX_CASES:
        raise ValidationError("axes", f"{total} cases is more than {MAX_CASES}")
    cases = []
    seen: dict[str, tuple[dict, tuple]] = {}
    for index in itertools.product(*(range(len(axes[k])) for k in names)):
        labels = {k: axes[k][i] for k, i in zip(names, index)}
        try:
            scenario = set_dotted(base, labels)
        except ValidationError as exc:
            raise ValidationError(f"axes.{exc.field}", str(exc).split(": ", 1)[1]) from None
        for s in range(n_seeds):
            # the seed is the axis' (or the base's) unless the file asks for several seeds per case
            seeded = scenario if n_seeds == 1 else set_dotted(scenario, {SEED_FIELD: base["simulation"]["seed"] + s})
            try:
                resolved = load_scenario(seeded)
            except ValidationError as exc:
                raise ValidationError(exc.field, f"{str(exc).split(': ', 1)[1]} (in the case {labels})") from None
            cid = case_id(resolved)
            if cid in seen:
                raise _duplicate(names, seen[cid], (labels, index))
            seen[cid] = (labels, index)
            shown = {k: v for k, v in labels.items() if k != SEED_FIELD}
            cases.append(Case(cid, {**shown, "seed": resolved["simulation"]["seed"]}, resolved))
    return base, cases


# --- running a sweep -------------------------------------------------------------------------

CASES_DIR = "cases"


def case_folder(out: Path, case: Case) -> Path:
    return Path(out) / CASES_DIR / case.id


def run_case(case: Case, timeseries: bool = False) -> dict[str, Any]:
    """Simulate one case in this process (kernels loaded once per process) and return its metrics."""
    from mmbc_casadi.loop.closed_loop import simulate
    from mmbc_casadi.model import load_model

    model = load_model(case.scenario["model"])
    result = simulate(case.scenario, model=model)
    metrics = result.metrics()
    metrics["case"] = {"id": case.id, "labels": case.labels}
    return {"metrics": metrics, "timeseries": result.timeseries_csv() if timeseries else None}


def _run_and_write(case: Case, out: str, timeseries: bool) -> tuple[str, str | None]:
    """Worker entry point: simulate ``case`` and write its files atomically; (id, error or None)."""
    from mmbc_casadi.files import write_atomic

    folder = case_folder(Path(out), case)
    try:
        res = run_case(case, timeseries)
    except Exception as exc:  # recorded, and the sweep goes on
        msg = f"{type(exc).__name__}: {exc}"
        write_atomic(folder / "error.json", (json.dumps({"id": case.id, "labels": case.labels, "error": msg},
                                                        indent=2) + "\n").encode())
        return case.id, msg
    if res["timeseries"] is not None:
        write_atomic(folder / "timeseries.csv", res["timeseries"].encode())
    # metrics.json last: its presence marks the case done
    write_atomic(folder / "metrics.json", (json.dumps(res["metrics"], indent=2) + "\n").encode())
    (folder / "error.json").unlink(missing_ok=True)
    return case.id, None


def is_done(out: Path, case: Case) -> bool:
    return (case_folder(out, case) / "metrics.json").is_file()


def run_sweep(cases: list[Case], out: Path, executor: Any = None, progress: bool = True,
              timeseries: bool = False) -> dict[str, Any]:
    """Run every case not done yet in ``out``; return {"done": n, "skipped": n, "failed": {id: error}}.

    ``executor``: any ``concurrent.futures.Executor`` (a process pool, a Dask client's
    executor, ...), or None to run here, one case after another.  Each case's files are
    written as it finishes (temporary file + rename), so a killed sweep resumes where it
    stopped, with nothing lost and nothing duplicated.
    """
    from tqdm import tqdm

    from mmbc_casadi.files import write_atomic

    out = Path(out)
    todo = [c for c in cases if not is_done(out, c)]
    failed: dict[str, str] = {}
    bar = tqdm(total=len(cases), initial=len(cases) - len(todo), desc="cases", unit="case", disable=not progress,
               smoothing=0.1)
    write_atomic(out / "index.json", (json.dumps([{"id": c.id, **_plain(c.labels)} for c in cases], indent=2)
                                      + "\n").encode())
    try:
        if executor is None:
            for case in todo:
                _, err = _run_and_write(case, str(out), timeseries)
                if err:
                    failed[case.id] = err
                bar.update()
        else:
            from concurrent.futures import as_completed

            futures = [executor.submit(_run_and_write, c, str(out), timeseries) for c in todo]
            for fut in as_completed(futures):
                cid, err = fut.result()
                if err:
                    failed[cid] = err
                bar.update()
    finally:
        bar.close()
    return {"done": len(todo) - len(failed), "skipped": len(cases) - len(todo), "failed": failed}


def _plain(labels: dict[str, Any]) -> dict[str, Any]:
    """Labels for tables: a table-valued axis (e.g. a whole trajectory) becomes its index-free JSON text."""
    return {k: (json.dumps(v, sort_keys=True) if isinstance(v, (dict, list)) else v) for k, v in labels.items()}


def load_results(out: Path, cases: list[Case]) -> list[tuple[Case, dict]]:
    """(case, metrics) of every finished case, in sweep order."""
    res = []
    for c in cases:
        path = case_folder(out, c) / "metrics.json"
        if path.is_file():
            res.append((c, json.loads(path.read_text())))
    return res


def summary(results: list[tuple[Case, dict]], axes: list[str], joint: int = 1) -> list[dict[str, Any]]:
    """Per axis value: mean and sigma of each controller's RMS error of ``joint``, MMBC lock time and recovery.

    recovery = (SMBC RMS - MMBC RMS) / (SMBC RMS - informed RMS): the share of the payload
    error that MMBC removes (1 = as good as the informed SMBC), where all three ran.
    """
    import numpy as np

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


def write_summary(out: Path, rows: list[dict[str, Any]]) -> list[Path]:
    """``summary.csv`` and ``summary.md`` of :func:`summary` rows (atomic writes)."""
    import csv
    import io

    from mmbc_casadi.files import write_atomic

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
