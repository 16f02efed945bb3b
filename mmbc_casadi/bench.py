"""Benchmarks that print figures: ``mmbc bench kernels``.

Each figure is a median over repeated timing runs after a warm-up; spreads are the
interquartile range.  Ratios are between figures measured in the same run.
"""

from __future__ import annotations

import json
import platform
import shlex
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np

from . import codegen, compiler
from .kernels import KERNELS
from .params import load_params
from .runtime import load_kernels


def time_call(fn: Callable[[], object], repeats: int = 7, min_time: float = 0.05) -> tuple[float, float]:
    """Median and interquartile range of the seconds per call of ``fn``."""
    fn()
    n = 1
    while True:  # calls per timing run, so one run lasts about min_time
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        if time.perf_counter() - t0 >= min_time / 4 or n >= 1 << 22:
            break
        n *= 2
    n = max(1, int(n * (min_time / 4) / max(time.perf_counter() - t0, 1e-9)))
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        runs.append((time.perf_counter() - t0) / n)
    q = statistics.quantiles(runs, n=4) if len(runs) > 1 else [runs[0]] * 3
    return statistics.median(runs), q[2] - q[0]


def c_kernel_times(min_seconds: float = 0.2) -> dict[str, float]:
    """Nanoseconds per call of every kernel, timed by the C driver in ``codegen/``."""
    params = load_params("puma560")
    cc = compiler.find_compiler()
    if cc is None:
        return {}
    gen = codegen.shipped("_generated", "generated")
    base = codegen.c_basename(params)
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        (t / "kernel.c").write_bytes(gen.joinpath(f"{base}.c").read_bytes())
        (t / "kernel_header.h").write_bytes(gen.joinpath(f"{base}.h").read_bytes())
        (t / "kernel_list.h").write_text("".join(f"X({k.name})\n" for k in KERNELS))
        (t / "bench.c").write_bytes(codegen.shipped("_csrc", "codegen").joinpath("bench_kernels.c").read_bytes())
        flags = [f for f in compiler.compiler_flags() if f not in ("-shared", "-fPIC")]
        cmd = [*shlex.split(cc), *flags, "-I", tmp, str(t / "bench.c"), str(t / "kernel.c"),
               "-o", str(t / "bench"), "-lm"]
        subprocess.run(cmd, check=True, capture_output=True)
        out = subprocess.run([str(t / "bench"), str(min_seconds)], check=True, capture_output=True, text=True).stdout
    return {name: float(ns) for name, ns in (line.split() for line in out.splitlines())}


def kernel_table() -> list[dict]:
    """Per kernel: instructions, C ns/call, loader us/call, VM us/call (CasADi f(numpy))."""
    params = load_params("puma560")
    compiled = load_kernels(params, "auto")
    vm = load_kernels(params, "vm")
    c_ns = c_kernel_times()
    manifest = {k["name"]: k for k in compiled.manifest.get("kernels", [])}
    rows = []
    for k in KERNELS:
        ck, vk = compiled[k.name], vm[k.name]
        for port, buf in ck.inp.items():
            buf[...] = 0.1
            vk.inp[port][...] = 0.1
        args = [vk.inp[p] for p in k.inputs]
        f = vk._f  # type: ignore[union-attr]
        loader, loader_iqr = time_call(ck)
        vm_t, vm_iqr = time_call(lambda f=f, args=args: f(*args), repeats=5)
        rows.append({
            "kernel": k.name,
            "instructions": manifest.get(k.name, {}).get("instructions"),
            "c_ns": c_ns.get(k.name),
            "loader_us": loader * 1e6, "loader_iqr_us": loader_iqr * 1e6,
            "vm_us": vm_t * 1e6, "vm_iqr_us": vm_iqr * 1e6,
        })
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
    return {"cpu": cpu, "python": platform.python_version(), "casadi": ca.__version__, "numpy": np.__version__,
            "compiler": compiler.find_compiler(), "cflags": " ".join(compiler.compiler_flags())}


def format_kernel_table(rows: list[dict]) -> str:
    lines = ["| kernel | SX instructions | C (ns/call) | Python via loader (us/call) | CasADi VM f(numpy) (us/call) "
             "| VM / loader |", "|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        c = f"{r['c_ns']:.0f}" if r["c_ns"] is not None else "n/a"
        lines.append(f"| {r['kernel']} | {r['instructions']} | {c} | {r['loader_us']:.2f} | {r['vm_us']:.1f} "
                     f"| {r['vm_us'] / r['loader_us']:.0f}x |")
    return "\n".join(lines)


def run(what: str, as_json: Path | None) -> int:
    results: dict = {"machine": machine_info()}
    if what in ("kernels", "all"):
        rows = kernel_table()
        results["kernels"] = rows
        print(format_kernel_table(rows))
    if as_json is not None:
        codegen.write_atomic(as_json, (json.dumps(results, indent=2) + "\n").encode())
        print(f"wrote {as_json}")
    return 0
