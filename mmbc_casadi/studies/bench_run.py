"""``mmbc bench``: every table of :mod:`.bench` (and of :mod:`.bench_controller`, :mod:`.arm_scaling`) in one run.

The run sits above the modules it calls, so :mod:`.arm_scaling`, which times with :mod:`.bench`'s
functions, and :mod:`.bench` form no import cycle.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mmbc_casadi.errors import ValidationError
from mmbc_casadi.files import write_atomic
from mmbc_casadi.kernels.declaration import FUSED_BANK_SIZES
from mmbc_casadi.model import load_model
from mmbc_casadi.studies import arm_scaling
from mmbc_casadi.studies.bench import (
    BANK_SIZES,
    WHAT,
    c_kernel_times,
    estimator_figures,
    flag_figures,
    format_kernel_table,
    fused_inputs,
    kernel_table,
    machine_info,
    run_c_example,
    run_figures,
    startup_figures,
    step_figures,
    substep_figures,
    sweep_figures,
)
from mmbc_casadi.studies.bench_controller import (
    c_controller_figures,
    controller_figures,
    format_c_controller_table,
    format_controller_table,
)


def run(what: str, as_json: Path | None) -> int:
    """Print the tables of ``what`` (one of :data:`~.bench.WHAT`) and write them as JSON to ``as_json`` if given.

    Returns
    -------
    int
        The exit status, 0.

    Raises
    ------
    ValidationError
        ``what`` is not one of :data:`~.bench.WHAT`.
    """
    if what not in WHAT:
        raise ValidationError("what", f"got {what!r}; allowed: {', '.join(WHAT)}")
    model = load_model("puma560", backend="compiled")
    vm_model = load_model("puma560", backend="vm")  # builds (or reads) a kernel only when a table runs it
    res: dict = {"machine": machine_info()}
    # the fused steps over a replayed run's samples, for every C timing of them (the kernel, step and flag tables)
    steps = step_figures(model, BANK_SIZES if what in ("scaling", "all") else (3,)) if what in (
        "kernels", "steps", "startup", "scaling", "all") else {}
    inputs = fused_inputs(steps)
    c_ns = c_kernel_times(inputs=inputs, analysis=True) if what in ("kernels", "steps", "scaling", "all") else {}
    if what in ("kernels", "all"):
        res["kernels"] = kernel_table(model, vm_model, c_ns)
        print(format_kernel_table(res["kernels"]))
        q0, qd0 = np.radians([10.0, -60.0, 120.0]), np.array([0.5, -0.3, 0.8])
        drift, e0 = model.energy_drift(q0, qd0, 2.3)
        res["energy_drift_j"] = {"drift": drift, "energy": e0}
        print(f"\nenergy drift of an unforced, frictionless 1 s run (RK4 x 10 at 142 Hz, 2.3 kg, from "
              f"q = (10, -60, 120) deg): {drift:.2e} J of {e0:.3f} J\n")
    if what in ("steps", "all"):
        example = run_c_example(model)
        res["step_us"] = {"python": steps["python"][3], "fused_python": steps["fused_python"][3],
                          "fused_c": c_ns["mmbc_step_k3"] / 1e3, "sample_c": c_ns["sample_mmbc_k3"] / 1e3,
                          "sample_c_in_loop": example["sample_ns"] / 1e3}
        res["c_example"] = example
        s = res["step_us"]
        print("| one MMBC control step, K = 3 (controller + bank) | us |\n|---|---:|")
        print(f"| Python loop (kernels per filter) | {s['python']:.1f} |\n| fused kernel called from Python "
              f"| {s['fused_python']:.2f} |\n| fused kernel from C (bench driver) | {s['fused_c']:.2f} |\n"
              f"| whole sample (sample_mmbc_k3: + measurement, saturation, plant) from C | {s['sample_c']:.2f} |\n"
              f"| whole sample inside the C closed-loop example | {s['sample_c_in_loop']:.2f} |")
        print("\nC closed-loop example (figure 2, no torque noise): final a_hat "
              f"{example['payload_estimate_final']:.4f} kg, lock {example['lock_time_s']:.3f} s, "
              f"joint-2 RMS {example['rms_e2_deg']:.4f} deg\n")
    if what in ("controller", "all"):
        res["controller_step_us"] = controller_figures()
        print(format_controller_table(res["controller_step_us"]) + "\n")
        res["c_controller_step_ns"] = c_controller_figures()
        print(format_c_controller_table(res["c_controller_step_ns"]) + "\n")
    if what in ("runs", "all"):
        runs = run_figures(model, vm_model)
        res["run_ms"] = runs
        res["speedup_vs_vm"] = runs["fig2_vm"] / runs["fig2_compiled"]
        res["speedup_vs_vm_python_loop"] = runs["fig2_vm_python_loop"] / runs["fig2_python_loop"]
        print("| figure-2 run, 2 s at 142 Hz, RK4 x 10, three controllers | compiled C (ms) | ms per controller "
              "| same loop, CasADi VM (ms) | speed-up |\n|---|---:|---:|---:|---:|")
        for key, vm_key, label in (("fig2_compiled", "fig2_vm", "fused engine: one kernel per sample"),
                                   ("fig2_python_loop", "fig2_vm_python_loop", "Python loop: kernels per part")):
            print(f"| {label} | {runs[key]:.1f} | {runs[key] / 3:.1f} | {runs[vm_key]:.0f} "
                  f"| {runs[vm_key] / runs[key]:.0f}x |")
        print()
    if what in ("startup", "all"):
        res["startup"] = startup_figures()
        res["flags"] = flag_figures(inputs=inputs)
        st = res["startup"]
        print(f"| start | s |\n|---|---:|\n| generate the C from the model | {st['generate_s']:.2f} |\n"
              "| cold: import, compile into an empty cache, first call | "
              f"{st['cold_import_compile_first_step_s']:.2f} |\n"
              f"| warm: import, load the cached library, first call | {st['warm_import_first_step_s']:.2f} |")
        if "installed_first_use_s" in st:
            print(f"| after pip install: import, load the installed library, first call | "
                  f"{st['installed_first_use_s']:.2f} |")
        print()
        print("| flags | compile the kernel library (s) | plant_step (ns) | mmbc_step_k3 (ns) | sample_mmbc_k3 (ns) |\n"
              "|---|---:|---:|---:|---:|")
        for opt, f in res["flags"].items():
            print(f"| {opt} | {f['compile_s']:.1f} | {f['plant_step_ns']:.0f} | {f['mmbc_step_k3_ns']:.0f} "
                  f"| {f['sample_mmbc_k3_ns']:.0f} |")
        print()
    if what in ("scaling", "all"):
        res["bank_size"] = {str(k): {"python_us": steps["python"][k], "fused_python_us": steps["fused_python"][k],
                                     "fused_c_us": c_ns[f"mmbc_step_k{k}"] / 1e3} for k in FUSED_BANK_SIZES}
        res["substeps_ms"] = {str(k): v for k, v in substep_figures(model).items()}
        print("| bank size K | Python loop (us/step) | fused from Python (us/step) | fused in C (us/step) |\n"
              "|---:|---:|---:|---:|")
        for k, v in res["bank_size"].items():
            print(f"| {k} | {v['python_us']:.1f} | {v['fused_python_us']:.2f} | {v['fused_c_us']:.2f} |")
        print("\n| RK4 sub-steps per period | figure-2 MMBC run, Python loop (ms) |\n|---:|---:|")
        for k, v in res["substeps_ms"].items():
            print(f"| {k} | {v:.1f} |")
        res["arms"] = arm_scaling.figures()
        print(f"\nThe arms (machine: {res['machine']['cpu']}, {res['machine']['cores']} cores):\n")
        print(arm_scaling.format_tables(res["arms"]))
        print(f"\nGrowth of the symbolic size: {arm_scaling.exponent_note(res['arms'])}")
    if what in ("sweep", "all"):
        sw = res["sweep"] = sweep_figures()
        print(f"\n| sweep of {sw['cases']} figure-2 cases | cases/s | overhead per case (ms) |\n|---|---:|---:|")
        print(f"| in this process, one after another | {sw['serial_cases_per_s']:.1f} | "
              f"(simulation: {sw['simulation_ms_per_case']:.1f} ms per case) |")
        for kind, label in (("process_pool", "process pool"), ("dask", "Dask LocalCluster")):
            for w in (1, 2):
                if f"{kind}_{w}_cases_per_s" in sw:
                    print(f"| {label}, {w} worker{'s' if w > 1 else ''} | {sw[f'{kind}_{w}_cases_per_s']:.1f} | "
                          f"{sw[f'{kind}_{w}_overhead_ms_per_case']:.1f} |")
    if what in ("estimators", "all"):
        est = res["estimator_us_per_sample"] = estimator_figures(model)
        print("\n| MMBC estimator variant (`mmbc reproduce future`) | estimator cost, Python loop (us/sample) |\n"
              "|---|---:|")
        for name, us in est.items():
            print(f"| {name} | {us:.1f} |")
    flat = {"step_us.python": res.get("step_us", {}).get("python"),
            "step_us.fused_c": res.get("step_us", {}).get("fused_c"),
            "run_ms.fig2_compiled": res.get("run_ms", {}).get("fig2_compiled"),
            "run_ms.fig2_vm": res.get("run_ms", {}).get("fig2_vm"), "speedup_vs_vm": res.get("speedup_vs_vm")}
    res["summary"] = {k: v for k, v in flat.items() if v is not None}
    if as_json is not None:
        write_atomic(as_json, (json.dumps(res, indent=2) + "\n").encode())
        print(f"\nwrote {as_json}")
    return 0
