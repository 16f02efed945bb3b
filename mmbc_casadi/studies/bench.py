"""Benchmarks that print figures: ``mmbc bench [kernels|steps|runs|startup|scaling|all] [--json F]``.

Every figure is a median over repeated timing runs after a warm-up, with the
interquartile range as its spread; ratios compare figures measured in the same run.
Nothing here asserts a time: machines are noisy.  The C figures come from programs in
``codegen/`` compiled against the generated kernels, with no Python in their loops.
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from mmbc_casadi.arm.params import ArmParams, load_params
from mmbc_casadi.config.scenario import Scenario, parse_scenario, scenario_file
from mmbc_casadi.errors import KernelError
from mmbc_casadi.estimators.base import Sample
from mmbc_casadi.estimators.delta_mmae import (
    DeltaMMAE,
    bank_constants,
    filter_constants,
    initial_bank_state,
    initial_covariance,
    spec_bank_constants,
)
from mmbc_casadi.files import shipped
from mmbc_casadi.kernels import generate
from mmbc_casadi.kernels.declaration import ANALYSIS_KERNELS, KERNELS, KERNELS_BY_NAME
from mmbc_casadi.kernels.fingerprint import c_basename
from mmbc_casadi.loop.closed_loop import simulate
from mmbc_casadi.loop.export_c import c_initializer
from mmbc_casadi.model import Model, load_model
from mmbc_casadi.runtime import compiler
from mmbc_casadi.runtime.loader import analysis_manifest
from mmbc_casadi.sim.controller import ControlLaw, design_gains, desired_terms

WHAT = ("kernels", "steps", "controller", "runs", "startup", "scaling", "sweep", "estimators", "all")
BANK_SIZES = (1, 3, 5, 9, 17)
SUBSTEPS = (1, 5, 10, 20, 50)


def time_call(fn: Callable[[], object], repeats: int = 7, min_time: float = 0.05) -> tuple[float, float]:
    """Median and interquartile range of the seconds per call of ``fn``."""
    fn()
    n = 1
    while True:  # calls per timing run, so that one run lasts about min_time
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        elapsed = time.perf_counter() - t0
        if elapsed >= min_time / 4 or n >= 1 << 22:
            break
        n *= 2
    n = max(1, int(n * min_time / max(elapsed, 1e-9)))
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        runs.append((time.perf_counter() - t0) / n)
    q = statistics.quantiles(runs, n=4) if len(runs) > 1 else [runs[0]] * 3
    return statistics.median(runs), q[2] - q[0]


def build_c_program(program: str, headers: dict[str, str], folder: Path, opt: str | None = None,
                    arm: str = "puma560", generated: Path | None = None, base: str | None = None,
                    sources: tuple[str, ...] = (), library: Path | None = None) -> Path:
    """Compile ``codegen/<program>`` with the shipped arm's generated kernels and ``headers`` into ``folder``.

    ``opt`` (e.g. ``"-O3"``) replaces the configured optimisation flags.  The program includes
    ``arm_header.h``, which includes the arm's ``mmbc_<arm>.h``.  ``generated``: the folder of generated C
    to take the kernels from instead of the installed package's (another commit's ``generated/``); ``base``: the
    stem of its files (default the arm's ``mmbc_<arm>``; its analysis library's, say).  ``sources``: more files
    of ``codegen/`` to copy beside it (its ``.c`` ones compiled with it, the C controller's say); ``library``: a
    compiled kernel library to link instead of compiling the generated C.
    """
    cc = compiler.find_compiler()
    if cc is None:
        raise compiler.CompileError("no C compiler found")
    params = load_params(arm)
    gen = generated or shipped("_generated", "generated")
    base = base or c_basename(params)
    if library is None:
        (folder / "kernel.c").write_bytes(gen.joinpath(f"{base}.c").read_bytes())
    (folder / "arm_header.h").write_text(f'#include "{base}.h"\n')
    for name in (f"{base}.h", "example_params.h"):
        if gen.joinpath(name).is_file():
            (folder / name).write_bytes(gen.joinpath(name).read_bytes())
    for name, text in headers.items():
        (folder / name).write_text(text)
    src = folder / program
    csrc = shipped("_csrc", "codegen")
    src.write_bytes(csrc.joinpath(program).read_bytes())
    for name in ("example_motion.h", *sources):  # the examples' move, and what the program is built with
        (folder / name).write_bytes(csrc.joinpath(name).read_bytes())
    exe = folder / Path(program).stem
    flags = [f for f in compiler.compiler_flags() if f not in ("-shared", "-fPIC")] if opt is None else [opt]
    kernels = [str(folder / "kernel.c")] if library is None else [str(library), f"-Wl,-rpath,{library.parent}"]
    extra = [str(folder / n) for n in sources if n.endswith(".c")]
    cmd = [*shlex.split(cc), *flags, "-I", str(folder), str(src), *extra, *kernels, "-o", str(exe), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise compiler.CompileError(f"{program}: {proc.stderr.strip()[-400:]}")
    return exe


def c_kernel_times(min_seconds: float = 0.2, opt: str | None = None, arm: str = "puma560",
                   inputs: dict[str, list[list[np.ndarray]]] | None = None, analysis: bool = False) -> dict[str, float]:
    """Nanoseconds per call of every kernel of a shipped arm, timed by ``codegen/bench_kernels.c``; with
    ``analysis``, its analysis library's kernels too (a second program, from that C in the kernel cache).

    Each kernel is called with 0.1 in every input, or where given with each of the input sets
    ``inputs[name]`` in turn (a set: each input port's value, in port order), and its mean over them is
    returned: the fused step over the samples of a real run, say, whose time depends on the state.
    """
    params = load_params(arm)
    ns = _bench_kernels(generate.symbol_prefix(params), KERNELS, min_seconds, opt, arm, inputs)
    if analysis:
        source, manifest = analysis_manifest(params)
        ns.update(_bench_kernels(manifest["symbol_prefix"], ANALYSIS_KERNELS, min_seconds, opt, arm, inputs,
                                 source.parent, source.stem))
    return ns


def _bench_kernels(prefix: str, kernels: tuple, min_seconds: float, opt: str | None, arm: str,
                   inputs: dict[str, list[list[np.ndarray]]] | None, generated: Path | None = None,
                   base: str | None = None) -> dict[str, float]:
    """:func:`c_kernel_times` of ``kernels`` (exported with ``prefix``) from one library's C (``generated``,
    ``base``: as :func:`build_c_program`)."""
    with tempfile.TemporaryDirectory() as tmp:
        exe = build_c_program("bench_kernels.c",
                              {"kernel_list.h": "".join(f"X({prefix}{k.name})\n" for k in kernels)}, Path(tmp), opt,
                              arm, generated, base)
        for name, sets in (inputs or {}).items():
            if name in {k.name for k in kernels}:
                flat = [np.ravel(np.asarray(v, dtype=float), order="F") for values in sets for v in values]
                Path(tmp, f"{prefix}{name}.bin").write_bytes(np.concatenate(flat).astype("<f8").tobytes())
        proc = subprocess.run([str(exe), str(min_seconds), tmp], capture_output=True, text=True)
    if proc.returncode != 0:
        raise KernelError(f"bench_kernels: {proc.stderr.strip().replace(tmp + '/', '') or f'exit {proc.returncode}'}")
    return {name.removeprefix(prefix): float(ns) for name, ns in (line.split() for line in proc.stdout.splitlines())}


def fused_inputs(steps: dict) -> dict[str, list[list[np.ndarray]]]:
    """``inputs`` for :func:`c_kernel_times` from :func:`step_figures` (none from ``{}``): each fused step at
    every sample of one replay of the run."""
    return {f"mmbc_step_k{k}": v for k, v in steps.get("fused_inputs", {}).items()}


def _c12(values: np.ndarray) -> str:
    """:func:`~mmbc_casadi.loop.export_c.c_initializer` at 12 significant digits (machine-independent)."""
    return c_initializer(values, 12)


def example_header(scenario: Scenario, model: Model) -> str:
    """``example_params.h`` for ``codegen/closed_loop_example.c``, from a resolved scenario.

    Parameters
    ----------
    scenario : Scenario
        The run to write (the C example runs MMBC without torque noise).
    model : Model
        The arm (only its parameters are read: any backend).

    Returns
    -------
    str
        The header's text: sizes, trajectory, gains' design, bank and filter constants (SI units, rad).
    """
    from mmbc_casadi.loop.closed_loop import LOCK_TOLERANCE_KG

    sim, ctl, est, tr = scenario.simulation, scenario.controller, scenario.estimator, scenario.trajectory
    bank = np.array(est.bank_kg, dtype=float)
    dt = 1.0 / sim.sample_rate_hz
    const = spec_bank_constants(est, dt)
    p0 = initial_covariance(model.params, est.start_covariance, est.measured_joints)
    filt = filter_constants(model, None, est.process_noise, dt, sim.friction, est.measured_joints, est.filter_model)
    defs = {
        "N_DOF": model.n, "BANK_K": len(bank), "DT": repr(dt),
        "STEPS": round(sim.duration_s * sim.sample_rate_hz),
        "START": c_initializer(np.radians(tr.start_deg)), "END": c_initializer(np.radians(tr.end_deg)),
        "DURATION": repr(tr.duration_s), "WN": repr(ctl.natural_frequency_rad_s),
        "ZETA": repr(ctl.damping_ratio), "LIMIT": c_initializer(model.params.array("torque_limit_nm")),
        "QUANTUM": c_initializer(model.params.quantum), "QUANTIZE": "1.0" if sim.quantization else "0.0",
        "BANK": c_initializer(const["bank_kg"]), "FIT": _c12(const["fit"]), "FLOOR": repr(float(const["floor"][0])),
        "MEMORY": f"{float(const['memory'][0]):.12g}", "INTERPOLATE": repr(float(const["interpolate"][0])),
        "WINDOW_MEMORIES": _c12(const["window_memories"]), "WINDOW_GAMMA": repr(float(const["window_gamma"][0])),
        "N_WINDOWS": len(const["window_memories"]), "P0": _c12(p0),
        "CLOSED_LOOP": repr(float(filt["closed_loop"][0])), "ABOUT_DESIRED": repr(float(filt["about_desired"][0])),
        "RESTART": repr(float(const["restart"][0])),
        "QW": c_initializer(filt["qw"]), "RVAR": c_initializer(filt["r_var"]),
        "FRICTION": repr(float(filt["friction_scale"][0])),
        "FORCING": "1.0" if est.forcing else "0.0",
        "PAYLOAD": repr(scenario.payload.mass_kg), "A0": repr(ctl.initial_estimate_kg),
        "LOCK_TOLERANCE": repr(LOCK_TOLERANCE_KG),
    }
    lines = [f"static const double {k}[] = {v};\n" if str(v).startswith("{") else f"#define {k} {v}\n"
             for k, v in defs.items()]
    head = ("/* The constants of codegen/closed_loop_example.c: the figure-2 scenario, MMBC only, no torque noise.\n"
            " * Written by python -m mmbc_casadi.codegen (mmbc_casadi.studies.bench.example_header); do not edit. */\n")
    return head + "".join(lines)


def example_files(params: ArmParams) -> dict[str, bytes]:
    """``{"example_params.h": ..., "mmbc_config.h": ...}`` for ``generated/``, for the built-in arm (else nothing):
    the closed-loop example's constants, and the C controller's configuration of figure 2 for the robot-loop
    example (:func:`mmbc_casadi.loop.export_c.config_header`, its computed constants to 12 digits).

    Written by ``python -m mmbc_casadi.codegen`` so that ``make -C codegen run`` and ``make -C codegen robot``
    need no Python step.
    """
    if params.name != "puma560" or params.source_text != load_params("puma560").source_text:
        return {}
    from mmbc_casadi.loop.controller import Controller
    from mmbc_casadi.loop.export_c import config_header

    model = load_model(params.name, backend="vm")
    scenario = example_scenario()
    return {"example_params.h": example_header(scenario, model).encode(),
            "mmbc_config.h": config_header(Controller.from_scenario(scenario, model=model), "figure 2",
                                           digits=12).encode()}


def example_scenario() -> Scenario:
    """The C example's scenario: figure 2, MMBC only, no torque noise (the C program draws none)."""
    return parse_scenario(scenario_file("fig2.toml"),
                          overrides={"simulation.torque_noise": 0.0, "controller.controllers": ["mmbc"]})


def run_c_example(model: Model, scenario: Scenario | None = None) -> dict:
    """Build and run ``codegen/closed_loop_example.c``; return its JSON line."""
    scenario = scenario or example_scenario()
    with tempfile.TemporaryDirectory() as tmp:
        exe = build_c_program("closed_loop_example.c", {"example_params.h": example_header(scenario, model)},
                              Path(tmp))
        out = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def _replay(model: Model, scenario: str = "fig2.toml") -> dict:
    """Inputs of every MMBC sample of a shipped scenario (figure 2), recorded from a run, to time one step on real
    data."""
    sc = parse_scenario(scenario_file(scenario))
    run = simulate(sc, model=model, engine="python", controller__controllers=["mmbc"]).runs["mmbc"]
    return {"scenario": sc, "run": run}


def step_figures(model: Model, bank_sizes: tuple[int, ...] = (3,), scenario: str = "fig2.toml") -> dict:
    """Microseconds per MMBC control step (controller + bank), per engine and bank size K, replaying ``scenario``;
    and (``"fused_inputs"``) the fused kernel's inputs at every sample of one replay from the bank's start, for
    :func:`c_kernel_times`."""
    rec = _replay(model, scenario)
    sc, run = rec["scenario"], rec["run"]
    dt = 1.0 / sc.simulation.sample_rate_hz
    gains = design_gains(model, run.q_des, sc.controller.natural_frequency_rad_s, sc.controller.damping_ratio)
    n_samples = len(run.t)
    zeros = np.zeros_like(run.q_des)  # the replay's desired velocity and acceleration
    yp_des, tau_des0 = desired_terms(model, run.q_des, zeros, zeros, True)  # before the run, as the loop does
    out: dict = {"python": {}, "fused_python": {}, "fused_inputs": {}}
    for k in bank_sizes:
        top = min(5.0, model.params.payload_max_kg)
        bank = list(np.linspace(0.0, top, k)) if k > 1 else [top / 2]
        est = {"bank_kg": bank, "estimate": sc.estimator.estimate if k >= 3 else "mean",
               "probability_floor": min(sc.estimator.probability_floor, 0.5 / k),
               "process_noise": sc.estimator.process_noise, "likelihood_memory_s": sc.estimator.likelihood_memory_s}
        filt = DeltaMMAE(model=model, gains=gains, bank_kg=est["bank_kg"], dt=dt,
                         probability_floor=est["probability_floor"], process_noise=est["process_noise"],
                         estimate=est["estimate"], likelihood_memory_s=est["likelihood_memory_s"],
                         filter_model=sc.estimator.filter_model, start_covariance=sc.estimator.start_covariance)
        law = ControlLaw(model, gains, True)

        def started(k=k, bank=bank, est=est):  # the fused kernel at the bank's start
            fused = model.kernels.fresh(f"mmbc_step_k{k}", **bank_constants(
                np.array(bank), est["probability_floor"], est["likelihood_memory_s"], dt, est["estimate"]),
                **filter_constants(model, gains, est["process_noise"], dt, True, None, sc.estimator.filter_model),
                **initial_bank_state(k),
                forcing=np.ones(1))
            for port, value in (("kp", gains.kp), ("kv", gains.kv)):
                fused.inp[port][...] = value
            return fused

        fused = started()
        zero = np.zeros(model.n)
        sample = Sample(t=0.0, z=np.zeros(model.n), q=zero, qd=zero, tau=np.zeros(model.n), qdd_des=zero,
                        q_des=zero, qd_des=zero, yp_des=zero, tau_des0=zero)
        i = [1]

        def python_step(filt=filt, law=law, i=i, sample=sample, zero=zero) -> None:
            j = i[0] = i[0] % (n_samples - 1) + 1
            sample.t, sample.q, sample.tau, sample.q_des = run.t[j], run.q[j - 1], run.tau[j - 1], run.q_des[j - 1]
            sample.yp_des, sample.tau_des0 = yp_des[j - 1], tau_des0[j - 1]
            sample.yp_des_next, sample.tau_des0_next = yp_des[j], tau_des0[j]
            np.subtract(run.q[j], run.q_des[j], out=sample.z)
            a = filt.update(sample)
            law(run.q[j], zero, run.q_des[j], zero, zero, a)

        def next_sample(fused, i=i) -> None:  # the next sample's inputs copied in, as a loop would
            j = i[0] = i[0] % (n_samples - 1) + 1
            f = fused.inp
            f["q_meas"][:] = run.q[j]
            f["q_prev"][:] = run.q[j - 1]
            f["yp_prev"][:] = yp_des[j - 1]
            f["tau_des0_prev"][:] = tau_des0[j - 1]
            f["q_des_prev"][:] = run.q_des[j - 1]
            f["yp_des"][:] = yp_des[j]
            f["tau_des0"][:] = tau_des0[j]
            f["tau_prev"][:] = run.tau[j - 1]
            f["q_des"][:] = run.q_des[j]
            f["payload"][0] = fused.out["payload_new"][0]

        def fused_step(fused=fused) -> None:
            next_sample(fused)
            fused()

        out["python"][k] = time_call(python_step)[0] * 1e6
        out["fused_python"][k] = time_call(fused_step)[0] * 1e6
        replay, ports, i[0] = started(), KERNELS_BY_NAME[f"mmbc_step_k{k}"].inputs, 0  # the same pass every run
        out["fused_inputs"][k] = []
        for _ in range(n_samples - 1):
            next_sample(replay)
            out["fused_inputs"][k].append([replay.inp[p].copy() for p in ports])
            replay()
    return out


def run_figures(model: Model, vm_model: Model) -> dict:
    """Milliseconds per figure-2 run (2 s at 142 Hz, three controllers): each engine, compiled and VM.

    The scenario is parsed once: the runs time the simulation, not the validation of a file (about 0.7 ms).
    """
    sc = parse_scenario(scenario_file("fig2.toml"))

    def ms(m: Model, engine: str, repeats: int) -> float:
        return time_call(lambda: simulate(sc, model=m, engine=engine), repeats=repeats, min_time=0.2)[0] * 1e3

    return {"fig2_python_loop": ms(model, "python", 7), "fig2_compiled": ms(model, "fused", 7),
            "fig2_vm_python_loop": ms(vm_model, "python", 3), "fig2_vm": ms(vm_model, "fused", 3)}


def substep_figures(model: Model) -> dict[int, float]:
    """Milliseconds per figure-2 MMBC run (Python loop) for each number of RK4 sub-steps."""
    out = {}
    for n in SUBSTEPS:
        sc = parse_scenario(scenario_file("fig2.toml"),
                            overrides={"simulation.substeps": n, "controller.controllers": ["mmbc"]})
        out[n] = time_call(lambda sc=sc: simulate(sc, model=model, engine="python"), repeats=5, min_time=0.1)[0] * 1e3
    return out


_STARTUP = """
import time, numpy as np
t0 = time.perf_counter()
import mmbc_casadi
m = mmbc_casadi.load_model("puma560", backend="compiled")
m.inverse_dynamics(np.zeros(3), np.zeros(3), np.zeros(3), 1.0)
print(time.perf_counter() - t0)
"""


def estimator_figures(model: Model, repeats: int = 25) -> dict[str, float]:
    """Microseconds per sample of MMBC's estimator in the Python loop, for the variants of ``mmbc reproduce future``.

    The estimator's share: the figure-2 MMBC run minus the figure-2 SMBC run, per sample.  Each is the best of
    ``repeats`` runs, the two timed alternately, so that load on the machine counts as little as it can.
    """
    from mmbc_casadi.config.sweep import load_sweep
    from mmbc_casadi.studies.reproduce import FUTURE_JOINTS

    base = parse_scenario(scenario_file("fig2.toml"))
    _, banks = load_sweep(scenario_file("bank_size.toml"), seeds=1)
    variants = {f"joints {', '.join(map(str, j))}": {"estimator.measured_joints": j} for j in FUTURE_JOINTS}
    for bank in dict.fromkeys(tuple(c.labels["estimator.bank_kg"]) for c in banks):
        variants[f"bank {', '.join(f'{v:g}' for v in bank)} kg"] = {"estimator.bank_kg": list(bank)}
    samples = round(base.simulation.duration_s * base.simulation.sample_rate_hz) + 1

    smbc_sc = base.with_overrides({"controller.controllers": ["smbc"]})

    def seconds(sc: Scenario) -> float:
        t0 = time.perf_counter()
        simulate(sc, model=model, engine="python")
        return time.perf_counter() - t0

    out = {}
    for name, over in variants.items():
        sc = base.with_overrides({**over, "controller.controllers": ["mmbc"]})
        seconds(sc)  # warm-up
        pairs = [(seconds(sc), seconds(smbc_sc)) for _ in range(repeats)]
        out[name] = 1e6 * (min(p[0] for p in pairs) - min(p[1] for p in pairs)) / samples
    return out


def startup_figures() -> dict:
    """Cold start (generate the C, compile it into an empty cache), warm start (import + first step), and the
    first start after ``pip install .`` (the library built at install time, an empty cache), s."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "MMBC_CACHE_DIR": tmp, "MMBC_PREBUILT": "0"}
        t0 = time.perf_counter()
        files = generate.render(load_params("puma560"))
        generate_s = time.perf_counter() - t0

        def first_use() -> float:
            proc = subprocess.run([sys.executable, "-c", _STARTUP], capture_output=True, text=True, env=env,
                                  cwd=tempfile.gettempdir(), check=True)
            return float(proc.stdout.strip().splitlines()[-1])

        cold = first_use()
        warm = statistics.median(first_use() for _ in range(5))
    out = {"generate_s": generate_s, "cold_import_compile_first_step_s": cold, "warm_import_first_step_s": warm,
           "generated_c_bytes": len(files[f"{c_basename(load_params('puma560'))}.c"])}
    source = shipped("_generated", "generated").joinpath(f"{c_basename(load_params('puma560'))}.c").read_bytes()
    if compiler.installed_library(source, c_basename(load_params("puma560"))) is not None:
        with tempfile.TemporaryDirectory() as tmp:
            env = {**os.environ, "MMBC_CACHE_DIR": tmp, "MMBC_PREBUILT": "1"}
            out["installed_first_use_s"] = first_use()
    return out


def flag_figures(levels: tuple[str, ...] = ("-O1", "-O2", "-O3"),
                 inputs: dict[str, list[list[np.ndarray]]] | None = None) -> dict[str, dict[str, float]]:
    """Per optimisation level: seconds to compile the kernel library, and three kernels' C times (ns), with
    :func:`c_kernel_times`'s ``inputs``."""
    cc = compiler.find_compiler()
    if cc is None:
        return {}
    source = shipped("_generated", "generated") / f"{c_basename(load_params('puma560'))}.c"
    out = {}
    for opt in levels:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            compiler.build_library(cc, (opt, "-fPIC", "-shared"), source, Path(tmp) / "k.so")
            compile_s = time.perf_counter() - t0
        ns = c_kernel_times(0.2, opt, inputs=inputs)
        out[opt] = {"compile_s": compile_s, "plant_step_ns": ns["plant_step"], "mmbc_step_k3_ns": ns["mmbc_step_k3"],
                    "sample_mmbc_k3_ns": ns["sample_mmbc_k3"]}
    return out


def sweep_figures(cases_count: int = 64) -> dict:
    """Sweep throughput (cases/s): in-process, process pool and Dask on 1 and 2 workers, startup included."""
    from concurrent.futures import ProcessPoolExecutor

    from mmbc_casadi.config.sweep import load_sweep
    from mmbc_casadi.studies.sweeps import run_sweep

    spec = {"base": str(scenario_file("fig2.toml")), "seeds": cases_count // 4,
            "axes": {"payload.mass_kg": [0.9, 1.9, 2.9, 3.9]}}
    _, cases = load_sweep(spec)
    out: dict = {"cases": len(cases)}

    def timed(make: Callable[[], Any]) -> float:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            with make() as ex:
                run_sweep(cases, Path(tmp), ex if not isinstance(ex, _Serial) else None, progress=False)
            return time.perf_counter() - t0

    class _Serial:
        def __enter__(self) -> _Serial:
            return self

        def __exit__(self, *exc: object) -> None:
            return None

    serial = timed(_Serial)
    out["serial_cases_per_s"] = len(cases) / serial
    out["simulation_ms_per_case"] = 1e3 * serial / len(cases)
    for workers in (1, 2):
        wall = timed(lambda w=workers: ProcessPoolExecutor(max_workers=w))
        out[f"process_pool_{workers}_cases_per_s"] = len(cases) / wall
        out[f"process_pool_{workers}_overhead_ms_per_case"] = 1e3 * (wall * workers / len(cases)) - \
            out["simulation_ms_per_case"]
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        return out
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as lc, \
                Client(lc) as client:
            client.submit(lambda: 0).result()  # the cluster is up before the clock starts
            wall = timed(lambda client=client: _Using(client.get_executor()))
        out[f"dask_{workers}_cases_per_s"] = len(cases) / wall
        out[f"dask_{workers}_overhead_ms_per_case"] = 1e3 * (wall * workers / len(cases)) - \
            out["simulation_ms_per_case"]
    return out


class _Using:
    """An executor that a ``with`` block must not shut down (the Dask client owns it)."""

    def __init__(self, executor: Any) -> None:
        self.executor = executor

    def __enter__(self) -> Any:
        return self.executor

    def __exit__(self, *exc: object) -> None:
        return None


def kernel_table(model: Model, vm_model: Model, c_ns: dict[str, float]) -> list[dict]:
    """Per kernel: instructions, C ns/call, loader us/call, VM us/call (CasADi f(numpy))."""
    manifest = {k["name"]: k for k in model.kernels.manifest.get("kernels", [])}
    if model.backend == "compiled":
        manifest.update({k["name"]: k for k in analysis_manifest(model.params)[1]["kernels"]})
    rows = []
    rng = np.random.default_rng(0)
    for k in (*KERNELS, *ANALYSIS_KERNELS):
        ck, vk = model.kernels.fresh(k.name), vm_model.kernels.fresh(k.name)
        for port, buf in ck.inp.items():
            value = 0.1 + 0.01 * rng.standard_normal(buf.shape)
            buf[...] = value
            vk.inp[port][...] = value
        args = [vk.inp[p] for p in k.inputs]
        f = vk._f  # type: ignore[union-attr]
        loader, loader_iqr = time_call(ck)
        vm_t, vm_iqr = time_call(lambda f=f, args=args: f(*args), repeats=5)
        rows.append({"kernel": k.name, "instructions": manifest.get(k.name, {}).get("instructions"),
                     "c_ns": c_ns.get(k.name), "loader_us": loader * 1e6, "loader_iqr_us": loader_iqr * 1e6,
                     "vm_us": vm_t * 1e6, "vm_iqr_us": vm_iqr * 1e6})
    return rows


def machine_info() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "casadi": ca.__version__,
            "numpy": np.__version__, "compiler": compiler.find_compiler(),
            "cflags": " ".join(compiler.compiler_flags())}


def format_kernel_table(rows: list[dict]) -> str:
    lines = ["| kernel | instructions | C (ns/call) | Python via loader (us/call) | CasADi VM f(numpy) (us/call) "
             "| VM / loader |", "|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        c = f"{r['c_ns']:.0f}" if r["c_ns"] is not None else "n/a"
        lines.append(f"| {r['kernel']} | {r['instructions']} | {c} | {r['loader_us']:.2f} | {r['vm_us']:.1f} "
                     f"| {r['vm_us'] / r['loader_us']:.0f}x |")
    return "\n".join(lines)
