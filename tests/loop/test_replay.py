"""The estimator on a recorded run: a log written by simulate() gives back the closed-loop run's estimates."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.loop.replay import Log, estimate_log, log_columns


@pytest.fixture(scope="module")
def fig4(model):
    return mmbc_casadi.simulate("fig4", model=model, controller__controllers=["mmbc", "smbc"])


@pytest.mark.parametrize("through_csv", [False, True])
def test_a_simulated_runs_log_gives_its_estimates(model, fig4, tmp_path, through_csv):
    log = fig4.log("mmbc")
    if through_csv:
        log = Log.read(log.write(tmp_path / "log.csv"), model.n)
    run = fig4.runs["mmbc"]
    est = estimate_log(model, log)
    tol = 1e-9 if through_csv else 1e-12  # degrees in the file: the radians come back to a few ulp
    np.testing.assert_allclose(est.payload_estimate, run.payload_estimate, rtol=0, atol=tol)
    np.testing.assert_allclose(est.probabilities, run.probabilities, rtol=0, atol=tol)


def test_the_cli_estimates_a_log(tmp_path):
    run = subprocess.run([sys.executable, "-m", "mmbc_casadi", "simulate", "fig4", "--out", str(tmp_path / "a"),
                          "--log", "mmbc", "--set", 'controller.controllers=["mmbc"]'], capture_output=True,
                         text=True)
    assert run.returncode == 0, run.stderr
    est = subprocess.run([sys.executable, "-m", "mmbc_casadi", "estimate", str(tmp_path / "a" / "log.csv"), "--arm",
                          "puma560", "--out", str(tmp_path / "b"), "--plot"], capture_output=True, text=True)
    assert est.returncode == 0, est.stderr
    rows = np.loadtxt(tmp_path / "b" / "estimate.csv", delimiter=",", skiprows=1)
    series = np.genfromtxt(tmp_path / "a" / "timeseries.csv", delimiter=",", names=True)
    np.testing.assert_allclose(rows[:, 1], series["payload_estimate_kg"], atol=1e-6)
    assert (tmp_path / "b" / "estimate.png").stat().st_size > 10_000


def test_bad_logs_are_named(model, tmp_path):
    header = ",".join(log_columns(3))
    cases = {"short.csv": (header + "\n" + ",".join(["0"] * 16) + "\n", r"expected at least two samples, got 1"),
             "head.csv": ("t_s,q1_deg\n0,0\n", r"expected the header t_s, q_meas1_deg, q_meas2_deg, \.\.\. \(16"),
             "rate.csv": (header + "\n" + "\n".join(",".join([str(t)] + ["0"] * 15) for t in (0, 0.1, 0.3)) + "\n",
                          r"column t_s: expected times from 0 s at a constant rate"),
             "nan.csv": (header + "\n" + "\n".join(",".join([str(t)] + ["nan"] * 15) for t in (0, 0.1)) + "\n",
                         r"row 2, column q_meas1_deg: not finite")}
    for name, (text, message) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(ValidationError, match=message):
            Log.read(tmp_path / name, 3)


def test_an_adaptive_law_cannot_run_on_a_log(model, fig4):
    with pytest.raises(ValidationError, match=r"^estimator: 'slotine-li' adapts inside its own torque law"):
        estimate_log(model, fig4.log("mmbc"), estimator="slotine-li")
    with pytest.raises(ValidationError, match=r"^controller: 'akf' is not one of the run's"):
        fig4.log("akf")
