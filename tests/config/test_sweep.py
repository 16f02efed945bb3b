"""Sweeps: expansion, executors (serial, process pool, Dask), resume, failures, bad files."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from mmbc_casadi.config import sweep
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.studies.reproduce import scenario_file

SWEEP = {
    "base": {"simulation": {"duration_s": 1.0}, "trajectory": {"duration_s": 0.9}},
    "seeds": 2,
    "axes": {"payload.mass_kg": {"start": 0.9, "stop": 2.9, "step": 1.0}, "estimator.probability_floor": [1e-3]},
}


def metrics_of(out: Path, cases) -> dict[str, dict]:
    return {c.id: m["controllers"] for c, m in sweep.load_results(out, cases)}


def test_expansion_and_stable_ids():
    base, cases = sweep.load_sweep(SWEEP)
    assert len(cases) == 3 * 1 * 2
    assert [c.labels["payload.mass_kg"] for c in cases[::2]] == [0.9, 1.9, 2.9]
    assert [c.labels["seed"] for c in cases[:2]] == [0, 1]
    assert len({c.id for c in cases}) == len(cases)
    assert [c.id for c in sweep.load_sweep(SWEEP)[1]] == [c.id for c in cases]
    assert cases[0].scenario["simulation"]["duration_s"] == 1.0 == base["simulation"]["duration_s"]


def test_shipped_fig3_sweep():
    _, cases = sweep.load_sweep(scenario_file("fig3.toml"))
    assert sorted({c.labels["payload.mass_kg"] for c in cases}) == [0.9, 1.9, 2.9, 3.9, 4.9]


@pytest.fixture(scope="module")
def serial(tmp_path_factory, kernel_library):  # the pool's and the cluster's workers find the session's build
    out = tmp_path_factory.mktemp("serial")
    _, cases = sweep.load_sweep(SWEEP)
    res = sweep.run_sweep(cases, out, None, progress=False)
    assert res == {"done": len(cases), "skipped": 0, "failed": {}}
    return cases, metrics_of(out, cases)


def test_process_pool_equals_serial(serial, tmp_path):
    cases, expect = serial
    with ProcessPoolExecutor(max_workers=2) as pool:
        sweep.run_sweep(cases, tmp_path, pool, progress=False)
    assert metrics_of(tmp_path, cases) == expect


def test_dask_local_cluster_equals_serial(serial, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    cases, expect = serial
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as lc, \
            distributed.Client(lc) as client:
        sweep.run_sweep(cases, tmp_path, client.get_executor(), progress=False)
    assert metrics_of(tmp_path, cases) == expect


def test_interrupted_sweep_resumes_without_loss_or_duplicates(serial, tmp_path, monkeypatch):
    cases, expect = serial
    real = sweep._run_and_write
    calls = []

    def flaky(case, out, timeseries):
        if len(calls) == 3:
            raise KeyboardInterrupt  # the sweep is killed after three cases
        calls.append(case.id)
        return real(case, out, timeseries)

    monkeypatch.setattr(sweep, "_run_and_write", flaky)
    with pytest.raises(KeyboardInterrupt):
        sweep.run_sweep(cases, tmp_path, None, progress=False)
    assert len(sweep.load_results(tmp_path, cases)) == 3
    monkeypatch.setattr(sweep, "_run_and_write", real)
    res = sweep.run_sweep(cases, tmp_path, None, progress=False)
    assert res["skipped"] == 3 and res["done"] == len(cases) - 3
    assert metrics_of(tmp_path, cases) == expect
    assert sorted(p.name for p in (tmp_path / "cases").iterdir()) == sorted(c.id for c in cases)


@pytest.mark.usefixtures("kernel_library")  # the subprocess finds the session's build
def test_terminated_process_resumes(tmp_path):
    spec = tmp_path / "sweep.toml"
    spec.write_text(f'base = "{scenario_file("fig2.toml")}"\nseeds = 4\n[axes]\n"payload.mass_kg" = [0.9, 2.9]\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "mmbc_casadi", "sweep", str(spec), "--out", str(out), "--workers", "1",
           "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=tempfile.gettempdir(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("cases/*/metrics.json"))) < 2:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = len(list(out.glob("cases/*/metrics.json")))
    assert partial >= 2
    res = subprocess.run(cmd, cwd=tempfile.gettempdir(), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    _, cases = sweep.load_sweep(spec)
    assert len(sweep.load_results(out, cases)) == len(cases) == 8
    assert not list(out.rglob("*.tmp"))
    assert f"{len(cases) - partial} run, {partial} already done" in res.stdout or partial == len(cases)


@pytest.mark.usefixtures("kernel_library")  # the subprocess finds the session's build
def test_a_failing_case_is_recorded_and_counted(tmp_path):
    spec = {"base": {}, "axes": {"simulation.sample_rate_hz": [142.0, 5.0]}}  # 5 Hz diverges at run time
    _, cases = sweep.load_sweep(spec)
    res = sweep.run_sweep(cases, tmp_path, None, progress=False)
    assert res["done"] == 1 and len(res["failed"]) == 1
    err = json.loads(next(tmp_path.glob("cases/*/error.json")).read_text())
    assert "diverged" in err["error"] and err["labels"]["simulation.sample_rate_hz"] == 5.0
    (tmp_path / "s.toml").write_text('[axes]\n"simulation.sample_rate_hz" = [142.0, 5.0]\n')
    cli = subprocess.run([sys.executable, "-m", "mmbc_casadi", "sweep", str(tmp_path / "s.toml"), "--out",
                          str(tmp_path / "o"), "--workers", "1", "--no-progress"], capture_output=True, text=True,
                         cwd=tempfile.gettempdir(), timeout=300)
    assert cli.returncode == 11, cli.stderr  # 10 + one failed case


@pytest.mark.parametrize(("spec", "field"), [
    ({"axes": {"payload.mas_kg": [1.0]}}, "axes.payload.mas_kg"),
    ({"axes": {"payload.mass_kg": []}}, "axes.payload.mass_kg"),
    ({"axes": {"payload.mass_kg": [1.0, -2.0]}}, "payload.mass_kg"),
    ({"axes": {"payload.mass_kg": {"start": 1.0, "stop": 0.5, "step": 0.1}}}, "axes.payload.mass_kg"),
    ({"axes": {"payload.mass_kg": {"start": 1.0, "step": 0.1}}}, "axes.payload.mass_kg.stop"),
    ({"seeds": 0}, "seeds"),
    ({"seed": 3}, "seed"),
    ({"base": 5}, "base"),
    ({"base": {"paylod": {}}}, "paylod"),
])
def test_bad_sweep_files_are_rejected_before_running(spec, field, tmp_path):
    with pytest.raises(ValidationError) as err:
        sweep.load_sweep(spec)
    assert err.value.field == field, str(err.value)
