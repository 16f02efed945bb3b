"""The C closed-loop example, built by ``make -C codegen run`` from committed files: the loop in C alone against
the Python loop; and the estimator-cost figures of ``mmbc bench estimators``."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

import mmbc_casadi

CHECKOUT = Path(__file__).resolve().parents[2]


@pytest.mark.cold
@pytest.mark.skipif(shutil.which("make") is None or shutil.which("cc") is None, reason="needs make and cc")
def test_c_closed_loop_example_equals_python(model, tmp_path, kernel_cc):
    """``make -C codegen run`` builds codegen/closed_loop_example.c from generated/ alone (no Python step, the
    committed example_params.h); its loop must agree with the Python loop.  (``make -C codegen warnings``, the
    -Wall -Wextra -Werror compile of generated/*.c, runs in .ci/run: it doubles the compile time.)

    Make's own command compiles the example at -O0 and links it; the cold tests' compiler (``kernel_cc``) puts
    the session's library (the same numbers: no fast-math) in place of the generated C.
    """
    from mmbc_casadi.studies import bench

    builds = tmp_path / "builds"
    proc = subprocess.run(["make", "-s", "-C", str(CHECKOUT / "codegen"), "run", f"BUILD={tmp_path}",
                           "CFLAGS=-O0", f"CC={kernel_cc.command(builds)}"], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert kernel_cc.builds(builds) == 1
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    m = mmbc_casadi.simulate(bench.example_scenario(), model=model).metrics()["controllers"]["mmbc"]
    assert out["payload_estimate_final"] == pytest.approx(m["payload_estimate_kg"]["final"], abs=1e-9)
    assert out["rms_e2_deg"] == pytest.approx(m["joints"][1]["rms_error_deg"], abs=1e-9)
    assert out["lock_time_s"] == pytest.approx(m["payload_estimate_kg"]["lock_time_s"], abs=1e-12)


@pytest.mark.cold
def test_the_c_example_stops_on_a_non_finite_likelihood(model, tmp_path, kernel_cc, monkeypatch):
    """A NaN payload in the C example's plant makes the readings NaN: the example exits 1 naming the time.

    Built by ``bench.build_c_program`` at -O0, the session's library in place of the generated C (``kernel_cc``)."""
    import subprocess

    from mmbc_casadi.studies import bench

    header = bench.example_header(bench.example_scenario(), model)
    assert "#define PAYLOAD 2.3\n" in header
    builds = tmp_path / "builds"
    monkeypatch.setenv("MMBC_CC", kernel_cc.command(builds))
    exe = bench.build_c_program("closed_loop_example.c", {"example_params.h": header.replace(
        "#define PAYLOAD 2.3\n", "#define PAYLOAD NAN\n")}, tmp_path, opt="-O0")  # -O0: what kernel_cc answers
    assert kernel_cc.builds(builds) == 1
    res = subprocess.run([str(exe)], capture_output=True, text=True)
    assert res.returncode == 1 and res.stdout == ""
    assert res.stderr.startswith("error: t = 0.0070 s: a filter gave a non-finite likelihood")


@pytest.mark.cold
def test_the_kernel_bench_times_each_input_set_and_refuses_a_partial_one(model, tmp_path, kernel_cc, monkeypatch):
    """``bench.c_kernel_times`` (codegen/bench_kernels.c, built at -O0 against the session's library) times a
    kernel over several input sets, such as the samples of a run; a file that is not whole sets of the kernel's
    inputs stops it with a message naming the file."""
    import numpy as np

    from mmbc_casadi.errors import KernelError
    from mmbc_casadi.studies import bench

    monkeypatch.setenv("MMBC_CC", kernel_cc.command(tmp_path / "builds"))
    sets = [[np.full(model.n, v), np.array([m])] for v, m in ((0.0, 0.0), (0.5, 1.0), (1.0, 2.3))]  # q, payload
    ns = bench.c_kernel_times(1e-4, "-O0", inputs={"mass_matrix": sets})
    assert ns.keys() == {k.name for k in bench.KERNELS} and all(v > 0 for v in ns.values())
    with pytest.raises(KernelError, match=r"^bench_kernels: mmbc_puma560_mass_matrix.bin: not whole sets of the "
                       r"kernel's inputs \(or the path is too long\)$"):
        bench.c_kernel_times(1e-4, "-O0", inputs={"mass_matrix": [*sets, [np.zeros(model.n)]]})


def test_the_controller_step_figures():
    """mmbc bench controller: every step of a replayed run is timed (a distribution, no timed assertion)."""
    from mmbc_casadi.studies.bench_controller import controller_figures, format_controller_table

    figures = controller_figures({"puma560": "fig2"}, repeats=1)
    for way in ("fused", "kernels"):
        f = figures["puma560"][way]
        assert f["steps"] == 285 and f["K"] == 3
        assert 0 < f["median_us"] <= f["p99_us"] <= f["max_us"]
    table = format_controller_table(figures)
    assert "| puma560 | 3 | fused |" in table and "| puma560 | 3 | kernels |" in table


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs cc")
def test_the_c_controller_step_figures():
    """mmbc bench controller: the C controller's steps over a recorded run, timed one by one (a distribution)."""
    from mmbc_casadi.studies.bench_controller import c_controller_figures, format_c_controller_table

    figures = c_controller_figures({"puma560": "fig2"}, steps=2000)
    f = figures["puma560"]
    assert f["steps"] == 2000 and 0 < f["median_ns"] <= f["p99_ns"] <= f["p999_ns"] <= f["max_ns"]
    assert "| puma560 |" in format_c_controller_table(figures)
