"""Sweeps: expansion, executors (serial, process pool, Dask), resume, failures, bad files."""

from __future__ import annotations

import importlib.resources
import importlib.util
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from mmbc_casadi import cli
from mmbc_casadi.config import sweep
from mmbc_casadi.config.scenario import load_scenario, scenario_file
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.loop.closed_loop import simulate
from mmbc_casadi.studies import sweeps

SWEEP = {
    "base": {"simulation": {"duration_s": 1.0}, "trajectory": {"duration_s": 0.9}},
    "seeds": 2,
    "axes": {"payload.mass_kg": {"start": 0.9, "stop": 2.9, "step": 1.0}, "estimator.probability_floor": [1e-3]},
}


def metrics_of(out: Path, cases) -> dict[str, dict]:
    return {c.id: m["controllers"] for c, m in sweeps.load_results(out, cases)}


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
    res = sweeps.run_sweep(cases, out, None, progress=False)
    assert res == {"done": len(cases), "skipped": 0, "failed": {}}
    return cases, metrics_of(out, cases)


def test_process_pool_equals_serial(serial, tmp_path):
    cases, expect = serial
    with ProcessPoolExecutor(max_workers=2) as pool:
        sweeps.run_sweep(cases, tmp_path, pool, progress=False)
    assert metrics_of(tmp_path, cases) == expect


def test_dask_local_cluster_equals_serial(serial, tmp_path):
    """The cases run by a Dask worker process, through the client's executor (one worker: several processes
    writing one sweep folder are test_process_pool_equals_serial's)."""
    distributed = pytest.importorskip("dask.distributed")
    cases, expect = serial
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as lc, \
            distributed.Client(lc) as client:
        sweeps.run_sweep(cases, tmp_path, client.get_executor(), progress=False)
    assert metrics_of(tmp_path, cases) == expect


def test_interrupted_sweep_resumes_without_loss_or_duplicates(serial, tmp_path, monkeypatch):
    cases, expect = serial
    real = sweeps._run_and_write
    calls = []

    def flaky(case, out, timeseries):
        if len(calls) == 3:
            raise KeyboardInterrupt  # the sweep is killed after three cases
        calls.append(case.id)
        return real(case, out, timeseries)

    monkeypatch.setattr(sweeps, "_run_and_write", flaky)
    with pytest.raises(KeyboardInterrupt):
        sweeps.run_sweep(cases, tmp_path, None, progress=False)
    assert len(sweeps.load_results(tmp_path, cases)) == 3
    monkeypatch.setattr(sweeps, "_run_and_write", real)
    res = sweeps.run_sweep(cases, tmp_path, None, progress=False)
    assert res["skipped"] == 3 and res["done"] == len(cases) - 3
    assert metrics_of(tmp_path, cases) == expect
    assert sorted(p.name for p in (tmp_path / "cases").iterdir()) == sorted(c.id for c in cases)


@pytest.mark.usefixtures("kernel_library")  # the subprocess finds the session's build
def test_terminated_process_resumes(tmp_path):
    spec = tmp_path / "sweep.toml"
    spec.write_text(f'base = "{scenario_file("fig2.toml")}"\nseeds = 4\n[axes]\n"payload.mass_kg" = [0.9, 2.9]\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "mmbc_casadi", "sweep", str(spec), "--out", str(out), "--workers", "1",
           "--no-progress", "--no-plot"]  # the figures: test_sweep_axis_names_and_no_seed_plot
    proc = subprocess.Popen(cmd, cwd=tempfile.gettempdir(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("cases/*/metrics.json"))) < 2:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = len(list(out.glob("cases/*/metrics.json")))
    assert partial >= 2
    # the same command, in a process that then says whether matplotlib was imported
    main = ("import sys; from mmbc_casadi.cli import main; code = main(sys.argv[1:]); "
            "print('matplotlib' in sys.modules); sys.exit(code)")
    res = subprocess.run([sys.executable, "-c", main, *cmd[3:]], cwd=tempfile.gettempdir(), capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0 and res.stdout.endswith("False\n"), res.stderr
    _, cases = sweep.load_sweep(spec)
    assert len(sweeps.load_results(out, cases)) == len(cases) == 8
    assert not list(out.rglob("*.tmp"))
    assert f"{len(cases) - partial} run, {partial} already done" in res.stdout or partial == len(cases)
    assert (out / "summary.md").is_file() and not list(out.glob("rms_vs_*"))  # --no-plot


RUNAWAY = Path(__file__).resolve().parent.parent / "helpers" / "runaway.py"


@pytest.mark.usefixtures("kernel_library")  # the subprocess finds the session's build
def test_a_failing_case_is_recorded_and_counted(tmp_path):
    failing = [["smbc"], [f"{RUNAWAY}:Runaway"]]  # the second diverges at run time
    spec = {"base": SHORT, "axes": {"controller.controllers": failing}}
    _, cases = sweep.load_sweep(spec)
    res = sweeps.run_sweep(cases, tmp_path, None, progress=False)
    assert res["done"] == 1 and len(res["failed"]) == 1
    err = json.loads(next(tmp_path.glob("cases/*/error.json")).read_text())
    assert "diverged" in err["error"] and err["labels"]["controller.controllers"] == failing[1]
    (tmp_path / "s.toml").write_text(f"[base.simulation]\nduration_s = 1.0\n[base.trajectory]\nduration_s = 0.9\n"
                                     f"[axes]\n\"controller.controllers\" = {json.dumps(failing)}\n")
    cli = subprocess.run([sys.executable, "-m", "mmbc_casadi", "sweep", str(tmp_path / "s.toml"), "--out",
                          str(tmp_path / "o"), "--workers", "1", "--no-progress", "--no-plot"], capture_output=True,
                         text=True, cwd=tempfile.gettempdir(), timeout=300)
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


CLI_REFUSED = [
    ('seeds = 3\n[axes]\n"simulation.seed" = [0, 5, 9]\n', "seeds: give either seeds = N or an axis over "
     "simulation.seed, not both"),
    ('[axes]\n"payload.mass_kg" = [1.0, 1.0, 1.0]\n', "axes.payload.mass_kg: the value 1.0 is repeated"),
    ('[axes]\n"payload.mass_kg" = [1, 1.0]\n', "axes.payload.mass_kg: the values 1 and 1.0"),
    ('[axes]\n"payload.mass_kg" = {start = "0", stop = "1", step = "0.5"}\n', "axes.payload.mass_kg.start"),
]


SHORT = SWEEP["base"]


def test_a_seed_range_gives_integer_seeds():
    _, cases = sweep.load_sweep({"axes": {"simulation.seed": {"start": 3, "stop": 7, "step": 2},
                                          "payload.mass_kg": [1.0, 2.0]}})
    assert [c.labels["seed"] for c in cases] == [3, 3, 5, 5, 7, 7]
    assert all(isinstance(c.labels["seed"], int) for c in cases)
    assert list(cases[0].labels) == ["payload.mass_kg", "seed"]


def test_an_axis_over_the_seed_runs_each_seed(tmp_path):
    _, cases = sweep.load_sweep({"base": SHORT, "axes": {"simulation.seed": [0, 5, 9]}})
    assert [c.labels for c in cases] == [{"seed": 0}, {"seed": 5}, {"seed": 9}]
    assert [c.scenario["simulation"]["seed"] for c in cases] == [0, 5, 9]
    assert len({c.id for c in cases}) == 3
    assert sweeps.run_sweep(cases, tmp_path, None, progress=False)["done"] == 3
    got = {c.id: m for c, m in sweeps.load_results(tmp_path, cases)}
    for case in cases:
        m = got[case.id]
        assert m["scenario"]["simulation"]["seed"] == case.labels["seed"] == m["case"]["labels"]["seed"]
    direct = simulate(load_scenario(SHORT, overrides={"simulation.seed": 5}))
    assert json.loads(json.dumps(direct.metrics()["controllers"])) == got[cases[1].id]["controllers"]
    assert got[cases[0].id]["controllers"] != got[cases[1].id]["controllers"]


@pytest.mark.parametrize(("content", "needle"), CLI_REFUSED)
def test_cli_refuses_seed_conflicts_repeats_and_string_ranges(content, needle, tmp_path, capsys):
    spec = tmp_path / "bad.toml"
    spec.write_text(content)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"mmbc: error: {needle}"), err
    assert not out.exists()


def test_cli_seed_conflict_in_a_subprocess(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text(CLI_REFUSED[0][0])
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "mmbc_casadi", "sweep", str(spec), "--out", str(out)],
                         capture_output=True, text=True, cwd=tempfile.gettempdir(), timeout=120)
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert res.stderr.startswith(f"mmbc: error: {CLI_REFUSED[0][1]}") and not out.exists()


def test_load_results_gives_each_case_its_metrics_as_run(serial, tmp_path):
    cases, expect = serial
    sweeps.run_sweep(cases[:2], tmp_path, None, progress=False, timeseries=True)
    got = sweeps.load_results(tmp_path, cases)
    assert [c.id for c, _ in got] == [c.id for c in cases[:2]]  # in sweep order, the unfinished left out
    assert got[1][1] == json.loads(json.dumps(sweeps.run_case(cases[1])["metrics"]))
    assert {c.id: m["controllers"] for c, m in got} == {c.id: expect[c.id] for c in cases[:2]}


def test_loading_sweep_files_imports_nothing_of_the_loop_or_the_studies():
    code = ("import sys, mmbc_casadi.config.sweep as s; s.load_sweep({'axes': {'payload.mass_kg': [1.0, 2.0]}}); "
            "print(sorted(m for m in sys.modules if m.startswith(('mmbc_casadi.loop', 'mmbc_casadi.studies'))))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert res.stdout.strip() == "[]"


def test_overlapping_axes_are_refused():
    with pytest.raises(ValidationError) as err:
        sweep.load_sweep({"axes": {"trajectory": [{"duration_s": 1.0}], "trajectory.duration_s": [1.2]}})
    assert err.value.field == "axes.trajectory.duration_s"


@pytest.mark.parametrize(("rng", "field"), [
    ({"start": "0", "stop": "1", "step": "0.5"}, "axes.payload.mass_kg.start"),
    ({"start": 0.0, "stop": "1", "step": 0.5}, "axes.payload.mass_kg.stop"),
    ({"start": 0.0, "stop": 1.0, "step": True}, "axes.payload.mass_kg.step"),
])
def test_ranges_of_strings_are_refused(rng, field):
    with pytest.raises(ValidationError) as err:
        sweep.load_sweep({"axes": {"payload.mass_kg": rng}})
    assert err.value.field == field and "expected a number" in str(err.value)


def test_read_timeseries_reads_back_what_the_run_wrote(tmp_path):
    scenario = load_scenario(SHORT)
    result = simulate(scenario)
    path = tmp_path / sweeps.TIMESERIES_CSV
    path.write_text(result.timeseries_csv())
    got = sweeps.read_timeseries(path)
    assert list(got) == list(result.runs)
    for name, run in result.runs.items():
        cols = got[name]
        assert np.allclose(cols["t_s"], run.t, rtol=0, atol=1e-6)
        for j in range(3):
            assert np.allclose(cols[f"e{j + 1}_deg"], np.degrees(run.error[:, j]), rtol=1e-8, atol=1e-12)
            assert np.allclose(cols[f"q{j + 1}_deg"], np.degrees(run.q[:, j]), rtol=1e-8)
        assert np.allclose(cols["payload_estimate_kg"], run.payload_estimate, rtol=1e-8, atol=1e-12)
        k = len(scenario["estimator"]["bank_kg"])
        probs = np.column_stack([cols[f"p{i + 1}"] for i in range(k)])
        if run.probabilities is None:
            assert np.isnan(probs).all()
        else:
            assert np.allclose(probs, run.probabilities, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(("axes", "field", "needle"), [
    ({"payload.mass_kg": [1.0, 1.0, 1.0]}, "axes.payload.mass_kg", "the value 1.0 is repeated"),
    ({"payload.mass_kg": [1, 1.0]}, "axes.payload.mass_kg", "the values 1 and 1.0"),
    ({"payload.mass_kg": [0.5, 2.0], "simulation.seed": [3, 3]}, "axes.simulation.seed", "the value 3 is repeated"),
    ({"estimator.bank_kg": [[0, 2.5, 5], [0.0, 2.5, 5.0]]}, "axes.estimator.bank_kg",
     "[0, 2.5, 5] and [0.0, 2.5, 5.0]"),
    ({"trajectory": [{"duration_s": 1.5}, {"duration_s": 1.5, "profile": "quintic"}]}, "axes.trajectory",
     "give the same scenario"),
])
def test_repeated_axis_values_are_refused(axes, field, needle):
    with pytest.raises(ValidationError) as err:
        sweep.load_sweep({"axes": axes})
    assert err.value.field == field, str(err.value)
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_seeds_1_with_an_axis_over_the_seed_is_accepted():
    _, cases = sweep.load_sweep({"seeds": 1, "axes": {"simulation.seed": [2, 4]}})
    assert [c.scenario["simulation"]["seed"] for c in cases] == [2, 4]


@pytest.mark.parametrize(("spec", "seeds"), [
    ({"seeds": 3, "axes": {"simulation.seed": [0, 1]}}, None),
    ({"axes": {"simulation.seed": [0, 1]}}, 2),  # the --seeds override
    ({"seeds": 2, "axes": {"simulation": [{"seed": 4}, {"seed": 8}]}}, None),
])
def test_seeds_and_an_axis_over_the_seed_are_refused(spec, seeds):
    with pytest.raises(ValidationError) as err:
        sweep.load_sweep(spec, seeds=seeds)
    assert err.value.field == "seeds"
    assert "give either seeds = N or an axis over simulation.seed, not both" in str(err.value)
    assert "\n" not in str(err.value)


# --- sweep folders, signals, schedulers, limits (issue 13) ----------------------------------------------

TWO = {"base": SHORT, "axes": {"payload.mass_kg": [0.9, 2.9]}}


@pytest.mark.parametrize("content", [b"", b'{"controllers": {', b"{}", b"[]", b'{"case": {"id": "x"}}'])
def test_bad_finished_cases_are_run_again_on_resume(content, tmp_path):
    _, cases = sweep.load_sweep(TWO)
    sweeps.run_sweep(cases, tmp_path, None, progress=False)
    good = json.loads((sweeps.case_folder(tmp_path, cases[1]) / "metrics.json").read_text())
    (sweeps.case_folder(tmp_path, cases[1]) / "metrics.json").write_bytes(content)
    assert [c.id for c, _ in sweeps.load_results(tmp_path, cases)] == [cases[0].id]  # never counted, never a crash
    res = sweeps.run_sweep(cases, tmp_path, None, progress=False)
    assert res == {"done": 1, "skipped": 1, "failed": {}}
    assert sweeps.load_results(tmp_path, cases)[1][1] == good


def test_a_rerun_with_timeseries_writes_the_missing_series(tmp_path):
    _, cases = sweep.load_sweep(TWO)
    sweeps.run_sweep(cases, tmp_path, None, progress=False)
    assert not list(tmp_path.glob("cases/*/timeseries.csv"))
    res = sweeps.run_sweep(cases, tmp_path, None, progress=False, timeseries=True)
    assert res["done"] == 2 and len(list(tmp_path.glob("cases/*/timeseries.csv"))) == 2
    assert sweeps.run_sweep(cases, tmp_path, None, progress=False, timeseries=True)["skipped"] == 2


def test_a_second_sweep_in_the_same_folder_is_refused(tmp_path):
    _, cases = sweep.load_sweep(TWO)
    with sweeps.sweep_lock(tmp_path), pytest.raises(ValidationError, match=r"another sweep \(pid \d+\) is running"):
        sweeps.run_sweep(cases, tmp_path, None, progress=False)
    assert not (tmp_path / "cases").exists()
    assert sweeps.run_sweep(cases, tmp_path, None, progress=False)["done"] == 2  # released with its holder


def test_cli_refuses_a_folder_of_something_else_or_another_sweep(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text('[base.simulation]\nduration_s = 1.0\n[base.trajectory]\nduration_s = 0.9\n'
                    '[axes]\n"payload.mass_kg" = [0.9]\n')
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert cli.main(["sweep", str(spec), "--out", str(other), "--workers", "1", "--no-progress"]) == 2
    assert "is not a sweep's folder" in capsys.readouterr().err
    out = tmp_path / "out"
    (out / "index.json").parent.mkdir()
    (out / "index.json").write_text('[{"id": "0123456789abcdef"}]')
    assert cli.main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--no-progress"]) == 2
    assert "holds another sweep" in capsys.readouterr().err and not (out / "cases").exists()


def test_too_many_cases_are_refused_with_the_limit():
    with pytest.raises(ValidationError, match=rf"^axes: 1000000 cases is more than the {sweep.MAX_CASES} a sweep "):
        sweep.load_sweep({"axes": {"payload.mass_kg": {"start": 0.0, "stop": 9.99, "step": 0.01},
                                   "simulation.seed": {"start": 0, "stop": 999, "step": 1}}})
    with pytest.raises(ValidationError, match=rf"^axes.simulation.seed: 200000 values is more than the "
                       rf"{sweep.MAX_CASES} "):
        sweep.load_sweep({"axes": {"simulation.seed": {"start": 0, "stop": 199999, "step": 1}}})


def test_validation_reports_progress():
    seen = []
    _, cases = sweep.load_sweep({"axes": {"payload.mass_kg": [0.5, 1.0, 1.5]}}, progress=lambda d, t: seen.append(d))
    assert seen[-1] == 3 == len(cases) and seen == sorted(seen)


@pytest.mark.usefixtures("kernel_library")
def test_sigint_stops_a_sweep_at_once_without_worker_tracebacks_and_it_resumes(tmp_path):
    # enough cases (about 15 ms each, two workers) not to be over before the signal, also if this process stalls
    cases = 60
    spec = tmp_path / "sweep.toml"
    spec.write_text(f'base = "{scenario_file("fig2.toml")}"\nseeds = {cases}\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "mmbc_casadi", "sweep", str(spec), "--out", str(out), "--workers", "2",
           "--no-progress", "--no-plot"]
    # SIGINT as a terminal gives it: a suite started in the background (`.ci/run &`) hands its children SIG_IGN
    proc = subprocess.Popen(cmd, cwd=tempfile.gettempdir(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.time() + 60
        while time.time() < deadline and not list(out.glob("cases/*/metrics.json")):
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C does: the parent and its workers
        t0 = time.time()
        _, err = proc.communicate(timeout=20)
        stopped = time.time() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and stopped < 5, (proc.returncode, stopped, err)
    assert "Traceback" not in err and err.strip().endswith("rerun the same command to resume"), err
    done = len(list(out.glob("cases/*/metrics.json")))
    assert 1 <= done < cases
    res = subprocess.run(cmd, cwd=tempfile.gettempdir(), capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and f"{cases - done} run, {done} already done" in res.stdout, res.stderr


@pytest.mark.skipif(importlib.util.find_spec("distributed") is None, reason="no Dask: pip install -e '.[distributed]'")
@pytest.mark.parametrize("reply", [None, b"HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\nhi"])
def test_a_scheduler_that_is_not_dask_gives_one_line_and_exit_2(reply, tmp_path):
    """A listener on 127.0.0.1 that never answers, or answers as an HTTP server: no hang, no traceback (Dask is
    imported by the CLI's process only)."""
    import socket
    import threading

    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    port = listener.getsockname()[1]
    conns = []

    def serve():
        while True:
            try:
                conn, _ = listener.accept()
            except OSError:
                return
            conns.append(conn)
            if reply:
                conn.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    spec = tmp_path / "s.toml"
    spec.write_text("")
    try:
        t0 = time.time()
        res = subprocess.run([sys.executable, "-m", "mmbc_casadi", "sweep", str(spec), "--out", str(tmp_path / "o"),
                              "--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "0.5"],
                             capture_output=True, text=True, timeout=60, cwd=tempfile.gettempdir())
    finally:
        listener.close()
        for c in conns:
            c.close()
    assert res.returncode == 2 and time.time() - t0 < 30, res.stderr
    assert res.stderr.startswith(f"mmbc: error: --scheduler: no Dask scheduler answered at tcp://127.0.0.1:{port} "
                                 "within 0.5 s") and res.stderr.count("\n") == 1, res.stderr


def test_a_shipped_sweep_is_named_from_anywhere(tmp_path, monkeypatch):
    """``load_sweep("fig3")`` from a folder that holds no such file reads the shipped sweep."""
    monkeypatch.chdir(tmp_path)
    base, cases = sweep.load_sweep("fig3", quick=True)
    assert len(cases) == 2 and base["trajectory"]["duration_s"] == 1.5


FIXED_PLUGIN = ("from mmbc_casadi.estimators.fixed import FixedEstimate\n\n\n"
                "class Est(FixedEstimate):\n    fused_kernel = None\n")


def _plugin_sweep(folder: Path, inline: bool) -> Path:
    """A sweep file in ``folder`` naming ``est_v.py:Est`` (beside it) in its base, inline or in a base file."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "est_v.py").write_text(FIXED_PLUGIN)
    table = '[base.controller]\ncontrollers = ["est_v.py:Est"]\n'
    if not inline:
        (folder / "base.toml").write_text('[controller]\ncontrollers = ["est_v.py:Est"]\n')
        table = 'base = "base.toml"\n'
    (folder / "s.toml").write_text(f'{table}[axes]\n"payload.mass_kg" = [1.0, 2.0]\n')
    return folder / "s.toml"


@pytest.mark.parametrize("inline", [True, False])
def test_plugin_paths_are_the_sweep_files_folders_not_the_cwds(tmp_path, monkeypatch, inline):
    """An inline [base]'s plugin path is the sweep file's folder's, as a base file's is: a stranger est_v.py in the
    cwd is not imported, and the case names an absolute path (a Dask worker in another folder finds it)."""
    _plugin_sweep(tmp_path / "study", inline)
    (tmp_path / "est_v.py").write_text("raise RuntimeError('the stranger in the cwd')\n")
    monkeypatch.chdir(tmp_path)
    _, cases = sweep.load_sweep(Path("study") / "s.toml")
    names = cases[0].resolve().controller.controllers
    assert names == (f"{tmp_path / 'study' / 'est_v.py'}:Est",)
    monkeypatch.chdir("/")
    assert cases[1].resolve().controller.controllers == names


def test_case_ids_follow_the_content_of_the_files_not_their_spelling(tmp_path, monkeypatch):
    """Editing the plugin or the arm file gives new ids (a resume runs the cases again); naming the same sweep by
    its absolute path, or from another folder, gives the same ids."""
    path = _plugin_sweep(tmp_path / "study", inline=True)
    arm = Path(str(importlib.resources.files("mmbc_casadi.arm.data") / "puma560.toml"))
    (tmp_path / "study" / "arm.toml").write_text(arm.read_text())
    path.write_text(path.read_text().replace("[base.controller]", '[base]\nmodel = "arm.toml"\n[base.controller]'))
    monkeypatch.chdir(tmp_path / "study")
    ids = [c.id for c in sweep.load_sweep("s.toml")[1]]
    monkeypatch.chdir(tmp_path)
    assert [c.id for c in sweep.load_sweep(path)[1]] == ids
    assert [c.id for c in sweep.load_sweep(Path("study") / ".." / "study" / "s.toml")[1]] == ids
    (tmp_path / "study" / "est_v.py").write_text(FIXED_PLUGIN + "# edited\n")
    after_plugin = [c.id for c in sweep.load_sweep(path)[1]]
    assert not set(after_plugin) & set(ids)
    (tmp_path / "study" / "arm.toml").write_text(arm.read_text() + "\n# edited\n")
    assert not set(c.id for c in sweep.load_sweep(path)[1]) & set(after_plugin)
