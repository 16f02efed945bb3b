"""The command line: outputs, exit codes, and no traceback on bad input."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import tempfile

import pytest


def mmbc(*args):
    """Run the CLI from outside the checkout, so the installed package is what runs."""
    return subprocess.run([sys.executable, "-m", "mmbc_casadi", *args], capture_output=True, text=True,
                          cwd=tempfile.gettempdir(), timeout=600)


@pytest.mark.usefixtures("kernel_library")
def test_simulate_writes_metrics_and_timeseries(tmp_path, monkeypatch, capsys):
    """A shipped scenario by name, from a folder outside the checkout, with --plot.  In this process (the
    CLI's exit codes and messages in a process of its own: the tests below)."""
    from mmbc_casadi.cli import main

    out = tmp_path / "run"
    monkeypatch.chdir(tempfile.gettempdir())
    code = main(["simulate", "fig4", "--out", str(out), "--set", "simulation.duration_s=1.0",
                 "--set", "trajectory.duration_s=0.8", "--plot"])
    assert code == 0, capsys.readouterr().err
    m = json.loads((out / "metrics.json").read_text())
    assert m["scenario"]["simulation"]["duration_s"] == 1.0
    assert m["scenario"]["payload"]["events"] == [{"time_s": 0.6, "mass_kg": 0.0}]  # fig4.toml's drop
    assert (out / "plot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name in ("mmbc", "smbc", "smbc-informed"):
        c = m["controllers"][name]
        assert len(c["joints"]) == 3
        assert set(c["joints"][0]) == {"peak_abs_error_deg", "rms_error_deg", "final_error_deg"}
        assert set(c["payload_estimate_kg"]) == {"final", "lock_time_s", "hold_bias_kg", "hold_abs_error_kg"}
    rows = list(csv.DictReader((out / "timeseries.csv").open()))
    assert len(rows) == 3 * 143
    assert list(rows[0])[:2] == ["t_s", "controller"] and "p3" in rows[0] and "tau3_nm" in rows[0]
    assert rows[0]["p1"] != "" and rows[-1]["p1"] == ""  # probabilities for MMBC only


def test_bad_scenario_exits_2_with_one_line_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[estimator]\nbank_kg = [0.0]\n")
    out = tmp_path / "out"
    res = mmbc("simulate", str(bad), "--out", str(out))
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "estimator.bank_kg" in res.stderr
    assert "Traceback" not in res.stderr
    assert not out.exists()


def test_bad_set_value(tmp_path):
    res = mmbc("simulate", "--set", "payload.mass_kg=-3", "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and "payload.mass_kg" in res.stderr and "Traceback" not in res.stderr


def test_cli_bad_sweep_exits_2_and_writes_nothing(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text('[axes]\n"estimator.bank_kg" = [[0.0]]\n')
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "mmbc_casadi", "sweep", str(spec), "--out", str(out)],
                         capture_output=True, text=True, cwd=tempfile.gettempdir(), timeout=120)
    assert res.returncode == 2 and "estimator.bank_kg" in res.stderr and "Traceback" not in res.stderr
    assert not out.exists()


def test_version_list_and_required_out(capsys):
    """``mmbc --version`` is the installed distribution's; ``mmbc list`` names every shipped file; --out is
    required, as the README's usage line says."""
    from importlib import metadata

    from mmbc_casadi import cli
    from mmbc_casadi.config.scenario import shipped_files

    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"mmbc-casadi {metadata.version('mmbc-casadi')}"
    assert cli.main(["list"]) == 0
    listing = capsys.readouterr().out
    for name in shipped_files():
        assert f"  {name} " in listing
    assert "fig3           sweep" in listing and "fig4           scenario" in listing
    with pytest.raises(SystemExit) as exc:
        cli.main(["simulate", "fig2"])
    assert exc.value.code == 2 and "--out" in capsys.readouterr().err


def test_a_shipped_file_of_the_other_kind_is_named(tmp_path, capsys):
    from mmbc_casadi import cli

    assert cli.main(["simulate", "fig3", "--out", str(tmp_path / "o")]) == 2
    assert "mmbc sweep fig3" in capsys.readouterr().err
    assert cli.main(["sweep", "fig2", "--out", str(tmp_path / "o")]) == 2
    assert "mmbc simulate fig2" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_second_run_into_one_folder_is_refused_unless_forced(tmp_path, capsys, model):
    from mmbc_casadi import cli

    out = tmp_path / "run"
    args = ["simulate", "--out", str(out), "--set", "controller.controllers=['smbc']",
            "--set", "simulation.duration_s=1.0", "--set", "trajectory.duration_s=0.9"]
    assert cli.main(args) == 0
    first = (out / "metrics.json").read_bytes()
    capsys.readouterr()
    assert cli.main([*args, "--set", "payload.mass_kg=1.0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"mmbc: error: --out: {out} is not empty") and "--force" in err and err.count("\n") == 1
    assert (out / "metrics.json").read_bytes() == first
    assert cli.main([*args, "--set", "payload.mass_kg=1.0", "--force"]) == 0
    assert json.loads((out / "metrics.json").read_text())["scenario"]["payload"]["mass_kg"] == 1.0
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "timeseries.csv"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left
    (out / "notes.txt").write_text("mine")
    capsys.readouterr()
    assert cli.main([*args, "--force"]) == 2
    assert "holds what a run does not write (notes.txt)" in capsys.readouterr().err


def test_a_folder_named_like_an_output_file_is_refused_before_running(tmp_path, capsys):
    from mmbc_casadi import cli

    out = tmp_path / "run"
    (out / "metrics.json").mkdir(parents=True)
    assert cli.main(["simulate", "--out", str(out), "--force"]) == 2
    assert "holds what a run does not write (metrics.json)" in capsys.readouterr().err


def test_a_killed_writer_leaves_nothing_the_next_write_keeps(tmp_path):
    """SIGKILL while writing leaves the temporary folder of a dead process: the next write beside it removes it."""
    from mmbc_casadi.files import write_folder_atomic

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".run.partial-{dead.stdout.strip()}-abc"
    stale.mkdir()
    (stale / "timeseries.csv").write_bytes(b"x" * 1000)
    write_folder_atomic(tmp_path / "run", {"metrics.json": b"{}", "timeseries.csv": b"t_s\n"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    with pytest.raises(FileExistsError):
        write_folder_atomic(tmp_path / "run", {"metrics.json": b"{1}"})
    write_folder_atomic(tmp_path / "run", {"metrics.json": b"{1}"}, replace=True)
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == ["metrics.json"]  # the set, never a mix


def test_a_folder_does_not_shadow_a_shipped_name(tmp_path, monkeypatch):
    """After 'mmbc simulate fig2 --out fig2', 'fig2' in that folder is still the shipped scenario."""
    from pathlib import Path

    from mmbc_casadi.config.scenario import resolve_source, shipped_files

    monkeypatch.chdir(tmp_path)
    (tmp_path / "fig2").mkdir()
    assert resolve_source("fig2") == shipped_files()["fig2"]
    (tmp_path / "fig2").rmdir()
    (tmp_path / "fig2").write_text("")  # a file of that name is the user's, and wins
    assert resolve_source("fig2") == Path("fig2")


@pytest.mark.parametrize(("args", "needle"), [
    (["--cases", "5000000"], "--cases: at most 100000 (a sweep's limit), got 5000000"),
    (["--seeds", "10000000"], "argument --seeds: at most 1000, got 10000000"),
])
def test_reproduce_refuses_huge_counts_before_any_work(tmp_path, args, needle):
    res = mmbc("reproduce", "generalization", "--out", str(tmp_path / "o"), *args)
    assert res.returncode == 2 and needle in res.stderr and res.stderr.count("\n") == 1, res.stderr
    assert not (tmp_path / "o").exists()


def test_a_reader_that_closes_the_pipe_early_is_not_a_failure():
    """'mmbc list | head -1': the reader has what it wants; exit 0, nothing on stderr."""
    proc = subprocess.Popen([sys.executable, "-m", "mmbc_casadi", "list"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=tempfile.gettempdir())
    proc.stdout.close()  # before the command prints anything
    assert proc.wait(timeout=120) == 0
    assert proc.stderr.read() == b""


def test_module_class_imports_from_the_cwd_under_the_mmbc_script(tmp_path):
    """'module:Class' finds a module in the working directory under the installed 'mmbc' script, as under
    'python -m mmbc_casadi' (whose sys.path starts with the cwd)."""
    import shutil
    from pathlib import Path

    script = Path(sys.executable).parent / "mmbc"
    if not script.exists():
        script = Path(shutil.which("mmbc") or "")
    (tmp_path / "cwd_est.py").write_text("from mmbc_casadi.estimators.fixed import FixedEstimate\n\n\n"
                                         "class Est(FixedEstimate):\n    pass\n")
    (tmp_path / "s.toml").write_text("[payload]\nmass_kg = -1.0\n")  # refused after the plugin is found
    res = subprocess.run([str(script), "simulate", "s.toml", "--out", "o", "--set",
                          'controller.controllers=["cwd_est:Est"]', "--set", "payload.mass_kg=1.0", "--set",
                          "simulation.duration_s=1.0", "--set", "trajectory.duration_s=0.9"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "cwd_est:Est" in json.loads((tmp_path / "o" / "metrics.json").read_text())["controllers"]


def test_an_arm_for_a_study_that_draws_on_none_is_refused_before_running(tmp_path, capsys):
    """``--arm`` picks the generalization study's arm; with another study it is refused, exit 2, nothing written."""
    from mmbc_casadi import cli

    assert cli.main(["reproduce", "fig2", "--arm", "ur5", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--arm: only the generalization study draws on an arm, not 'fig2'" in err
    assert not (tmp_path / "o").exists()
