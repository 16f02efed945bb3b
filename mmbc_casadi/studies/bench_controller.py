"""``mmbc bench controller``: the public Controller's step, per arm, over a replayed run.

Each arm's shipped figure-2 scenario is simulated once; its MMBC run's encoder readings are then
fed to a fresh :class:`~mmbc_casadi.loop.controller.Controller` sample by sample, as a user's loop
would, each step timed alone (``time.perf_counter_ns``), twice: with the fused step (``mmbc_step_k<K>``, one
compiled call a sample) and with the estimator's kernels one by one.  The figures are the distribution of those
steps, with the whole run's mean, and the two ways' ratio of medians from the same run.
"""

from __future__ import annotations

import json
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from mmbc_casadi.config.scenario import parse_scenario, scenario_file
from mmbc_casadi.loop.closed_loop import simulate
from mmbc_casadi.loop.controller import Controller
from mmbc_casadi.model import load_model

ARMS = {"puma560": "fig2", "ur5": "ur5-fig2", "panda": "panda-fig2"}
"""Each arm and the shipped scenario its steps replay."""

REPEATS = 5
"""Replays of the run per arm (the first, warming the caches, is not counted)."""

C_STEPS = 100_000
"""Steps of the C controller timed per arm (the recorded run cycled)."""


def controller_figures(arms: dict[str, str] = ARMS, repeats: int = REPEATS) -> dict[str, dict[str, dict[str, float]]]:
    """Per arm and way (``"fused"``, ``"kernels"``): the mean, median, p99 and largest ``Controller.step`` time (us)
    over ``repeats`` replays, the steps timed and the bank size.

    Returns
    -------
    dict
        ``{arm: {way: {"mean_us", "median_us", "p99_us", "max_us", "steps", "K"}}}``.
    """
    out: dict[str, dict[str, dict[str, float]]] = {}
    for arm, name in arms.items():
        sc = parse_scenario(scenario_file(f"{name}.toml"), {"controller.controllers": ["mmbc"]})
        model = load_model(sc.model)
        q_meas = simulate(sc, model=model, engine="python").runs["mmbc"].q_measured
        out[arm] = {}
        for way, fused in (("fused", True), ("kernels", False)):
            ctrl = Controller.from_scenario(sc, model=model, fused=fused)
            times: list[int] = []
            for r in range(repeats + 1):
                ctrl.reset()
                for q in q_meas:  # type: ignore[union-attr]
                    t0 = time.perf_counter_ns()
                    ctrl.step(q)
                    t1 = time.perf_counter_ns()
                    if r:
                        times.append(t1 - t0)
            us = np.array(times) / 1e3
            out[arm][way] = {"mean_us": float(us.mean()), "median_us": float(np.median(us)),
                             "p99_us": float(np.percentile(us, 99)), "max_us": float(us.max()), "steps": len(us),
                             "K": len(sc.estimator.bank_kg)}
    return out


def format_controller_table(figures: dict[str, dict[str, dict[str, float]]]) -> str:
    """The figures as a Markdown table, with the same run's ratio of the kernels' median to the fused one."""
    lines = ["| Controller.step, MMBC | K | way | mean (us) | median (us) | p99 (us) | max (us) | steps "
             "| kernels / fused (median) |", "|---|---:|---|---:|---:|---:|---:|---:|---:|"]
    for arm, ways in figures.items():
        ratio = ways["kernels"]["median_us"] / ways["fused"]["median_us"]
        for way, f in ways.items():
            lines.append(f"| {arm} | {f['K']} | {way} | {f['mean_us']:.1f} | {f['median_us']:.1f} | {f['p99_us']:.1f} "
                         f"| {f['max_us']:.1f} | {f['steps']} | {f'{ratio:.1f}x' if way == 'fused' else ''} |")
    return "\n".join(lines)


def c_controller_figures(arms: dict[str, str] = ARMS, steps: int = C_STEPS) -> dict[str, dict[str, float]]:
    """Per arm: the C controller's step (``codegen/mmbc_controller.c``) timed ``steps`` times over a recorded run.

    The program (``codegen/controller_bench.c``) is built with the configured C compiler at -O2 against the arm's
    compiled kernel library and the ``mmbc export-c`` header of its figure-2 controller.

    Returns
    -------
    dict
        ``{arm: {"steps", "mean_ns", "median_ns", "p99_ns", "p999_ns", "max_ns"}}``.

    Raises
    ------
    CompileError
        No C compiler, or the program does not build.
    """
    from mmbc_casadi.loop.export_c import CONTROLLER_SOURCES, config_header
    from mmbc_casadi.studies.bench import build_c_program

    out = {}
    for arm, name in arms.items():
        sc = parse_scenario(scenario_file(f"{name}.toml"), {"controller.controllers": ["mmbc"]})
        model = load_model(sc.model, backend="compiled")
        run = simulate(sc, model=model, engine="python").runs["mmbc"]
        rows = np.hstack([run.q_measured, run.q_des, run.qd_des, run.qdd_des])  # type: ignore[list-item]
        ctrl = Controller.from_scenario(sc, model=model)
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            exe = build_c_program("controller_bench.c", {"mmbc_config.h": config_header(ctrl, name)}, folder,
                                  opt="-O2", arm=model.params.name, sources=CONTROLLER_SOURCES,
                                  library=Path(str(model.kernels.library)))
            np.ascontiguousarray(rows, dtype=float).tofile(folder / "samples.bin")
            res = subprocess.run([str(exe), str(folder / "samples.bin"), str(steps)], capture_output=True,
                                 text=True, check=True)
            out[arm] = json.loads(res.stdout.strip().splitlines()[-1])
    return out


def format_c_controller_table(figures: dict[str, dict[str, float]]) -> str:
    """The C figures as a Markdown table (microseconds)."""
    lines = ["| C controller_step, MMBC K = 3 | median (us) | p99 (us) | p99.9 (us) | max (us) | mean (us) | steps |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for arm, f in figures.items():
        lines.append(f"| {arm} | {f['median_ns'] / 1e3:.2f} | {f['p99_ns'] / 1e3:.2f} | {f['p999_ns'] / 1e3:.2f} "
                     f"| {f['max_ns'] / 1e3:.1f} | {f['mean_ns'] / 1e3:.2f} | {f['steps']} |")
    return "\n".join(lines)
