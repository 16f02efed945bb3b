"""``mmbc reproduce generalization``: the estimators on random moves and payloads no one tuned them for.

N scenarios of one arm (``--arm``: :data:`ARMS`) are drawn from a seed (:func:`draw_scenarios`): a
rest-to-rest quintic move between two poses drawn uniformly inside the joint limits (10 deg margin),
1-2 s long, followed by a 0.5 s hold; a payload from 0 to the arm's rated payload
(``payload.rated_kg``: 5 kg on the PUMA-560 and the UR5, 3 kg on the Panda); one third static, one
third dropping to a lower mass drawn uniformly, one third picking up a higher one, at a time drawn
uniformly over the middle 70 % of the move; a noise seed.  The start pose is continuous, so where it
falls inside an encoder count is uniform too.  A draw whose desired speed exceeds a joint's speed
limit (a URDF's ``<limit velocity>``; the PUMA-560's file gives none), or whose inverse dynamics
exceed a torque limit with its heaviest payload, is drawn again.  MMBC always starts from a_hat = 0,
with the arm's default bank (0, rated/2, rated).

Every draw runs the SMBC with a_hat = 0 and the informed SMBC (the references), each
estimator variant of the arm (:data:`VARIANTS` on the PUMA-560, :data:`ARM_VARIANTS` of them on
the others) and the comparators, through the sweep machinery
(one case per draw and group of controllers, resumable, on a process pool).  The measures:

* lock time (static cases): the first time after which |a_hat - a| <= 0.3 kg to the end;
* follow time (drops and pick-ups): the same, measured from the change;
* recovery = (RMS_smbc0 - RMS) / (RMS_smbc0 - RMS_informed), joint 2 and all joints
  (summed squares), over draws where the SMBC(a_hat = 0) is worse than the informed SMBC
  by at least 0.01 deg (a payload too light to matter has no recovery to measure);
* the RMS ratio to the informed SMBC, joint 2;
* the hold phase's mean |a_hat - a| and mean a_hat - a (kg).

Defaults are chosen on :data:`TRAIN_SEED` and reported on :data:`TEST_SEED` (the default), on every arm.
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

from mmbc_casadi.config.scenario import load_scenario, parse_scenario
from mmbc_casadi.config.sweep import Case, case_id
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.files import write_atomic
from mmbc_casadi.loop.closed_loop import check_torque_feasible, desired_motion
from mmbc_casadi.loop.plotting import style as style_of
from mmbc_casadi.model import Model
from mmbc_casadi.sim.trajectory import Trajectory
from mmbc_casadi.studies import GENERALIZATION_ARMS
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

PREVIOUS_DEFAULT: dict[str, Any] = {
    "estimator.filter_model": "closed-loop", "estimator.estimate": "interpolated", "estimator.process_noise": 0.5,
    "estimator.start_covariance": "zero"}
"""The estimator's defaults before this study (chosen on the paper's figures 2-4)."""

ISSUE_12_WINDOWS_S = (0.02, 0.05, 0.1, 0.2, 0.4)
ISSUE_12_ESTIMATOR: dict[str, Any] = {"estimator.filter_model": "torque", "estimator.restart_memory_s": 0.0,
                                      "estimator.window_memories_s": list(ISSUE_12_WINDOWS_S)}
"""The estimator this study first chose (issue 12): the torque model with F' at the measured state and the desired
torque held over the period, no restart on a detected change, the windows' memories from 0.02 s."""

VARIANTS: dict[str, dict[str, Any]] = {
    "mmbc": {},
    "mmbc, no restart": {"estimator.restart_memory_s": 0.0},
    "mmbc, restart on any inconsistency": {"estimator.restart_memory_s": 0.4},
    "mmbc, windows from 0.02 s": {"estimator.window_memories_s": list(ISSUE_12_WINDOWS_S)},
    "mmbc, issue-12 torque model": {"estimator.filter_model": "torque"},
    "issue-12 estimator": ISSUE_12_ESTIMATOR,
    "mmbc, closed-loop model": {"estimator.filter_model": "closed-loop", "estimator.process_noise": 0.5},
    "mmbc, interpolated estimate": {"estimator.estimate": "interpolated"},
    "previous default": PREVIOUS_DEFAULT,
    "paper-literal": {"estimator.reading": "incremental", "estimator.direction": "paper",
                      "estimator.forcing": False, "estimator.model_payload": "hypothesis",
                      "estimator.estimate": "mean", "estimator.filter_model": "closed-loop",
                      "estimator.process_noise": 0.5, "estimator.start_covariance": "zero"},
}
"""Estimator variants, by name: scenario overrides of the ``estimator`` table."""


ARMS = GENERALIZATION_ARMS
"""The arms of ``mmbc reproduce generalization --arm``: the PUMA-560 (the default) and the two URDF arms."""

ARM_VARIANTS = ("mmbc", "previous default")
"""The variants the arms other than the PUMA-560 run: the default estimator and the one before this study (the
PUMA-560 runs all of :data:`VARIANTS`).  Fewer variants keep the three-arm study within its time."""

ARM_CASES = {"puma560": DEFAULT_CASES, "ur5": 150, "panda": 150}
"""Scenarios drawn per arm by default."""

MAX_TRIES_PER_DRAW = 10_000
"""Draws tried per feasible scenario before the study gives up (the UR5 needs about 140, its speed limits)."""


def variants_of(model: Model) -> dict[str, dict[str, Any]]:
    """The estimator variants the study runs on ``model``'s arm (:data:`VARIANTS`, or :data:`ARM_VARIANTS` of it)."""
    if model.params.name == "puma560":
        return VARIANTS
    return {name: VARIANTS[name] for name in ARM_VARIANTS}


def draw_scenarios(seed: int, n: int, model: Model) -> list[dict[str, Any]]:
    """``n`` random scenarios (as override mappings), the same for the same seed and arm.

    Parameters
    ----------
    seed : int
        The draw's seed.
    n : int
        How many.
    model : Model
        The arm: its joint limits (deg), speed limits (rad/s), rated payload (kg), and the torque check of each
        draw.

    Returns
    -------
    list of dict
        Dotted-name overrides of the default scenario (``model`` names the arm), each feasible.
    """
    params = model.params
    lim = np.degrees(params.joint_limits)
    lo, hi = lim[:, 0] + LIMIT_MARGIN_DEG, lim[:, 1] - LIMIT_MARGIN_DEG
    rated = params.rated_payload_kg
    rng = np.random.default_rng(seed)
    out: list[dict[str, Any]] = []
    tries = 0
    while len(out) < n:
        tries += 1
        if tries > MAX_TRIES_PER_DRAW * (len(out) + 1):
            raise ValidationError("generalization", f"{params.name}: only {len(out)} feasible scenarios of {n} in "
                                  f"{tries - 1} draws (speed, torque or scenario checks)")
        kind = len(out) % 3  # 0 static, 1 drop, 2 pick-up
        start, end = rng.uniform(lo, hi), rng.uniform(lo, hi)
        move = float(rng.uniform(1.0, 2.0))
        mass = float(rng.uniform(0.0, rated))
        events = []
        if kind:
            new = float(rng.uniform(0.0, mass) if kind == 1 else rng.uniform(mass, rated))
            events = [{"time_s": round(float(rng.uniform(0.15, 0.85)) * move, 4), "mass_kg": new}]
        over = {"model": params.name, "trajectory.start_deg": start.tolist(), "trajectory.end_deg": end.tolist(),
                "trajectory.duration_s": move, "simulation.duration_s": round(move + HOLD_S, 6),
                "simulation.seed": int(rng.integers(1_000_000)), "payload.mass_kg": mass, "payload.events": events,
                "controller.initial_estimate_kg": 0.0, "controller.fixed_estimate_kg": 0.0}
        if _within_speed(start, end, move, params.array("velocity_limit_rad_s")) and _feasible(over, model):
            out.append(over)
    return out


def _within_speed(start_deg: np.ndarray, end_deg: np.ndarray, move_s: float, limit_rad_s: np.ndarray) -> bool:
    """Whether the rest-to-rest move from ``start_deg`` to ``end_deg`` in ``move_s`` keeps every joint's speed within
    its limit (rad/s; inf: none), checked before the scenario is built (most of a URDF arm's wide draws fail it)."""
    if not np.isfinite(limit_rad_s).any():
        return True
    move = Trajectory.rest_to_rest(np.radians(start_deg), np.radians(end_deg), move_s)
    _, qd, _ = move.table(np.array([move_s / 2]))  # a rest-to-rest profile is fastest at mid-move
    return bool(np.all(np.abs(qd[0]) <= limit_rad_s))


def _feasible(over: Mapping[str, Any], model: Model) -> bool:
    """Whether the scenario of ``over`` validates and its move stays within the torque limits."""
    try:
        sc = parse_scenario(overrides=over)
        t, desired = desired_motion(sc)
        check_torque_feasible(model, sc, t, *desired)
    except ValidationError:
        return False
    return True


def cases_of(draws: list[dict[str, Any]], variants: Mapping[str, dict[str, Any]] = VARIANTS) -> list[Case]:
    """One case per draw and group: the references and the comparators together, each of ``variants`` alone."""
    groups = {"references": (list(REFERENCES) + list(COMPARATORS), {}),
              **{name: (["mmbc"], over) for name, over in variants.items()}}
    base: dict[str, Any] = {}  # the defaults, resolved with each draw's arm
    cases = []
    for i, draw in enumerate(draws):
        for group, (controllers, over) in groups.items():
            overrides = {**draw, **over, "controller.controllers": controllers}
            sc = load_scenario(overrides=overrides)
            cases.append(Case(case_id(sc), {"draw": i, "group": group}, base, overrides))
    return cases


def _rms_all(m: dict) -> float:
    return math.sqrt(sum(j["rms_error_deg"] ** 2 for j in m["joints"]))


def measures(results: list[tuple[Case, dict]], draws: list[dict[str, Any]],
             variants: Mapping[str, dict[str, Any]] = VARIANTS) -> dict[str, dict[str, list]]:
    """Per estimator (one of ``variants`` or a comparator): each measure's values over the draws (None where
    undefined)."""
    by_draw: dict[int, dict[str, dict]] = {}
    for case, metrics in results:
        group = case.labels["group"]
        for name, m in metrics["controllers"].items():
            key = group if group in variants else name
            by_draw.setdefault(case.labels["draw"], {})[key] = m
    names = [*variants, *COMPARATORS]
    out: dict[str, dict[str, list]] = {n: {k: [] for k in ("lock_s", "follow_s", "kind", "recovery_j2",
                                                         "recovery_all", "rms_ratio_j2", "hold_abs_kg",
                                                         "hold_bias_kg")} for n in names}
    for i, draw in enumerate(draws):
        ms = by_draw[i]
        smbc, informed = ms["smbc"], ms["smbc-informed"]
        gap_j2 = smbc["joints"][JOINT]["rms_error_deg"] - informed["joints"][JOINT]["rms_error_deg"]
        smbc_all = _rms_all(smbc)
        gap_all = smbc_all - _rms_all(informed)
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
            row["recovery_all"].append((smbc_all - _rms_all(m)) / gap_all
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
        progress: bool = True, figure: bool = True) -> dict[str, Any]:
    """Draw, run and summarize; write ``out/summary.json``, the CDF figure ``out/generalization.png`` (and
    ``.svg``), and return the summary.

    Parameters
    ----------
    out : Path
        The study's folder (its ``cases/`` resume).
    model : Model
        The arm (:data:`ARMS`); it runs :func:`variants_of` it.
    seed : int
        The draw's seed.
    n : int
        Scenarios drawn.
    workers : int, optional
        Processes (default: the machine's cores).
    progress : bool
        Show a progress bar.
    figure : bool
        Draw the CDF figure (seconds); False writes the summary only.

    Returns
    -------
    dict
        ``{"arm", "seed", "cases", "estimators": summarize(...)}``.
    """
    out = Path(out)
    draws = draw_scenarios(seed, n, model)
    variants = variants_of(model)
    cases = cases_of(draws, variants)
    workers = workers or os.cpu_count() or 1
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            outcome = run_sweep(cases, out, pool, progress=progress)
    else:
        outcome = run_sweep(cases, out, None, progress=progress)
    if outcome["failed"]:
        first = next(iter(outcome["failed"].items()))
        raise RuntimeError(f"{len(outcome['failed'])} generalization cases failed, e.g. {first[0]}: {first[1]}")
    per = measures(load_results(out, cases), draws, variants)
    summary = {"arm": model.params.name, "seed": seed, "cases": n, "estimators": summarize(per)}
    write_atomic(out / "summary.json", (json.dumps(summary, indent=2) + "\n").encode())
    if figure:
        role = {TEST_SEED: " (the test seed)", TRAIN_SEED: " (the training seed)"}.get(seed, "")
        arm = "" if model.params.name == "puma560" else f"{model.params.name}: "
        cdf_figure(per, out / "generalization", f"{arm}{n} random scenarios, seed {seed}{role}")
    return summary


VARIANT_STYLE: dict[str, dict[str, Any]] = {
    "mmbc, no restart": {"color": "tab:cyan", "linestyle": "--"},
    "mmbc, restart on any inconsistency": {"color": "tab:green", "linestyle": "--"},
    "mmbc, windows from 0.02 s": {"color": "tab:orange", "linestyle": "--"},
    "mmbc, issue-12 torque model": {"color": "tab:purple", "linestyle": "--"},
    "issue-12 estimator": {"color": "tab:blue", "linestyle": ":"},
    "mmbc, closed-loop model": {"color": "tab:olive", "linestyle": "--"},
    "mmbc, interpolated estimate": {"color": "tab:pink", "linestyle": "--"},
    "previous default": {"color": "tab:brown", "linestyle": "-."},
    "paper-literal": {"color": "tab:gray", "linestyle": ":"}}
"""Lines of the estimator variants; the controllers keep the package's one style (:data:`plotting.STYLE`)."""

RECOVERY_FLOOR = -0.5
"""Recoveries below this are drawn at it (the left edge of the recovery panel)."""

CDF_PANELS = (("lock_s", "lock time, static cases (s)", LOCK_TARGET_S),
              ("follow_s", "time to follow a change (s)", FOLLOW_TARGET_S),
              ("recovery_j2", f"recovery, joint 2 (below {RECOVERY_FLOOR:g} drawn at it)", None),
              ("hold_abs_kg", "hold phase: mean |â − a| (kg, log scale)", None))


def cdf_figure(per: dict[str, dict[str, list]], stem: Path, title: str) -> list[Path]:
    """Empirical CDFs of the four measures, one line per estimator; never-locked runs at the right edge."""
    import matplotlib.pyplot as plt

    from mmbc_casadi.studies import figures

    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    for ax, (key, label, target) in zip(axes, CDF_PANELS):
        for name, row in per.items():
            values = [v for v, k in zip(row[key], row["kind"]) if (k == "static") == (key == "lock_s")] \
                if key in ("lock_s", "follow_s") else row[key]
            finite = np.sort([v for v in values if v is not None])
            if key == "recovery_j2":
                finite = np.maximum(finite, RECOVERY_FLOOR)
            if not len(values):
                continue
            # a lock or follow that never happened keeps the curve below 1; an undefined recovery is left out
            total = len(values) if key in ("lock_s", "follow_s") else len(finite)
            y = np.arange(1, len(finite) + 1) / max(total, 1)
            ax.step(finite, y, where="post", label=name, **VARIANT_STYLE.get(name, style_of(name)))
        if target is not None:
            ax.axvline(target, color="0.4", linewidth=0.8, linestyle=":")
        ax.set_xlabel(label)
        ax.set_ylim(0, 1.02)
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("fraction of cases")
    axes[2].set_xlim(RECOVERY_FLOOR - 0.05, 1.1)
    axes[3].set_xscale("log")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="center left", bbox_to_anchor=(1.0, 0.5))
    for ax in axes[:2]:
        ax.text(0.98, 0.02, "never: the curve ends below 1", transform=ax.transAxes, ha="right", va="bottom",
                fontsize=7, color="0.4")
    fig.suptitle(title)
    fig.tight_layout()
    return figures.save(fig, stem)


QUICK_CASES = 12
"""Draws of ``mmbc reproduce --quick``."""


def _pct(share: dict) -> str:
    return f"{100 * share['share']:.0f} % of {share['n']}" + (f" ({share['never']} never)" if share["never"] else "")


def _d(dist: dict, key: str, digits: int = 3) -> str:
    return "-" if dist[key] is None else f"{dist[key]:.{digits}f}"


def table(summary: dict[str, Any]) -> str:
    """The summary's Markdown table, one row per estimator."""
    lines = ["| estimator | static: lock ≤ 0.4 s | lock time median / p90 (s) | change: followed ≤ 0.3 s "
             "(drop / pick-up) | follow time median / p90 (s) | recovery j2 median / p10 | recovery all joints "
             "median / p10 | RMS / informed j2 median / p90 | hold: mean abs(â − a) median (kg) | hold: mean â − a "
             "median (kg) |", "|---" * 10 + "|"]
    for name, e in summary["estimators"].items():
        lines.append(
            f"| {name} | {_pct(e['lock_within_0_4_s'])} | {_d(e['lock_s'], 'median')} / {_d(e['lock_s'], 'p90')} | "
            f"{_pct(e['follow_within_0_3_s'])} ({100 * e['follow_drop_within_0_3_s']['share']:.0f} / "
            f"{100 * e['follow_pick-up_within_0_3_s']['share']:.0f} %) | {_d(e['follow_s'], 'median')} / "
            f"{_d(e['follow_s'], 'p90')} | {_d(e['recovery_j2'], 'median')} / {_d(e['recovery_j2'], 'p10')} | "
            f"{_d(e['recovery_all'], 'median')} / {_d(e['recovery_all'], 'p10')} | "
            f"{_d(e['rms_ratio_j2'], 'median', 2)} / {_d(e['rms_ratio_j2'], 'p90', 2)} | "
            f"{_d(e['hold_abs_kg'], 'median')} | {_d(e['hold_bias_kg'], 'median')} |")
    return "\n".join(lines)


def study_name(arm: str) -> str:
    """The study's name and folder for ``arm``: ``generalization`` on the PUMA-560, ``generalization-<arm>`` else."""
    return "generalization" if arm == "puma560" else f"generalization-{arm}"


def claims(summary: dict[str, Any]) -> list[Any]:
    """The targets, measured for the default estimator (``mmbc``)."""
    from mmbc_casadi.studies.outputs import Claim

    e = summary["estimators"]["mmbc"]
    arm = summary.get("arm", "puma560")
    where = f"{summary['cases']} random scenarios, seed {summary['seed']}"
    where = where if arm == "puma560" else f"{arm}, {where}"
    name = study_name(arm)
    lock, follow = e["lock_within_0_4_s"], e["follow_within_0_3_s"]
    rj2, rall, hold = e["recovery_j2"], e["recovery_all"], e["hold_abs_kg"]
    rec_ok = all(d["median"] is not None and d["median"] >= 0.95 and d["p10"] >= 0.85 for d in (rj2, rall))
    return [
        Claim(name, "(not a claim of the paper) a static payload is locked within 0.4 s in at least "
              "95 % of cases", f"{_pct(lock)} static cases ({where})", lock["share"] >= 0.95),
        Claim(name, "(not a claim of the paper) a payload change is followed within 0.3 s in at least "
              "90 % of cases, whatever the new mass", f"{_pct(follow)} changes; drops "
              f"{100 * e['follow_drop_within_0_3_s']['share']:.0f} %, pick-ups "
              f"{100 * e['follow_pick-up_within_0_3_s']['share']:.0f} % ({where})", follow["share"] >= 0.90),
        Claim(name, "(not a claim of the paper) recovery of the informed SMBC's tracking: median at "
              "least 0.95, 10th percentile at least 0.85", f"joint 2: median {_d(rj2, 'median')}, p10 "
              f"{_d(rj2, 'p10')}; all joints: median {_d(rall, 'median')}, p10 {_d(rall, 'p10')} ({where})", rec_ok),
        Claim(name, "(not a claim of the paper) hold-phase abs(â − a) has a median of 0.1 kg or less",
              f"median {_d(hold, 'median')} kg ({where})", hold["median"] is not None and hold["median"] <= 0.1),
    ]


RATES_HZ = (142.0, 500.0)


def informed_table(model: Model, seeds: int) -> str:
    """When MMBC beats the informed SMBC: figure 2's case at two sample rates, the default estimator and the
    previous one; MMBC's joint-2 RMS over the informed SMBC's and the estimate's mean bias during the move."""
    from mmbc_casadi.config.scenario import parse_scenario, scenario_file
    from mmbc_casadi.loop.closed_loop import simulate

    lines = ["| estimator | sample rate (Hz) | MMBC / informed SMBC, joint-2 RMS, mean (worst) | mean â − a from 0.2 s "
             "to the end of the move (kg) |", "|---|---|---|---|"]
    for name, over in (("mmbc", {}), ("previous default", PREVIOUS_DEFAULT)):
        for rate in RATES_HZ:
            ratios, bias = [], []
            for s in range(seeds):
                sc = parse_scenario(scenario_file("fig2.toml"), overrides={
                    **over, "simulation.sample_rate_hz": rate, "simulation.seed": s,
                    "controller.controllers": ["mmbc", "smbc-informed"]})
                r = simulate(sc, model=model)
                m = r.metrics()["controllers"]
                ratios.append(m["mmbc"]["joints"][JOINT]["rms_error_deg"]
                              / m["smbc-informed"]["joints"][JOINT]["rms_error_deg"])
                run = r.runs["mmbc"]
                move = (run.t >= 0.2) & (run.t <= sc.trajectory.duration_s)
                bias.append(float(np.mean(run.payload_estimate[move] - run.payload_true[move])))
            lines.append(f"| {name} | {rate:g} | {np.mean(ratios):.2f} ({np.max(ratios):.2f}) | "
                         f"{np.mean(bias):+.3f} |")
    return "\n".join(lines)


def study(out: Path, model: Model, seeds: int, quick: bool, progress: bool, seed: int = TEST_SEED,
          n: int | None = None) -> Any:
    """``mmbc reproduce generalization [--arm NAME]``: :func:`run` on ``model``'s arm, its table, claims and
    ``summary.md`` (``n`` scenarios, default :data:`ARM_CASES` of the arm; the PUMA-560's adds figure 2's
    comparison with the informed SMBC)."""
    from mmbc_casadi.studies.outputs import StudyOutput

    arm = model.params.name
    n = ARM_CASES.get(arm, DEFAULT_CASES) if n is None else n
    n = min(n, QUICK_CASES) if quick else n
    summary = run(out, model, seed=seed, n=n, progress=progress)
    text = table(summary)
    found = claims(summary)
    chosen = (f"defaults chosen on seed {TRAIN_SEED}" if arm == "puma560" else
              f"payloads 0-{model.params.rated_payload_kg:g} kg, its rated payload; the defaults were chosen on the "
              f"PUMA-560's seed {TRAIN_SEED}, none on this arm")
    intro = (f"{n} random scenarios drawn from seed {seed} ({chosen}); the draw "
             "and the measures are described in `mmbc_casadi/studies/generalization.py`.  Lock and follow times: the "
             "first time after which abs(â − a) ≤ 0.3 kg to the end of the run (from t = 0, or from the change).")
    title = "" if arm == "puma560" else f" on the {arm}"
    lines = [f"# Generalization{title}: {n} random moves and payloads", "", intro, "", text, "",
             "| paper's claim | measured | holds |", "|---|---|---|"]
    lines += [f"| {c.paper} | {c.measured} | {'yes' if c.holds else 'no'} |" for c in found]
    if arm == "puma560":
        lines += ["", "## When MMBC beats the informed SMBC", "",
                  f"Figure 2's case (2.3 kg, {1 if quick else seeds} noise seeds):", "",
                  informed_table(model, 1 if quick else seeds)]
    write_atomic(out / "summary.md", ("\n".join(lines) + "\n").encode())
    files = [out / "summary.md", out / "summary.json", out / "generalization.png", out / "generalization.svg"]
    return StudyOutput(study_name(arm), text, found, files)
