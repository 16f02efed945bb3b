"""How the kernels grow with the arm's joints: ``mmbc bench scaling`` on the PUMA-560 (n = 3), UR5 (6), Panda (7).

For each shipped arm: the symbolic size of the main kernels (CasADi instructions, from the
manifest), the time to generate the arm's C and to compile it (wall and CPU seconds, the
runtime's flags), each kernel's time from C, one MMBC step (the Python loop and the fused
kernel from Python and from C) and a figure-2-length run.  The growth of each figure with n is
a least-squares fit of log(figure) against log(n) over the three arms; with three points it is a
description of these arms, not a law.
"""

from __future__ import annotations

import json
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from mmbc_casadi.arm.params import load_params
from mmbc_casadi.config.scenario import parse_scenario, scenario_file
from mmbc_casadi.files import shipped
from mmbc_casadi.kernels import generate
from mmbc_casadi.kernels.fingerprint import c_basename, manifest_name
from mmbc_casadi.loop.closed_loop import simulate
from mmbc_casadi.model import load_model
from mmbc_casadi.runtime import compiler
from mmbc_casadi.runtime.loader import analysis_manifest
from mmbc_casadi.studies.bench import c_kernel_times, fused_inputs, step_figures, time_call

ARMS = {"puma560": "fig2.toml", "ur5": "ur5-fig2.toml", "panda": "panda-fig2.toml"}
"""Each shipped arm and the scenario of its figure-2 run."""

SIZE_KERNELS = ("mass_matrix", "gravity", "inverse_dynamics", "forward_dynamics", "payload_regressor",
                "perturbation_jacobian", "transition", "control_law", "rk4_substep")
"""The kernels whose symbolic size the table shows: SX kernels, whose instruction count is their expression's."""

TIME_KERNELS = (*SIZE_KERNELS, "filter_step", "mmbc_step_k3", "sample_mmbc_k3")
"""The kernels the table times from C (the last three compose the others' C by calls: MX)."""


def _children_cpu() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def compile_seconds(arm: str, parts: int | None = None) -> tuple[float, float]:
    """(wall, CPU) seconds to compile the arm's shipped C into a library at the runtime's flags, cold, as the
    loader does (``compiler.build_library``: its parts at once on a machine of several cores), or whole with
    ``parts=1``."""
    cc = compiler.find_compiler()
    if cc is None:
        raise compiler.CompileError("no C compiler found")
    source = shipped("_generated", "generated") / f"{c_basename(load_params(arm))}.c"
    with tempfile.TemporaryDirectory() as tmp:
        cpu0, t0 = _children_cpu(), time.perf_counter()
        compiler.build_library(cc, compiler.compiler_flags(), source, Path(tmp) / "k.so", parts)
        return time.perf_counter() - t0, _children_cpu() - cpu0


def arm_figures(arm: str, scenario: str, generate_code: bool = True) -> dict:
    """Every figure of one arm (see the module docstring)."""
    params = load_params(arm)
    manifest = json.loads(shipped("_generated", "generated").joinpath(manifest_name(params)).read_text("utf-8"))
    kernels = (*manifest["kernels"], *analysis_manifest(params)[1]["kernels"])
    instructions = {k["name"]: k["instructions"] for k in kernels}
    out: dict = {"n": params.dof, "instructions": {k: instructions[k] for k in SIZE_KERNELS},
                 "c_bytes": shipped("_generated", "generated").joinpath(f"{c_basename(params)}.c").stat().st_size}
    if generate_code:
        t0 = time.perf_counter()
        generate.render(params)
        out["generate_s"] = time.perf_counter() - t0
    out["compile_wall_s"], out["compile_cpu_s"] = compile_seconds(arm)
    model = load_model(arm, backend="compiled")
    steps = step_figures(model, (3,), scenario)
    c_ns = c_kernel_times(0.2, arm=arm, inputs=fused_inputs(steps), analysis=True)
    out["kernel_c_ns"] = {k: c_ns[k] for k in TIME_KERNELS}
    out["step_us"] = {"python": steps["python"][3], "fused_python": steps["fused_python"][3],
                      "fused_c": c_ns["mmbc_step_k3"] / 1e3, "sample_c": c_ns["sample_mmbc_k3"] / 1e3}
    sc = parse_scenario(scenario_file(scenario), overrides={"controller.controllers": ["mmbc"]})
    out["run_ms"] = {engine: time_call(lambda e=engine: simulate(sc, model=model, engine=e), repeats=5,
                                       min_time=0.2)[0] * 1e3 for engine in ("python", "fused")}
    out["samples"] = round(sc.simulation.duration_s * sc.simulation.sample_rate_hz) + 1
    return out


def growth_exponent(ns: list[int], values: list[float]) -> float:
    """The slope of log(value) against log(n): value ~ n^slope over these arms."""
    return float(np.polyfit(np.log(ns), np.log(values), 1)[0])


def figures(arms: dict[str, str] = ARMS, generate_code: bool = True) -> dict:
    """:func:`arm_figures` of every arm, and each figure's growth exponent over them."""
    per_arm = {arm: arm_figures(arm, scenario, generate_code) for arm, scenario in arms.items()}
    ns = [f["n"] for f in per_arm.values()]
    flat: dict[str, list[float]] = {}
    for f in per_arm.values():
        for group in ("instructions", "kernel_c_ns", "step_us", "run_ms"):
            for key, value in f[group].items():
                flat.setdefault(f"{group}.{key}", []).append(value)
        for key in ("c_bytes", "generate_s", "compile_cpu_s"):
            if key in f:
                flat.setdefault(key, []).append(f[key])
    exponents = {k: growth_exponent(ns, v) for k, v in flat.items() if len(v) == len(ns) and len(ns) > 1
                 and all(x > 0 for x in v)}
    return {"arms": per_arm, "exponents": exponents}


def format_tables(res: dict) -> str:
    """The Markdown tables ``mmbc bench scaling`` prints for the arms."""
    arms = res["arms"]
    names = list(arms)
    ex = res["exponents"]
    cols = " | ".join(f"{a} (n = {arms[a]['n']})" for a in names) + " | growth ~ n^p, p |"
    rule = "|---|" + "---:|" * (len(names) + 1)

    def row(label: str, key: str, fmt: str, get) -> str:
        cells = [format(get(arms[a]), fmt) if get(arms[a]) is not None else "—" for a in names]
        p = ex.get(key)
        return f"| {label} | " + " | ".join(cells) + f" | {'—' if p is None else f'{p:.1f}'} |"

    lines = ["Symbolic size (CasADi instructions) and the time of each kernel from C (ns):", "",
             f"| kernel size and time, by arm | {cols}", rule]
    for k in (*SIZE_KERNELS,):
        lines.append(row(f"`{k}` instructions", f"instructions.{k}", ",d", lambda f, k=k: f["instructions"][k]))
    for k in TIME_KERNELS:
        lines.append(row(f"`{k}` (ns)", f"kernel_c_ns.{k}", ".0f", lambda f, k=k: f["kernel_c_ns"][k]))
    lines += ["", "Generation, compilation, one MMBC step (K = 3) and a figure-2-length run (MMBC only):", "",
              f"| cost, by arm | {cols}", rule,
              row("generated C (MB)", "c_bytes", ".2f", lambda f: f["c_bytes"] / 1e6),
              row("generate the C (s)", "generate_s", ".1f", lambda f: f.get("generate_s")),
              row("compile it, cold (CPU s)", "compile_cpu_s", ".1f", lambda f: f["compile_cpu_s"]),
              row("compile it, cold (wall s)", "compile_wall_s", ".1f", lambda f: f["compile_wall_s"]),
              row("MMBC step, Python loop (us)", "step_us.python", ".1f", lambda f: f["step_us"]["python"]),
              row("MMBC step, fused from Python (us)", "step_us.fused_python", ".2f",
                  lambda f: f["step_us"]["fused_python"]),
              row("MMBC step, fused from C (us)", "step_us.fused_c", ".2f", lambda f: f["step_us"]["fused_c"]),
              row("whole sample from C, sample_mmbc_k3 (us)", "step_us.sample_c", ".2f",
                  lambda f: f["step_us"]["sample_c"]),
              row("figure-2 run, Python loop (ms)", "run_ms.python", ".0f", lambda f: f["run_ms"]["python"]),
              row("figure-2 run, fused engine (ms)", "run_ms.fused", ".1f", lambda f: f["run_ms"]["fused"])]
    return "\n".join(lines)


def exponent_note(res: dict) -> str:
    """One line per kernel family: the fitted exponents, for the README's reading of the table."""
    ex = res["exponents"]
    keys = [k for k in ex if k.startswith("instructions.")]
    return ", ".join(f"{k.split('.', 1)[1]} n^{ex[k]:.1f}" for k in keys) if keys else ""

