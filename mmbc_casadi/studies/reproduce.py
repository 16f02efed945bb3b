"""The paper's section-3.2 studies: ``mmbc reproduce [fig2|fig3|fig4|trajectories|all]``.

Each study is built on shipped scenario or sweep files (``mmbc_casadi/config/scenarios``), writes
``DIR/<study>/`` (PNG and SVG figures, the data behind them as JSON/CSV, ``summary.md``) and
returns the measured counterpart of each of the paper's claims.  The tables are computed from
metrics dicts (a :class:`Result`'s, or a sweep case's ``metrics.json`` through
:func:`sweeps.load_results`); the figure-3 ensemble's time series are its cases'
``timeseries.csv``, read by :func:`sweeps.read_timeseries`.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mmbc_casadi.config.scenario import load_scenario, parse_scenario, scenario_file, set_dotted
from mmbc_casadi.config.sweep import Case, load_sweep
from mmbc_casadi.errors import SimulationError
from mmbc_casadi.files import write_atomic
from mmbc_casadi.loop.closed_loop import LOCK_TOLERANCE_KG, BankRangeWarning, Result, simulate
from mmbc_casadi.model import Model, load_model
from mmbc_casadi.studies import STUDIES, figures, generalization
from mmbc_casadi.studies.outputs import Claim, StudyOutput
from mmbc_casadi.studies.progress import bar as tqdm
from mmbc_casadi.studies.sweeps import CASES_DIR, TIMESERIES_CSV, case_folder, load_results, read_timeseries, run_sweep

ESTIMATOR_VARIANTS: dict[str, dict] = {
    "default": {},
    "eq. 15 mean": {"estimator.estimate": "mean"},
    "eq. 15 mean, F and G at a_j": {"estimator.estimate": "mean", "estimator.model_payload": "hypothesis"},
    "eq. 15 mean, F and G at a_j, no forcing": {"estimator.estimate": "mean", "estimator.model_payload": "hypothesis",
                                                "estimator.forcing": False},
    "paper-literal (eq. 16, f = joint-2 residual of the 2.5 kg filter)": {
        "estimator.reading": "incremental", "estimator.direction": "paper", "estimator.forcing": False,
        "estimator.model_payload": "hypothesis", "estimator.estimate": "mean"},
    "eq. 16 with forcing, f = score": {
        "estimator.reading": "incremental", "estimator.direction": "score", "estimator.forcing": True,
        "estimator.model_payload": "hypothesis", "estimator.estimate": "mean"},
}
JOINT = 1  # joint 2, the paper's figures


def _write_data(out: Path, name: str, data: Any) -> Path:
    """``out/<name>.json``: the numbers behind a study's figure and tables."""
    path = out / f"{name}.json"
    write_atomic(path, (json.dumps(data, indent=2) + "\n").encode())
    return path


def _fmt(v: float | None, unit: str = "", digits: int = 3) -> str:
    return "never" if v is None else f"{v:.{digits}f}{unit}"


def _j2(metrics: dict, controller: str, key: str) -> float:
    return metrics["controllers"][controller]["joints"][JOINT][key]


def _seeded(scenario: dict, seeds: int) -> list[dict]:
    base = scenario["simulation"]["seed"]
    return [load_scenario(set_dotted(scenario, {"simulation.seed": base + s})) for s in range(seeds)]


def _summary(out: Path, title: str, intro: str, table: str, claims: list[Claim]) -> Path:
    lines = [f"# {title}", "", intro, "", table, "", "| paper's claim | measured | holds |", "|---|---|---|"]
    lines += [f"| {c.paper} | {c.measured} | {'yes' if c.holds else 'no'} |" for c in claims]
    path = out / "summary.md"
    write_atomic(path, ("\n".join(lines) + "\n").encode())
    return path


def _controller_table(metrics: list[dict]) -> str:
    """Mean (over runs' metrics) RMS, peak and final error of every joint for each controller."""
    names = list(metrics[0]["controllers"])
    lines = ["| controller | joint | RMS error (deg) | peak error (deg) | final error (deg) |", "|---|---|---|---|---|"]
    for name in names:
        for j in range(len(metrics[0]["controllers"][name]["joints"])):
            vals = np.array([[m["controllers"][name]["joints"][j][k] for k in
                              ("rms_error_deg", "peak_abs_error_deg", "final_error_deg")] for m in metrics])
            mean = vals.mean(axis=0)
            lines.append(f"| {name} | {j + 1} | {mean[0]:.4f} | {mean[1]:.4f} | {mean[2]:+.4f} |")
    return "\n".join(lines)


def _seeded_study(name: str, out: Path, model: Model, seeds: int, quick: bool, progress: bool,
                  title: str, zoom: tuple[str, ...] = (),
                  figure: Path | None = None) -> tuple[list[dict], list[Result], list[Path]]:
    """Run ``<name>.toml`` over the seeds; write every run (the first in ``out``, the others in
    ``out/seeds/seed-<s>``) and the first run's figure (``figure``, default ``out/<name>``); return
    (scenarios, results, files)."""
    base = load_scenario(scenario_file(f"{name}.toml"))
    scenarios = _seeded(base, 1 if quick else seeds)
    results = [simulate(s, model=model) for s in tqdm(scenarios, desc=name, disable=not progress, leave=False)]
    files = results[0].write(out, replace=True)  # the study's folder, rewritten as a whole
    for s, r in zip(scenarios[1:], results[1:]):
        files += r.write(out / "seeds" / f"seed-{s['simulation']['seed']}", replace=True)
    files += figures.tracking_figure(results[0], f"{title} (seed {scenarios[0]['simulation']['seed']})",
                                     figure or out / name, zoom=zoom)
    return scenarios, results, files


def fig2(out: Path, model: Model, seeds: int, quick: bool, progress: bool) -> StudyOutput:
    scenarios, results, files = _seeded_study("fig2", out, model, seeds, quick, progress,
                                                 "Figure 2: trajectory 1, 2.3 kg payload, MMBC starts at â = 0",
                                                 zoom=("mmbc", "smbc-informed"))
    ms = [r.metrics() for r in results]
    rms = np.array([[_j2(m, c, "rms_error_deg") for c in ("mmbc", "smbc-informed", "smbc")] for m in ms])
    peak = np.array([[_j2(m, c, "peak_abs_error_deg") for c in ("mmbc", "smbc-informed")] for m in ms])
    final = np.array([[abs(_j2(m, c, "final_error_deg")) for c in ("mmbc", "smbc-informed")] for m in ms])
    locks = [m["controllers"]["mmbc"]["payload_estimate_kg"]["lock_time_s"] for m in ms]
    worst_lock = None if any(x is None for x in locks) else max(locks)
    r_inf, r_smbc = rms[:, 0] / rms[:, 1], rms[:, 0] / rms[:, 2]
    n = len(ms)
    claims = [
        Claim("fig2", "the Δ-MMAE locked onto a payload estimate by 0.4 seconds",
              f"estimate within {LOCK_TOLERANCE_KG} kg of 2.3 kg from {_fmt(worst_lock, ' s')} on "
              f"(worst of {n} seeds)", worst_lock is not None and worst_lock <= 0.4),
        Claim("fig2", "peak tracking and final position errors of the MMBC very close to the informed SMBC",
              f"joint-2 peak {peak[:, 0].mean():.4f} vs {peak[:, 1].mean():.4f} deg, final abs "
              f"{final[:, 0].mean():.4f} vs {final[:, 1].mean():.4f} deg (mean of {n} seeds)",
              bool(np.all(peak[:, 0] <= 1.5 * peak[:, 1]) and np.all(final[:, 0] <= final[:, 1] + 0.01))),
        Claim("fig2", "a significant improvement over the SMBC without payload information",
              f"joint-2 RMS: MMBC / SMBC(â = 0) = {r_smbc.mean():.3f} (worst {r_smbc.max():.3f}); "
              f"MMBC / informed = {r_inf.mean():.2f} (worst {r_inf.max():.2f})",
              bool(np.all(r_smbc <= 0.3) and np.all(r_inf <= 1.5))),
    ]
    table = _controller_table(ms)
    files.append(_summary(out, "Figure 2: trajectory 1 with a 2.3 kg payload",
                          f"`mmbc reproduce fig2`: {n} seed(s) from {scenarios[0]['simulation']['seed']}; the figure "
                          "shows the first.  Errors e = q_d − q; means over seeds.", table, claims))
    return StudyOutput("fig2", table, claims, files)


def _ensemble(name: str, sweep_file: str, out: Path, seeds: int, quick: bool,
              progress: bool) -> list[tuple[Case, dict]]:
    """Run a shipped sweep file into ``out``; (case, its metrics.json) of every case, in sweep order.

    Every case also writes its ``timeseries.csv`` (the study's per-run CSVs); a study that
    needs the time series reads them with :func:`sweeps.read_timeseries`.
    """
    import shutil

    _, cases = load_sweep(scenario_file(sweep_file), seeds=seeds, quick=quick)
    shutil.rmtree(out / CASES_DIR, ignore_errors=True)  # a study is recomputed, never resumed from old code
    outcome = run_sweep(cases, out, None, progress=progress, timeseries=True)
    if outcome["failed"]:
        raise SimulationError(f"{name}: {len(outcome['failed'])} case(s) failed, e.g. "
                              f"{next(iter(outcome['failed'].values()))}")
    return load_results(out, cases)


def fig3(out: Path, model: Model, seeds: int, quick: bool, progress: bool) -> StudyOutput:
    done = _ensemble("fig3", "fig3.toml", out, seeds, quick, progress)
    # the figure and the sigma claim need the error time series: the ones the sweep wrote
    series = [read_timeseries(case_folder(out, c) / TIMESERIES_CSV) for c, _ in done]
    error = f"e{JOINT + 1}_deg"
    t = series[0]["mmbc"]["t_s"]
    inf = np.array([s["smbc-informed"][error] for s in series])
    mm = np.array([s["mmbc"][error] for s in series])
    payloads = sorted({c.labels["payload.mass_kg"] for c, _ in done})
    n_seeds = len({c.labels["seed"] for c, _ in done})
    files = figures.ensemble_figure(t, inf, mm, f"Figure 3: trajectory 1 over the payload ensemble "
                                    f"({', '.join(f'{p:g}' for p in payloads)} kg × {n_seeds} seeds)", out / "fig3",
                                    sigma_over=f"all {len(done)} runs: {len(payloads)} payloads × {n_seeds} seeds")
    lines = ["| payload (kg) | " + " | ".join(f"{c} RMS / peak (deg)" for c in ("mmbc", "smbc-informed", "smbc"))
             + " | MMBC final â (kg) |", "|---|---|---|---|---|"]
    for p in payloads:
        ms = [m for c, m in done if c.labels["payload.mass_kg"] == p]
        cells = [f"{np.mean([_j2(m, c, 'rms_error_deg') for m in ms]):.4f} / "
                 f"{np.mean([_j2(m, c, 'peak_abs_error_deg') for m in ms]):.4f}"
                 for c in ("mmbc", "smbc-informed", "smbc")]
        a_final = np.mean([m["controllers"]["mmbc"]["payload_estimate_kg"]["final"] for m in ms])
        lines.append(f"| {p:g} | " + " | ".join(cells) + f" | {a_final:.3f} |")
    table = "\n".join(lines)
    gap, sigma = np.abs(mm.mean(axis=0) - inf.mean(axis=0)), mm.std(axis=0)
    within = gap <= sigma + 1e-12
    rms_m = np.sqrt((mm**2).mean(axis=1))
    rms_i = np.sqrt((inf**2).mean(axis=1))
    claims = [
        Claim("fig3", "MMBC error was always within one standard deviation (σ) of the ideal",
              f"abs(mean MMBC − mean informed) ≤ σ(MMBC) at {100 * within.mean():.1f} % of the {len(t)} samples; "
              f"largest gap {gap.max():.4f} deg where σ = {sigma[np.argmax(gap)]:.4f} deg", bool(within.all())),
        Claim("fig3", "the differences between the two algorithms were minimal (payload invariant tracking)",
              f"joint-2 RMS over the ensemble: MMBC {rms_m.mean():.4f} ± {rms_m.std():.4f} deg, informed "
              f"{rms_i.mean():.4f} ± {rms_i.std():.4f} deg", bool(abs(rms_m.mean() - rms_i.mean()) <= rms_m.std()
                                                                    + rms_i.std())),
    ]
    files.append(_summary(out, "Figure 3: payload ensemble", f"`mmbc reproduce fig3`: sweep `fig3.toml`, "
                          f"{len(done)} runs ({len(payloads)} payloads × {n_seeds} seeds); per-run JSON/CSV in "
                          "`cases/<case id>/`, listed in `index.json`.  Means over seeds.", table, claims))
    return StudyOutput("fig3", table, claims, files)


def fig4(out: Path, model: Model, seeds: int, quick: bool, progress: bool) -> StudyOutput:
    drop = load_scenario(scenario_file("fig4.toml"))["payload"]["events"][0]["time_s"]
    _, results, files = _seeded_study("fig4", out, model, seeds, quick, progress,
                                      f"Figure 4: trajectory 1, 2.3 kg dropped at {drop:g} s")
    acq, rec, ratio = [], [], []
    for r in results:
        run = r.runs["mmbc"]
        before = run.t < drop
        miss = np.abs(run.payload_estimate[before] - run.payload_true[before]) > LOCK_TOLERANCE_KG
        acq.append(None if miss[-1] else float(run.t[before][np.flatnonzero(miss)[-1] + 1]) if miss.any() else 0.0)
        rec.append(r.metrics()["controllers"]["mmbc"]["events"][0]["recovery_time_s"])
        m = r.metrics()
        ratio.append(_j2(m, "mmbc", "rms_error_deg") / _j2(m, "smbc-informed", "rms_error_deg"))
    worst_acq = None if None in acq else max(acq)  # type: ignore[type-var]
    worst_rec = None if None in rec else max(rec)  # type: ignore[type-var]
    claims = [Claim("fig4", "the MMBC rapidly adapted to both payload changes",
                    f"pick-up: within {LOCK_TOLERANCE_KG} kg from {_fmt(worst_acq, ' s')}; drop: within "
                    f"{LOCK_TOLERANCE_KG} kg {_fmt(worst_rec, ' s')} after it (worst of {len(results)} seeds)",
                    worst_acq is not None and worst_acq <= 0.4 and worst_rec is not None and worst_rec <= 0.3),
              Claim("fig4", "maintaining excellent tracking performance",
                    f"joint-2 RMS MMBC / informed = {np.mean(ratio):.2f} (worst {np.max(ratio):.2f})",
                    bool(np.max(ratio) <= 1.5))]
    table = _controller_table([r.metrics() for r in results])
    files.append(_summary(out, "Figure 4: payload dropped at 0.6 s", f"`mmbc reproduce fig4`: {len(results)} seed(s); "
                          "the figure shows the first.  Means over seeds.", table, claims))
    return StudyOutput("fig4", table, claims, files)


def _move_name(tr: dict) -> str:
    return (f"{tuple(int(v) for v in tr['start_deg'])} → {tuple(int(v) for v in tr['end_deg'])} "
            f"in {tr['duration_s']:g} s")


JOINT_NAMES = ("waist", "shoulder", "elbow")


def _moving(tr: dict) -> str:
    """Which joints a move turns: ``"waist"``, ``"shoulder and elbow"``, ``"all joints"``."""
    moving = [JOINT_NAMES[j] for j, (a, b) in enumerate(zip(tr["start_deg"], tr["end_deg"])) if a != b]
    return "all joints" if len(moving) == len(JOINT_NAMES) else " and ".join(moving)


def trajectories(out: Path, model: Model, seeds: int, quick: bool, progress: bool) -> StudyOutput:
    done = _ensemble("trajectories", "trajectories.toml", out, seeds, quick, progress)  # metrics only
    moves: dict[str, list[tuple[Case, dict]]] = {}
    for case, m in done:
        moves.setdefault(_move_name(case.labels["trajectory"]), []).append((case, m))
    lines = ["| move (deg, paper angles) | MMBC RMS j1 / j2 / j3 (deg) | informed RMS j1 / j2 / j3 (deg) "
             "| SMBC(â=0) RMS j2 (deg) | MMBC / informed, j2 (worst payload) |", "|---|---|---|---|---|"]
    worst = []
    names: list[str] = []
    series: dict[str, tuple[list[float], list[float]]] = {c: ([], []) for c in ("mmbc", "smbc-informed", "smbc")}
    for i, (move, runs) in enumerate(moves.items()):
        ms = [m for _, m in runs]

        def rms(c: str, j: int, ms: list = ms) -> float:
            return float(np.mean([m["controllers"][c]["joints"][j]["rms_error_deg"] for m in ms]))

        by_pay: dict[float, list[float]] = {}
        for case, m in runs:
            by_pay.setdefault(case.scenario["payload"]["mass_kg"], []).append(
                _j2(m, "mmbc", "rms_error_deg") / _j2(m, "smbc-informed", "rms_error_deg"))
        w = max(np.mean(v) for v in by_pay.values())
        worst.append(w)
        lines.append(f"| {i + 1}: {move} | " + " / ".join(f"{rms('mmbc', j):.4f}" for j in range(3)) + " | "
                     + " / ".join(f"{rms('smbc-informed', j):.4f}" for j in range(3))
                     + f" | {rms('smbc', JOINT):.4f} | {np.mean([np.mean(v) for v in by_pay.values()]):.2f} "
                     f"({w:.2f}) |")
        tr = runs[0][0].labels["trajectory"]
        names.append(f"move {i + 1}: {_moving(tr)}\n{tuple(int(v) for v in tr['start_deg'])} →\n"
                     f"{tuple(int(v) for v in tr['end_deg'])}, {tr['duration_s']:g} s")
        for c, (mean, sd) in series.items():
            v = [_j2(m, c, "rms_error_deg") for m in ms]
            mean.append(float(np.mean(v)))
            sd.append(float(np.std(v)))
    table = "\n".join(lines)
    sc0 = parse_scenario(done[0][0].scenario)
    n_runs = len(moves[next(iter(moves))])
    files = figures.bar_figure(names, series, "joint-2 RMS error (deg), log scale",
                               f"Trajectory dependence: joint-2 RMS error, mean ± σ over the {n_runs} runs of each "
                               "move (payloads × seeds)", out / "trajectories", sc0, log=True)
    files.append(_write_data(out, "trajectories", {"moves": names, "rms_j2_deg": {
        c: {"mean": m, "std": sd} for c, (m, sd) in series.items()}, "worst_payload_ratio": worst}))
    claims = [Claim("trajectories", "the dependence on payload was minimal, whatever the trajectory",
                    f"MMBC joint-2 RMS / informed SMBC's, worst payload of each move: "
                    f"{', '.join(f'{w:.2f}' for w in worst)}", bool(max(worst) <= 1.5))]
    files.append(_summary(out, "Trajectory dependence", f"`mmbc reproduce trajectories`: sweep `trajectories.toml`, "
                          f"{len(done)} runs.  RMS means over payloads and seeds.", table, claims))
    return StudyOutput("trajectories", table, claims, files)


def estimators(out: Path, model: Model, seeds: int, quick: bool, progress: bool) -> StudyOutput:
    """The estimator's design choices, each measured on the payload ensemble and the drop."""
    _, ensemble = load_sweep(scenario_file("fig3.toml"), seeds=min(seeds, 2), quick=quick)
    scenarios = [case.resolve() for case in ensemble]  # once: each variant overrides them
    drop = load_scenario(scenario_file("fig4.toml"))
    lines = ["| estimator variant | MMBC / informed joint-2 RMS, ensemble mean (worst) | lock time, 2.3 kg (s) "
             "| drop recovery (s) | final â error, ensemble mean abs (kg) |", "|---|---|---|---|---|"]
    rows = {}
    for name, ov in tqdm(ESTIMATOR_VARIANTS.items(), desc="estimators", disable=not progress, leave=False):
        ratios, a_err = [], []
        for sc in scenarios:
            m = simulate(sc.with_overrides(ov), model=model).metrics()
            ratios.append(_j2(m, "mmbc", "rms_error_deg") / _j2(m, "smbc-informed", "rms_error_deg"))
            a_err.append(abs(m["controllers"]["mmbc"]["payload_estimate_kg"]["final"] - sc.payload.mass_kg))
        f2 = simulate(parse_scenario(scenario_file("fig2.toml"), ov), model=model).metrics()
        f4 = simulate(parse_scenario(drop, ov), model=model).metrics()
        lock = f2["controllers"]["mmbc"]["payload_estimate_kg"]["lock_time_s"]
        rec = f4["controllers"]["mmbc"]["events"][0]["recovery_time_s"]
        rows[name] = (float(np.mean(ratios)), float(np.max(ratios)), lock, rec, float(np.mean(a_err)))
        lines.append(f"| {name} | {np.mean(ratios):.2f} ({np.max(ratios):.2f}) | {_fmt(lock)} | {_fmt(rec)} "
                     f"| {np.mean(a_err):.3f} |")
    table = "\n".join(lines)
    best = min(rows, key=lambda k: rows[k][0])
    claims = [Claim("estimators", "(not a claim of the paper) the default estimator is the best variant measured",
                    f"lowest ensemble-mean RMS ratio: {best} ({rows[best][0]:.2f})", best == "default")]
    n_seeds = len({c.labels['seed'] for c in ensemble})
    intro = (f"`mmbc reproduce estimators`: each variant overrides the default `[estimator]` table; ensemble = "
             f"`fig3.toml` with {n_seeds} seed(s) ({len(ensemble)} runs), lock time "
             "on `fig2.toml`, recovery on `fig4.toml`, seed 0.  Figure `estimators.png`, data `estimators.json`.")
    data = {name: {"overrides": ESTIMATOR_VARIANTS[name], "ratio": r[0], "worst": r[1], "lock_time_s": r[2],
                   "recovery_time_s": r[3], "final_estimate_error_kg": r[4]} for name, r in rows.items()}
    files = figures.variants_figure(data, f"Estimator variants: MMBC joint-2 RMS error over the informed SMBC's "
                                    f"({len(ensemble)} runs: 5 payloads × {n_seeds} seeds)", out / "estimators",
                                    "MMBC / informed SMBC joint-2 RMS error (log scale)")
    files += [_write_data(out, "estimators", data), _summary(out, "Estimator variants", intro, table, claims)]
    return StudyOutput("estimators", table, claims, files)


COMPARED = ("mmbc", "slotine-li", "akf", "imm", "smbc-informed")


def compare(out: Path, model: Model, seeds: int, quick: bool, progress: bool) -> StudyOutput:
    """MMBC against Slotine-Li adaptive control, an augmented-state Kalman filter and IMM."""
    every = {"controller.controllers": list(COMPARED)}
    f2 = simulate(parse_scenario(scenario_file("fig2.toml"), every), model=model)
    f4 = simulate(parse_scenario(scenario_file("fig4.toml"), every), model=model)
    files = f2.write(out / "fig2", replace=True) + f4.write(out / "fig4", replace=True)
    _, ensemble = load_sweep(scenario_file("fig3.toml"), seeds=min(seeds, 2), quick=quick)
    rms: dict[str, list[float]] = {c: [] for c in COMPARED}
    locks: dict[str, list[float | None]] = {c: [] for c in COMPARED}
    for case in tqdm(ensemble, desc="compare", disable=not progress, leave=False):
        m = simulate(case.resolve().with_overrides(every), model=model).metrics()["controllers"]
        for c in COMPARED:
            rms[c].append(m[c]["joints"][JOINT]["rms_error_deg"])
            locks[c].append(m[c]["payload_estimate_kg"]["lock_time_s"])
    m2, m4 = f2.metrics()["controllers"], f4.metrics()["controllers"]
    lines = ["| controller | fig. 2 joint-2 RMS / peak (deg) | fig. 2 lock (s) | fig. 4 joint-2 RMS (deg) "
             "| fig. 4 drop recovery (s) | ensemble joint-2 RMS, mean ± σ (deg) | ensemble: never locked |",
             "|---|---|---|---|---|---|---|"]
    for c in COMPARED:
        j2 = m2[c]["joints"][JOINT]
        lines.append(f"| {c} | {j2['rms_error_deg']:.4f} / {j2['peak_abs_error_deg']:.4f} "
                     f"| {_fmt(m2[c]['payload_estimate_kg']['lock_time_s'])} "
                     f"| {m4[c]['joints'][JOINT]['rms_error_deg']:.4f} "
                     f"| {_fmt(m4[c]['events'][0]['recovery_time_s'])} | {np.mean(rms[c]):.4f} ± {np.std(rms[c]):.4f} "
                     f"| {sum(x is None for x in locks[c])} of {len(locks[c])} |")
    table = "\n".join(lines)
    files += figures.compare_figure(f2, f4, COMPARED, out / "compare")
    best = min(COMPARED[:-1], key=lambda c: np.mean(rms[c]))
    claims = [Claim("compare", "Bayesian multiple-model adaptation beats Lyapunov-based adaptation on short motions",
                    f"ensemble joint-2 RMS: MMBC {np.mean(rms['mmbc']):.4f} deg, Slotine-Li "
                    f"{np.mean(rms['slotine-li']):.4f} deg; lowest of the adaptive four: {best}",
                    bool(np.mean(rms["mmbc"]) < np.mean(rms["slotine-li"])))]
    intro = ("`mmbc reproduce compare`: figure 2 and figure 4 with every controller (seed 0), and the `fig3.toml` "
             f"ensemble with {len({c.labels['seed'] for c in ensemble})} seed(s) ({len(ensemble)} runs).  Gains and "
             "noise strengths: the `[comparators]` defaults (see the README).")
    files.append(_summary(out, "MMBC against other adaptive schemes", intro, table, claims))
    return StudyOutput("compare", table, claims, files)


FUTURE_JOINTS = ([1, 2, 3], [2], [3], [1])
"""The single-joint study's variants: which joints feed the bank."""


def future(out: Path, model: Model, seeds: int, quick: bool, progress: bool) -> StudyOutput:
    """The paper's future work (section 3.3): a single-joint bank; bank size and spacing; mass and centroid."""
    fig2_sc, drop_sc = load_scenario(scenario_file("fig2.toml")), load_scenario(scenario_file("fig4.toml"))
    _, ensemble = load_sweep(scenario_file("fig3.toml"), seeds=min(seeds, 2), quick=quick)
    scenarios = [case.resolve() for case in ensemble]  # once: each measure overrides them

    def measure(over: dict) -> dict:
        ratio, err = [], []
        for sc in scenarios:
            with warnings.catch_warnings():  # small banks below the ensemble's payloads: what the study measures
                warnings.simplefilter("ignore", BankRangeWarning)
                m = simulate(sc.with_overrides(over), model=model).metrics()
            ratio.append(_j2(m, "mmbc", "rms_error_deg") / _j2(m, "smbc-informed", "rms_error_deg"))
            err.append(abs(m["controllers"]["mmbc"]["payload_estimate_kg"]["final"] - sc.payload.mass_kg))
        f2 = simulate(parse_scenario(fig2_sc, over), model=model).metrics()["controllers"]["mmbc"]
        f4 = simulate(parse_scenario(drop_sc, over), model=model).metrics()["controllers"]["mmbc"]
        return {"ratio": float(np.mean(ratio)), "worst": float(np.max(ratio)), "a_err": float(np.mean(err)),
                "lock": f2["payload_estimate_kg"]["lock_time_s"], "recovery": f4["events"][0]["recovery_time_s"]}

    head = ("| MMBC / informed joint-2 RMS, ensemble mean (worst) | final â error (kg) | lock, 2.3 kg (s) "
            "| drop recovery (s) |")
    rows = {}
    lines = ["| joints feeding the bank " + head, "|---|---|---|---|---|"]
    for joints in FUTURE_JOINTS:
        r = rows[f"joints {joints}"] = measure({"estimator.measured_joints": joints})
        lines.append(f"| {', '.join(map(str, joints))} | {r['ratio']:.2f} ({r['worst']:.2f}) | {r['a_err']:.3f} "
                     f"| {_fmt(r['lock'])} | {_fmt(r['recovery'])} |")
    single = "\n".join(lines)
    _, banks = load_sweep(scenario_file("bank_size.toml"), seeds=1, quick=quick)
    lines = ["| bank (kg) " + head, "|---|---|---|---|---|"]
    for bank in dict.fromkeys(json.dumps(c.labels["estimator.bank_kg"]) for c in banks):
        r = rows[bank] = measure({"estimator.bank_kg": json.loads(bank)})
        lines.append(f"| {', '.join(f'{v:g}' for v in json.loads(bank))} | {r['ratio']:.2f} ({r['worst']:.2f}) "
                     f"| {r['a_err']:.3f} | {_fmt(r['lock'])} | {_fmt(r['recovery'])} |")
    size = "\n".join(lines)
    offset_sc = load_scenario(set_dotted(fig2_sc, {"payload.mass_kg": 3.9, "payload.offset_m": 0.3,
                                                   "controller.controllers": ["mmbc", "mmbc-centroid",
                                                                              "smbc-informed", "smbc"]}))
    offset = simulate(offset_sc, model=model)
    om = offset.metrics()["controllers"]
    lines = ["| 3.9 kg with its centre of mass 0.3 m beyond the wrist centre | joint-2 RMS (deg) | joint-3 RMS (deg) "
             "| final mass estimate (kg) | final offset estimate (m) |", "|---|---|---|---|---|"]
    for c, v in om.items():
        off = v.get("offset_estimate_m", {}).get("final", 0.0)
        lines.append(f"| {c} | {v['joints'][1]['rms_error_deg']:.4f} | {v['joints'][2]['rms_error_deg']:.4f} "
                     f"| {v['payload_estimate_kg']['final']:.3f} | {off:.3f} |")
    centroid = "\n".join(lines)
    table = single + "\n\n" + size + "\n\n" + centroid
    j2, j123 = rows["joints [2]"], rows["joints [1, 2, 3]"]
    claims = [Claim("future", "payload estimation can be accomplished by only monitoring the motion of a single joint",
                    f"joint 2 alone: RMS ratio {j2['ratio']:.2f} (three joints {j123['ratio']:.2f}), lock "
                    f"{_fmt(j2['lock'], ' s')} (three joints {_fmt(j123['lock'], ' s')})",
                    j2["lock"] is not None and j2["ratio"] <= 1.5 * j123["ratio"]),
              Claim("future", "payload invariant tracking for manipulators that require payload mass and centroid",
                    f"3.9 kg at 0.3 m: joint-2 RMS mass-only MMBC {om['mmbc']['joints'][1]['rms_error_deg']:.4f} deg, "
                    f"mass-and-centroid bank {om['mmbc-centroid']['joints'][1]['rms_error_deg']:.4f} deg, informed "
                    f"{om['smbc-informed']['joints'][1]['rms_error_deg']:.4f} deg",
                    om["mmbc-centroid"]["joints"][1]["rms_error_deg"]
                    <= 1.5 * om["smbc-informed"]["joints"][1]["rms_error_deg"])]
    intro = ("`mmbc reproduce future`: the `fig3.toml` ensemble (mean and worst over its runs), the figure-2 lock and "
             "the figure-4 recovery for each variant; the bank sizes and spacings are the axis of `bank_size.toml`.  "
             "A joint not fed to the bank gets a measurement variance of 1e6 rad^2: it carries no information.  "
             "What each variant costs per sample is timed by `mmbc bench estimators`, not here.  The last table: "
             "`mmbc-centroid`, a bank over 6 masses x 5 offsets (`estimator.centroid_bank_kg`, `centroid_bank_m`), "
             "against mass-only MMBC on a payload whose centre of mass is off the wrist centre.  Figure `future.png`, "
             "data `future.json`, the centroid run's time series in `centroid/`.")
    title = "Future work: single joint, bank size, mass and centroid"
    def variant_name(key: str) -> str:
        if not key.startswith("joints"):
            return f"bank {', '.join(f'{v:g}' for v in json.loads(key))} kg"
        joints = json.loads(key.removeprefix("joints "))
        return (f"joint {joints[0]} alone feeds the bank" if len(joints) == 1 else
                f"joints {', '.join(map(str, joints))} feed the bank")

    shown = {variant_name(k): v for k, v in rows.items()}
    files = figures.variants_figure(shown, "Future work: MMBC joint-2 RMS error over the informed SMBC's, "
                                    f"{len(ensemble)} runs each", out / "future",
                                    "MMBC / informed SMBC joint-2 RMS error (log scale)")
    files += offset.write(out / "centroid", replace=True)  # a rerun into the same folder replaces it, as above
    files += figures.tracking_figure(offset, "Mass and centroid: 3.9 kg with its centre of mass 0.3 m beyond the "
                                     f"wrist centre (seed {offset.scenario.simulation.seed})", out / "centroid",
                                     probabilities=False)
    files += [_write_data(out, "future", {"variants": rows, "centroid": om}),
              _summary(out, title, intro, table, claims)]
    return StudyOutput("future", table, claims, files)


def _rms_all(metrics: dict, controller: str) -> float:
    """The all-joint RMS error (deg): the root of the joints' mean squared errors summed."""
    return float(np.sqrt(sum(j["rms_error_deg"] ** 2 for j in metrics["controllers"][controller]["joints"])))


ARM_LABELS = {"ur5": "UR5", "panda": "Panda"}
"""The URDF arms of ``mmbc reproduce ur5`` and ``mmbc reproduce panda``, by name, as their tables name them."""


def ur5(out: Path, model: Model, seeds: int, quick: bool, progress: bool) -> StudyOutput:
    """Figures 2 and 4 on a UR5 (``ur5-fig2.toml``, ``ur5-fig4.toml``): the paper's claims on another arm."""
    del model  # the PUMA's: this study loads its own arm
    return arm_study("ur5", out, seeds, quick, progress)


def panda(out: Path, model: Model, seeds: int, quick: bool, progress: bool) -> StudyOutput:
    """Figures 2 and 4 on a Franka Emika Panda (``panda-fig2.toml``, ``panda-fig4.toml``), as :func:`ur5`."""
    del model  # the PUMA's: this study loads its own arm
    return arm_study("panda", out, seeds, quick, progress)


def arm_study(arm: str, out: Path, seeds: int, quick: bool, progress: bool) -> StudyOutput:
    """Figures 2 and 4 on the URDF arm ``arm`` (``<arm>-fig2.toml``, ``<arm>-fig4.toml``): the paper's claims measured
    on another arm, over ``seeds`` noise seeds (one with ``quick``); writes ``out/`` and returns the claims."""
    label = ARM_LABELS[arm]
    model = load_model(arm)
    fig2_file, fig4_file = (load_scenario(scenario_file(f"{arm}-fig{k}.toml")) for k in (2, 4))
    mass, (event,) = fig2_file["payload"]["mass_kg"], fig4_file["payload"]["events"]
    dropped_kg = fig4_file["payload"]["mass_kg"]
    _, still, files = _seeded_study(f"{arm}-fig2", out / "fig2", model, seeds, quick, progress,
                                    f"{label}, figure 2: {mass:g} kg payload, MMBC starts at â = 0",
                                    zoom=("mmbc", "smbc-informed"))
    _, dropped, more = _seeded_study(f"{arm}-fig4", out / "fig4", model, seeds, quick, progress,
                                     f"{label}, figure 4: {dropped_kg:g} kg dropped at {event['time_s']:g} s",
                                     figure=out / arm)
    files += more
    ms, ms4 = [r.metrics() for r in still], [r.metrics() for r in dropped]
    claims = _arm_claims(arm, label, ms, ms4)
    lines = ["| controller | figure 2: all-joint RMS (deg) | figure 2: joint-2 RMS (deg) "
             "| figure 4: all-joint RMS (deg) | figure 4: joint-2 RMS (deg) |", "|---|---:|---:|---:|---:|"]
    for c in ms[0]["controllers"]:
        cells = [np.mean([f(m, c) for m in group]) for group in (ms, ms4)
                 for f in (_rms_all, lambda m, c: _j2(m, c, "rms_error_deg"))]
        lines.append(f"| {c} | " + " | ".join(f"{v:.4f}" for v in cells) + " |")
    table = "\n".join(lines)
    detail = "## Figure 2\n\n" + _controller_table(ms) + "\n\n## Figure 4\n\n" + _controller_table(ms4)
    files.append(_summary(out, f"Figures 2 and 4 on a {label}", f"`mmbc reproduce {arm}`: `{arm}-fig2.toml` and "
                          f"`{arm}-fig4.toml` (the URDF's angles), {len(ms)} seed(s); the figures (`{arm}.png`: "
                          f"figure 4, `fig2/{arm}-fig2.png`) show the first.  All-joint "
                          "RMS = the root of the joints' squared RMS errors summed.  Means over seeds.",
                          table + "\n\n" + detail, claims))
    return StudyOutput(arm, table, claims, files)


def _arm_claims(arm: str, label: str, ms: list[dict], ms4: list[dict]) -> list[Claim]:
    """Figures 2 and 4's claims measured on the metrics of an arm's seeds (``ms``: figure 2, ``ms4``: figure 4)."""
    ratio = np.array([_rms_all(m, "mmbc") / _rms_all(m, "smbc-informed") for m in ms])
    blind = np.array([_rms_all(m, "mmbc") / _rms_all(m, "smbc") for m in ms])
    locks = [m["controllers"]["mmbc"]["payload_estimate_kg"]["lock_time_s"] for m in ms]
    worst_lock = None if None in locks else max(locks)  # type: ignore[type-var]
    rec = [m["controllers"]["mmbc"]["events"][0]["recovery_time_s"] for m in ms4]
    worst_rec = None if None in rec else max(rec)  # type: ignore[type-var]
    ratio4 = np.array([_rms_all(m, "mmbc") / _rms_all(m, "smbc-informed") for m in ms4])
    mass = ms[0]["scenario"]["payload"]["mass_kg"]
    n = len(ms)
    return [
        Claim(arm, f"({label}, figure 2) the Δ-MMAE locks onto the payload by 0.4 s",
              f"within {LOCK_TOLERANCE_KG} kg of {mass:g} kg from {_fmt(worst_lock, ' s')} on (worst of {n} seeds)",
              worst_lock is not None and worst_lock <= 0.4),
        Claim(arm, f"({label}, figure 2) MMBC tracks close to the informed SMBC, far better than the SMBC without "
              "payload information", f"all-joint RMS: MMBC / informed = {ratio.mean():.2f} (worst {ratio.max():.2f}), "
              f"MMBC / SMBC(â = 0) = {blind.mean():.3f} (worst {blind.max():.3f})",
              bool(ratio.max() <= 1.5 and blind.max() <= 0.3)),
        Claim(arm, f"({label}, figure 4) the payload drop is followed rapidly, tracking kept",
              f"within {LOCK_TOLERANCE_KG} kg {_fmt(worst_rec, ' s')} after the drop (worst of {n} seeds); all-joint "
              f"RMS MMBC / informed = {ratio4.mean():.2f} (worst {ratio4.max():.2f})",
              worst_rec is not None and worst_rec <= 0.3 and bool(ratio4.max() <= 1.5)),
    ]


def _locked_until(run: Any, start_s: float, until_s: float) -> float | None:
    """The first time from which ``run``'s estimate stays within LOCK_TOLERANCE_KG of the true payload up to
    ``until_s`` (s), looking from ``start_s`` on; None if it never does."""
    window = (run.t >= start_s) & (run.t < until_s)
    miss = np.abs(run.payload_estimate[window] - run.payload_true[window]) > LOCK_TOLERANCE_KG
    if not miss.any():
        return float(run.t[window][0])
    last = int(np.flatnonzero(miss)[-1])
    t = run.t[window]
    return float(t[last + 1]) if last + 1 < len(t) else None


def via_points(out: Path, model: Model, seeds: int, quick: bool, progress: bool) -> StudyOutput:
    """MMBC on a planner's motion: ``via-points.toml``, a move through two via poses with the payload dropped
    mid-motion (the claims of figures 2 and 4 on a trajectory that is not rest to rest between two poses)."""
    scenarios, results, files = _seeded_study("via-points", out, model, seeds, quick, progress,
                                              "Via points: two via poses, 2.3 kg dropped at 1.3 s",
                                              zoom=("mmbc", "smbc-informed"))
    drop = scenarios[0]["payload"]["events"][0]["time_s"]
    ms = [r.metrics() for r in results]
    locks = [_locked_until(r.runs["mmbc"], 0.0, drop) for r in results]
    worst_lock = None if None in locks else max(locks)  # type: ignore[type-var]
    rec = [m["controllers"]["mmbc"]["events"][0]["recovery_time_s"] for m in ms]
    worst_rec = None if None in rec else max(rec)  # type: ignore[type-var]
    rms = np.array([[_j2(m, c, "rms_error_deg") for c in ("mmbc", "smbc-informed", "smbc")] for m in ms])
    r_inf, r_smbc = rms[:, 0] / rms[:, 1], rms[:, 0] / rms[:, 2]
    n = len(ms)
    claims = [
        Claim("via-points", "(via points) the Δ-MMAE locks onto the payload by 0.4 s on a planner's motion",
              f"within {LOCK_TOLERANCE_KG} kg of 2.3 kg from {_fmt(worst_lock, ' s')} until the drop (worst of "
              f"{n} seeds)", worst_lock is not None and worst_lock <= 0.4),
        Claim("via-points", "(via points) a drop in mid-motion is followed rapidly",
              f"within {LOCK_TOLERANCE_KG} kg {_fmt(worst_rec, ' s')} after the drop at {drop:g} s (worst of {n} "
              "seeds)", worst_rec is not None and worst_rec <= 0.3),
        Claim("via-points", "(via points) MMBC tracks close to the informed SMBC, far better than the SMBC that "
              "keeps 2.3 kg", f"joint-2 RMS: MMBC / informed = {r_inf.mean():.2f} (worst {r_inf.max():.2f}), "
              f"MMBC / SMBC(â = 2.3) = {r_smbc.mean():.3f} (worst {r_smbc.max():.3f})",
              bool(np.all(r_inf <= 1.5) and np.all(r_smbc <= 0.3))),
    ]
    table = _controller_table(ms)
    files.append(_summary(out, "Via points: a planner's motion with a payload drop",
                          f"`mmbc reproduce via-points`: `via-points.toml` (start, two via poses at 0.9 and 1.8 s, "
                          f"end at 2.6 s; a C2 spline at rest at both ends), {n} seed(s) from "
                          f"{scenarios[0]['simulation']['seed']}; the figure shows the first.  Means over seeds.",
                          table, claims))
    return StudyOutput("via-points", table, claims, files)


RUNNERS: dict[str, Callable[..., StudyOutput]] = {"fig2": fig2, "fig3": fig3, "fig4": fig4,
                                                  "trajectories": trajectories, "estimators": estimators,
                                                  "compare": compare, "future": future,
                                                  "generalization": generalization.study, "ur5": ur5,
                                                  "via-points": via_points, "panda": panda}


def reproduce(which: str, out: Path, seeds: int = 5, quick: bool = False, progress: bool = True,
              generalization_seed: int = generalization.TEST_SEED,
              generalization_cases: int | None = None, generalization_arm: str = "puma560") -> list[StudyOutput]:
    """Run the studies named by ``which`` (one of STUDIES or ``all``) into ``out/<study>/``.

    ``generalization_seed`` and ``generalization_cases`` are the generalization study's draw (cases: default
    :data:`generalization.ARM_CASES` of the arm), ``generalization_arm`` its arm (:data:`generalization.ARMS`, or
    ``"all"``); an arm other than the PUMA-560 writes ``out/generalization-<arm>/``.
    """
    model = load_model("puma560")
    names = STUDIES if which == "all" else (which,)
    arms = generalization.ARMS if generalization_arm == "all" else (generalization_arm,)
    outputs = []
    for name in tqdm(names, desc="studies", disable=not progress or len(names) == 1):
        if name != "generalization":
            outputs.append(RUNNERS[name](Path(out) / name, model, seeds, quick, progress))
            continue
        for arm in arms:
            outputs.append(generalization.study(Path(out) / generalization.study_name(arm),
                                                model if arm == "puma560" else load_model(arm), seeds, quick,
                                                progress, seed=generalization_seed, n=generalization_cases))
    return outputs


def claims_table(outputs: list[StudyOutput]) -> str:
    lines = ["| study | paper's claim | measured | holds |", "|---|---|---|---|"]
    for o in outputs:
        lines += [f"| {c.study} | {c.paper} | {c.measured} | {'yes' if c.holds else 'no'} |" for c in o.claims]
    return "\n".join(lines)
