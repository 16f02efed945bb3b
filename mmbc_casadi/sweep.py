"""Sweep files: a base scenario, axes of scenario fields, and seeds -> a list of cases.

A sweep file (TOML) has ``base`` (a scenario file, relative to the sweep file) or an inline
``[base]`` table, ``seeds = N`` (each case runs with seeds s, s+1, ..., s+N-1, s the base
scenario's seed), and ``[axes]``: scenario fields by dotted name, each a list of values or a
range ``{start, stop, step}`` (stop included).  The cases are the cartesian product of the
axes times the seeds; each has a stable id, a hash of its resolved scenario.  Every case is
validated before anything runs, and an error names the field.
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

from .errors import ValidationError, reject_unknown
from .scenario import load_scenario, read_toml, set_dotted

SWEEP_KEYS = ("base", "seeds", "axes", "description")
MAX_CASES = 1_000_000


@dataclass(frozen=True)
class Case:
    id: str
    labels: dict[str, Any]  # axis name -> value, and "seed"
    scenario: dict[str, Any]


def case_id(scenario: Mapping[str, Any]) -> str:
    """A stable 16-hex-digit id of a resolved scenario."""
    return hashlib.sha256(json.dumps(scenario, sort_keys=True).encode()).hexdigest()[:16]


def _axis_values(name: str, spec: Any) -> list[Any]:
    field = f"axes.{name}"
    if isinstance(spec, Mapping):
        reject_unknown(field, spec, ("start", "stop", "step"))
        try:
            start, stop, step = (float(spec[k]) for k in ("start", "stop", "step"))
        except KeyError as exc:
            raise ValidationError(f"{field}.{exc.args[0]}", "missing (a range needs start, stop, step)") from None
        except (TypeError, ValueError):
            raise ValidationError(field, "start, stop and step must be numbers") from None
        if not all(math.isfinite(v) for v in (start, stop, step)) or step <= 0 or stop < start:
            raise ValidationError(field, f"need finite start <= stop and step > 0, got {dict(spec)}")
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > MAX_CASES:
            raise ValidationError(field, f"{count} values is too many")
        return [round(start + i * step, 12) for i in range(count)]
    if not isinstance(spec, list) or not spec:
        raise ValidationError(field, f"expected a non-empty list or a {{start, stop, step}} range, got {spec!r}")
    return list(spec)


def load_sweep(source: str | Path | Mapping[str, Any], seeds: int | None = None,
               quick: bool = False) -> tuple[dict[str, Any], list[Case]]:
    """Read a sweep; return (its base scenario, its cases).  ``seeds`` overrides the file's.

    ``quick`` keeps one seed and the first and last value of each axis (smoke tests).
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
    if quick:
        n_seeds = 1
        axes = {k: [v[i] for i in sorted({0, len(v) - 1})] for k, v in axes.items()}
    total = math.prod(len(v) for v in axes.values()) * n_seeds
    if total > MAX_CASES:
        raise ValidationError("axes", f"{total} cases is more than {MAX_CASES}")
    cases = []
    names = list(axes)
    for combo in itertools.product(*(axes[k] for k in names)):
        labels = dict(zip(names, combo))
        try:
            scenario = set_dotted(base, labels)
        except ValidationError as exc:
            raise ValidationError(f"axes.{exc.field}", str(exc).split(": ", 1)[1]) from None
        for s in range(n_seeds):
            seeded = set_dotted(scenario, {"simulation.seed": base["simulation"]["seed"] + s})
            try:
                resolved = load_scenario(seeded)
            except ValidationError as exc:
                raise ValidationError(exc.field, f"{str(exc).split(': ', 1)[1]} (in the case {labels})") from None
            cases.append(Case(case_id(resolved), {**labels, "seed": resolved["simulation"]["seed"]}, resolved))
    return base, cases
