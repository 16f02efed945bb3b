"""Sweep files: a base scenario, axes of scenario fields, and seeds -> a list of cases.

A sweep file (TOML) has ``base`` (a scenario file, relative to the sweep file) or an inline
``[base]`` table, ``seeds = N`` (each case runs with seeds s, s+1, ..., s+N-1, s the base
scenario's seed), and ``[axes]``: scenario fields by dotted name, each a list of values or a
range ``{start, stop, step}`` of numbers (stop included; integers if all three are).  The
cases are the cartesian product of the axes times the seeds; each has a stable id, a hash of
its resolved scenario.  An axis over ``simulation.seed`` gives each case its seed (then
``seeds`` must be 1 or absent).  Every case is validated before anything runs, two cases may
not resolve to the same scenario (a repeated axis value), and an error names the field.  A
sweep has at most :data:`MAX_CASES` cases; a case keeps only its overrides of the base (its
resolved scenario is made again when asked for), so memory stays small while expanding.

Running the cases (executors, resume, failures, summaries) is :mod:`mmbc_casadi.studies.sweeps`;
this module only reads and checks files and imports nothing of the loop.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mmbc_casadi.config.scenario import (
    Scenario,
    load_scenario,
    parse_scenario,
    read_toml,
    resolve_source,
    rooted_overrides,
    set_dotted,
    source_digests,
)
from mmbc_casadi.errors import ValidationError, reject_unknown

SWEEP_KEYS = ("base", "seeds", "axes", "description")
MAX_CASES = 100_000
"""The most cases a sweep may have: each is validated before anything runs (about 0.35 ms and 1 KB a case)."""
PROGRESS_FROM = 2_000
"""Sweeps of at least this many cases show a progress bar while they are expanded and validated."""
SEED_FIELD = "simulation.seed"


@dataclass(frozen=True)
class Case:
    """One case of a sweep: its id, its labels, and its scenario as overrides of the sweep's base.

    ``labels`` maps each axis name to the case's value, and ``"seed"`` to its noise seed (an
    axis over ``simulation.seed`` is labelled ``"seed"`` only).  ``base`` is the sweep's
    resolved base scenario (one dict shared by every case) and ``overrides`` the case's dotted
    fields; :attr:`scenario` resolves them.
    """

    id: str
    labels: dict[str, Any]
    base: dict[str, Any] = field(repr=False)
    overrides: dict[str, Any] = field(repr=False)

    def resolve(self) -> Scenario:
        """The case's scenario, made again on each call (it was validated when the sweep was loaded).

        Returns
        -------
        Scenario
            The sweep's base with the case's overrides.
        """
        return parse_scenario(self.base, self.overrides)

    @property
    def scenario(self) -> dict[str, Any]:
        """The case's resolved scenario as plain data (:meth:`resolve`'s ``to_dict()``)."""
        return self.resolve().to_dict()


def case_id(scenario: Mapping[str, Any]) -> str:
    """A stable 16-hex-digit id of a resolved scenario and of the content of the files it names.

    A scenario naming an arm file or an estimator's ``file.py`` gets a new id when one of those
    files is edited (:func:`~mmbc_casadi.config.scenario.source_digests`), so a resumed sweep runs
    its cases again; one naming no file keeps the id of its fields alone.
    """
    digests = source_digests(scenario)
    data = scenario if not digests else {"scenario": scenario, "files": digests}
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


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
                raise ValidationError(field, f"{count} values is more than the {MAX_CASES} cases a sweep may have")
            return [start + i * step for i in range(count)]
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > MAX_CASES:
            raise ValidationError(field, f"{count} values is more than the {MAX_CASES} cases a sweep may have")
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


def _duplicate(names: list[str], axes: dict[str, list], ia: tuple, ib: tuple) -> ValidationError:
    """The error for two combinations of axis values (indices ``ia``, ``ib``) that resolve to the same scenario."""
    la, lb = ({k: axes[k][i] for k, i in zip(names, idx)} for idx in (ia, ib))
    k = next(n for n, (i, j) in enumerate(zip(ia, ib)) if i != j)
    axis, a, b = names[k], la[names[k]], lb[names[k]]
    where = f"entries {ia[k] + 1} and {ib[k] + 1}"
    if json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True):
        what = f"the value {json.dumps(a, sort_keys=True)} is repeated ({where})"
    else:
        what = f"the values {json.dumps(a, sort_keys=True)} and {json.dumps(b, sort_keys=True)} ({where}) give the " \
               "same scenario"
    return ValidationError(f"axes.{axis}", f"{what}: the sweep would run the same case twice; give each value once")


def load_sweep(source: str | Path | Mapping[str, Any], seeds: int | None = None, quick: bool = False,
               progress: bool | Callable[[int, int], None] = False) -> tuple[dict[str, Any], list[Case]]:
    """Read and validate a sweep file: its base scenario and every case, before anything runs.

    Parameters
    ----------
    source : str, Path or mapping
        A sweep TOML file, the name of a shipped one (``"fig3"``), or its content as a dict
        (``base`` is then relative to the current folder).
    seeds : int, optional
        Overrides the file's ``seeds``.
    quick : bool
        Keep one seed and the first and last value of each axis (smoke tests).
    progress : bool or callable
        True: a progress bar on stderr while validating a sweep of :data:`PROGRESS_FROM` cases or
        more; a callable ``f(done, total)`` is called as cases are validated.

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
        axes, two cases that resolve to the same scenario (a repeated value), or more than
        :data:`MAX_CASES` cases.
    """
    if isinstance(source, Mapping):
        raw, folder = dict(source), Path.cwd()
    else:
        source = resolve_source(source)  # a path, or the name of a shipped sweep ("fig3")
        raw, folder = read_toml(source), Path(source).parent
    reject_unknown("", raw, SWEEP_KEYS)
    base_spec = raw.get("base", {})
    if isinstance(base_spec, str):
        base = load_scenario(folder / base_spec)
    elif isinstance(base_spec, Mapping):  # its file paths are the sweep file's folder's, as a base file's are
        base = Scenario.from_mapping(base_spec, source=None if isinstance(source, Mapping) else source).to_dict()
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
        raise ValidationError("axes", f"{total} cases is more than the {MAX_CASES} a sweep may have (each is "
                              "validated and listed before anything runs); split the sweep or coarsen its axes")
    report = _progress(progress, total)
    cases = []
    seen: dict[str, tuple] = {}
    for index in itertools.product(*(range(len(axes[k])) for k in names)):
        labels = {k: axes[k][i] for k, i in zip(names, index)}
        values = rooted_overrides(labels, folder)  # the labels as written, the values naming files absolute
        try:
            scenario = set_dotted(base, values)
        except ValidationError as exc:
            raise ValidationError(f"axes.{exc.field}", str(exc).split(": ", 1)[1]) from None
        for s in range(n_seeds):
            # the seed is the axis' (or the base's) unless the file asks for several seeds per case
            overrides = values if n_seeds == 1 else {**values, SEED_FIELD: base["simulation"]["seed"] + s}
            seeded = scenario if n_seeds == 1 else set_dotted(scenario, {SEED_FIELD: overrides[SEED_FIELD]})
            try:
                resolved = load_scenario(seeded)
            except ValidationError as exc:
                raise ValidationError(exc.field, f"{str(exc).split(': ', 1)[1]} (in the case {labels})") from None
            cid = case_id(resolved)
            if cid in seen:
                raise _duplicate(names, axes, seen[cid], index)
            seen[cid] = index
            shown = {k: v for k, v in labels.items() if k != SEED_FIELD}
            cases.append(Case(cid, {**shown, "seed": resolved["simulation"]["seed"]}, base, overrides))
            report(len(cases))
    report(None)
    return base, cases


def _progress(progress: bool | Callable[[int, int], None], total: int) -> Callable[[int | None], None]:
    """``f(done)`` reporting validation progress (``f(None)`` at the end): a callable's, a bar's, or nothing."""
    if callable(progress):
        return lambda done: progress(total if done is None else done, total)
    if not progress or total < PROGRESS_FROM:
        return lambda done: None
    from tqdm import tqdm

    bar = tqdm(total=total, desc="validating", unit="case", smoothing=0.1, mininterval=0.5)

    def report(done: int | None) -> None:
        if done is None:
            bar.close()
        elif done % 500 == 0 or done == total:
            bar.n = done
            bar.refresh()

    return report
