"""``mmbc reproduce generalization``: the estimators on random moves and payloads no one tuned them for.

N scenarios are drawn from a seed (:func:`draw_scenarios`): a rest-to-rest quintic move between
two poses drawn uniformly inside the joint limits (10 deg margin), 1-2 s long, followed by a
0.5 s hold; a payload of 0-5 kg; one third static, one third dropping to a lower mass drawn
uniformly, one third picking up a higher one, at a time drawn uniformly over the middle 70 %
of the move; a noise seed.  The start pose is continuous, so where it falls inside an
encoder count is uniform too.  A draw whose inverse dynamics exceed a torque limit with its
heaviest payload is drawn again.  MMBC always starts from a_hat = 0.

Every draw runs the SMBC with a_hat = 0 and the informed SMBC (the references), each
estimator variant of :data:`VARIANTS` and the comparators, through the sweep machinery
(one case per draw and group of controllers, resumable, on a process pool).  The measures:

* lock time (static cases): the first time after which |a_hat - a| <= 0.3 kg to the end;
* follow time (drops and pick-ups): the same, measured from the change;
* recovery = (RMS_smbc0 - RMS) / (RMS_smbc0 - RMS_informed), joint 2 and all joints
  (summed squares), over draws where the SMBC(a_hat = 0) is worse than the informed SMBC
  by at least 0.01 deg (a payload too light to matter has no recovery to measure);
* the RMS ratio to the informed SMBC, joint 2;
* the hold phase's mean |a_hat - a| and mean a_hat - a (kg).

Defaults are chosen on :data:`TRAIN_SEED` and reported on :data:`TEST_SEED` (the default).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from mmbc_casadi.config.scenario import load_scenario
from mmbc_casadi.config.sweep import Case, case_id
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.files import write_atomic
from mmbc_casadi.loop.closed_loop import check_torque_feasible
from mmbc_casadi.model import Model
from mmbc_casadi.sim.trajectory import Trajectory
from mmbc_casadi.studies import figures
from mmbc_casadi.studies.sweeps import load_results, run_sweep

TRAIN_SEED = 1
"""The seed the defaults were chosen on."""

TEST_SEED = 2
"""The seed the README reports (the study's default)."""

DEFAULT_CASES = 300
HOLD_S = 0.5
LIMIT_MARGIN_DEG = 10.0
RECOVERY_MIN_GAP_DEG = 0.01
LOCK_TARGET_S = 0.4
FOLLOW_TARGET_S = 0.3
JOINT = 1  # joint 2

REFERENCES = ("smbc", "smbc-informed")
COMPARATORS = ("akf", "imm", "slotine-li")

VARIANTS: dict[str, dict[str, Any]] = {
    "mmbc": {},
    "paper-literal": {"estimator.reading": "incremental", "estimator.direction": "paper",
                      "estimator.forcing": False, "estimator.model_payload": "hypothesis",
                      "estimator.estimate": "mean"},
}
"""Estimator variants, by name: scenario overrides of the ``estimator`` table."""


def draw_scenarios(seed: int, n: int, model: Model) -> list[dict[str, Any]]:
    """``n`` random scenarios (as override mappings), the same for the same seed.

    Parameters
    ----------
    seed : int
        The draw's seed.
    n : int
        How many.
    model : Model
        The arm (joint limits, and the torque check of each draw).

    Returns
    -------
    list of dict
        Dotted-name overrides of the default scenario, each feasible.
    """
    lim = np.degrees(model.params.joint_limits)
    lo, hi = lim[:, 0] + LIMIT_MARGIN_DEG, lim[:, 1] - LIMIT_MARGIN_DEG
    rng = np.random.default_rng(seed)
    out: list[dict[str, Any]] = []
    while len(out) < n:
        kind = len(out) % 3  # 0 static, 1 drop, 2 pick-up
        start, end = rng.uniform(lo, hi), rng.uniform(lo, hi)
        move = float(rng.uniform(1.0, 2.0))
        mass = float(rng.uniform(0.0, 5.0))
        events = []
        if kind:
            new = float(rng.uniform(0.0, mass) if kind == 1 else rng.uniform(mass, 5.0))
            events = [{"time_s": round(float(rng.uniform(0.15, 0.85)) * move, 4), "mass_kg": new}]
        over = {"trajectory.start_deg": start.tolist(), "trajectory.end_deg": end.tolist(),
                "trajectory.duration_s": move, "simulation.duration_s": round(move + HOLD_S, 6),
                "simulation.seed": int(rng.integers(1_000_000)), "payload.mass_kg": mass, "payload.events": events,
                "controller.initial_estimate_kg": 0.0, "controller.fixed_estimate_kg": 0.0}
        if _feasible(over, model):
            out.append(over)
    return out


def _feasible(over: Mapping[str, Any], model: Model) -> bool:
    try:
        sc = load_scenario(overrides=over)
        dt = 1.0 / sc["simulation"]["sample_rate_hz"]
        t = np.arange(round(sc["simulation"]["duration_s"] / dt) + 1) * dt
        tr = sc["trajectory"]
        traj = Trajectory(np.radians(tr["start_deg"]), np.radians(tr["end_deg"]), tr["duration_s"], tr["profile"])
        check_torque_feasible(model, _typed(sc), t, *traj.table(t))
    except ValidationError:
        return False
    return True


def _typed(sc: dict) -> Any:
    from mmbc_casadi.config.scenario import parse_scenario

    return parse_scenario(sc)


def cases_of(draws: list[dict[str, Any]]) -> list[Case]:
    """One case per draw and group: the references and the comparators together, each variant alone."""
    groups = {"references": (list(REFERENCES) + list(COMPARATORS), {}),
              **{name: (["mmbc"], over) for name, over in VARIANTS.items()}}
    cases = []
    for i, draw in enumerate(draws):
        for group, (controllers, over) in groups.items():
            sc = load_scenario(overrides={**draw, **over, "controller.controllers": controllers})
            cases.append(Case(case_id(sc), {"draw": i, "group": group}, sc))
    return cases


def _rms_all(m: dict) -> float:
    return math.sqrt(sum(j["rms_error_deg"] ** 2 for j in m["joints"]))


def measures(results: list[tuple[Case, dict]], draws: list[dict[str, Any]]) -> dict[str, dict[str, list]]:
    """Per estimator (variant or comparator): each measure's values over the draws (None where undefined)."""
    by_draw: dict[int, dict[str, dict]] = {}
    for case, metrics in results:
        group = case.labels["group"]
        for name, m in metrics["controllers"].items():
            key = group if group in VARIANTS else name
            by_draw.setdefault(case.labels["draw"], {})[key] = m
    names = [*VARIANTS, *COMPARATORS]
    out: dict[str, dict[str, list]] = {n: {k: [] for k in ("lock_s", "follow_s", "kind", "recovery_j2",
                                                         "recovery_all", "rms_ratio_j2", "hold_abs_kg",
                                                         "hold_bias_kg")} for n in names}
    for i, draw in enumerate(draws):
        ms = by_draw[i]
        smbc, informed = ms["smbc"], ms["smbc-informed"]
        gap_j2 = smbc["joints"][JOINT]["rms_error_deg"] - informed["joints"][JOINT]["rms_error_deg"]
        gap_all = _rms_all(smbc) - _rms_all(informed)
        static = not draw["payload.events"]
        for name in names:
            m, row = ms[name], out[name]
            est = m["payload_estimate_kg"]
            drop = not static and draw["payload.events"][0]["mass_kg"] < draw["payload.mass_kg"]
            row["kind"].append("static" if static else "drop" if drop else "pick-up")
            row["lock_s"].append(est["lock_time_s"] if static else None)
            row["follow_s"].append(None if static else m["events"][0]["recovery_time_s"])
            j2 = m["joints"][JOINT]["rms_error_deg"]
            row["recovery_j2"].append((smbc["joints"][JOINT]["rms_error_deg"] - j2) / gap_j2
                                      if gap_j2 >= RECOVERY_MIN_GAP_DEG else None)
            row["recovery_all"].append((_rms_all(smbc) - _rms_all(m)) / gap_all
                                       if gap_all >= RECOVERY_MIN_GAP_DEG else None)
            row["rms_ratio_j2"].append(j2 / informed["joints"][JOINT]["rms_error_deg"])
            row["hold_abs_kg"].append(est["hold_abs_error_kg"])
            row["hold_bias_kg"].append(est["hold_bias_kg"])
    return out


def distribution(values: list) -> dict[str, float | int | None]:
    """Median, 10th and 90th percentiles and count of the values that are not None."""
    v = np.array([x for x in values if x is not None], dtype=float)
    if not len(v):
        return {"n": 0, "p10": None, "median": None, "p90": None}
    return {"n": len(v), "p10": float(np.percentile(v, 10)), "median": float(np.median(v)),
            "p90": float(np.percentile(v, 90))}


def summarize(per: dict[str, dict[str, list]]) -> dict[str, dict[str, Any]]:
    """The study's numbers per estimator: shares within the targets and the distributions."""
    out = {}
    for name, row in per.items():
        static = [v for v, k in zip(row["lock_s"], row["kind"]) if k == "static"]
        changes = [v for v, k in zip(row["follow_s"], row["kind"]) if k != "static"]
        out[name] = {
            "lock_within_0_4_s": _share(static, LOCK_TARGET_S), "follow_within_0_3_s": _share(changes, FOLLOW_TARGET_S),
            **{f"follow_{kind}_within_0_3_s": _share([v for v, k in zip(row["follow_s"], row["kind"]) if k == kind],
                                                     FOLLOW_TARGET_S) for kind in ("drop", "pick-up")},
            **{key: distribution(row[key]) for key in ("lock_s", "follow_s", "recovery_j2", "recovery_all",
                                                       "rms_ratio_j2", "hold_abs_kg", "hold_bias_kg")},
        }
    return out


def _share(values: list, limit: float) -> dict[str, float | int]:
    ok = sum(1 for v in values if v is not None and v <= limit)
    return {"share": ok / len(values) if values else float("nan"), "n": len(values),
            "never": sum(1 for v in values if v is None)}


def run(out: Path, model: Model, seed: int = TEST_SEED, n: int = DEFAULT_CASES, workers: int | None = None,
        progress: bool = True) -> dict[str, Any]:
    """Draw, run and summarize; write ``out/summary.json``, the CDF figure, and return the summary.

    Parameters
    ----------
    out : Path
        The study's folder (its ``cases/`` resume).
    model : Model
        The PUMA-560.
    seed : int
        The draw's seed.
    n : int
        Scenarios drawn.
    workers : int, optional
        Processes (default: the machine's cores).
    progress : bool
        Show a progress bar.

    Returns
    -------
    dict
        ``{"seed", "cases", "estimators": summarize(...)}``.
    """
    out = Path(out)
    draws = draw_scenarios(seed, n, model)
    cases = cases_of(draws)
    workers = workers or os.cpu_count() or 1
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            outcome = run_sweep(cases, out, pool, progress=progress)
    else:
        outcome = run_sweep(cases, out, None, progress=progress)
    if outcome["failed"]:
        first = next(iter(outcome["failed"].items()))
        raise RuntimeError(f"{len(outcome['failed'])} generalization cases failed, e.g. {first[0]}: {first[1]}")
    per = measures(load_results(out, cases), draws)
    summary = {"seed": seed, "cases": n, "estimators": summarize(per)}
    write_atomic(out / "summary.json", (json.dumps(summary, indent=2) + "\n").encode())
    cdf_figure(per, out / "cdf", f"{n} random scenarios, seed {seed}")
    return summary


_STYLE = {"mmbc": ("tab:blue", "-"), "paper-literal": ("tab:gray", "--"), "akf": ("tab:green", ":"),
          "imm": ("tab:purple", "-."), "slotine-li": ("tab:orange", (0, (5, 1, 1, 1)))}

CDF_PANELS = (("lock_s", "lock time, static cases (s)", LOCK_TARGET_S),
              ("follow_s", "time to follow a change (s)", FOLLOW_TARGET_S),
              ("recovery_j2", "recovery, joint 2", None),
              ("hold_abs_kg", "hold phase: mean |â − a| (kg)", None))


def cdf_figure(per: dict[str, dict[str, list]], stem: Path, title: str) -> list[Path]:
    """Empirical CDFs of the four measures, one line per estimator; never-locked runs at the right edge."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    for ax, (key, label, target) in zip(axes, CDF_PANELS):
        for name, row in per.items():
            values = [v for v, k in zip(row[key], row["kind"]) if (k == "static") == (key == "lock_s")] \
                if key in ("lock_s", "follow_s") else row[key]
            finite = np.sort([v for v in values if v is not None])
            if not len(values):
                continue
            y = np.arange(1, len(finite) + 1) / len(values)  # never-locked runs keep the curve below 1
            color, ls = _STYLE.get(name, (None, "-"))
            ax.step(finite, y, where="post", label=name, color=color, linestyle=ls)
        if target is not None:
            ax.axvline(target, color="0.4", linewidth=0.8, linestyle=":")
        ax.set_xlabel(label)
        ax.set_ylim(0, 1.02)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("fraction of cases")
    axes[2].set_xlim(left=min(0.0, axes[2].get_xlim()[0]))
    axes[-1].legend(fontsize=8, loc="lower right")
    fig.suptitle(title)
    fig.tight_layout()
    return figures.save(fig, stem)
