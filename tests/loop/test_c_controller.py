"""The controller in C (codegen/mmbc_controller.h) against the Python Controller, and mmbc export-c."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi import Controller
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.loop.export_c import config_header, export_files
from mmbc_casadi.sim.plant import Plant

CHECKOUT = Path(__file__).resolve().parents[2]


def python_run(model, scenario) -> np.ndarray:
    """Every sample's torque and estimate of the Python Controller against the package's plant, no torque noise."""
    ctrl = Controller.from_scenario(scenario, model=model)
    sim = scenario.simulation
    plant = Plant(model, np.radians(scenario.trajectory.start_deg), ctrl.dt, sim.substeps, sim.friction,
                  sim.quantization, np.zeros((ctrl.samples - 1, model.n)))
    q_des = ctrl.desired_motion[0]
    rows = []
    for k in range(ctrl.samples):
        tau = ctrl.step(plant.measure(q_des[k])).copy()
        rows.append([*tau, ctrl.estimate])
        plant.actuate(tau)
        if k < ctrl.samples - 1:
            plant.integrate(scenario.payload.mass_kg)
    return np.array(rows)


@pytest.mark.cold
@pytest.mark.skipif(shutil.which("make") is None or shutil.which("cc") is None, reason="needs make and cc")
def test_the_c_controller_equals_the_python_controller(model, tmp_path, kernel_cc):
    """``make -C codegen robot`` (committed files: generated/mmbc_config.h is figure 2's) runs the C controller in a
    stand-in robot loop; every sample's torque and estimate equal the Python Controller's to 1e-9."""
    from mmbc_casadi.studies import bench

    builds = tmp_path / "builds"
    proc = subprocess.run(["make", "-s", "-C", str(CHECKOUT / "codegen"), "robot", f"BUILD={tmp_path}",
                           "CFLAGS=-O0", f"CC={kernel_cc.command(builds)}"], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    c = np.array(json.loads(proc.stdout.strip().splitlines()[-1])["samples"])
    py = python_run(model, bench.example_scenario())
    assert c.shape == py.shape == (285, 4)
    np.testing.assert_allclose(c, py, rtol=0, atol=1e-9)
    assert abs(py[-1, 3] - 2.3) < 0.05  # the estimate found the payload


def test_the_committed_config_is_figure_2s(model):
    """generated/mmbc_config.h is config_header of figure 2's controller (what python -m mmbc_casadi.codegen
    writes), and a full-precision export differs from it only in the last digits of the computed constants."""
    from mmbc_casadi.studies import bench

    committed = (CHECKOUT / "generated" / "mmbc_config.h").read_text()
    ctrl = Controller.from_scenario(bench.example_scenario(), model=model)
    assert "#define MMBC_ARM puma560" in committed and "#define MMBC_K 3" in committed
    assert config_header(ctrl, "figure 2").splitlines()[:10] == committed.splitlines()[:10]


def test_export_c_writes_a_buildable_folder(tmp_path):
    out = tmp_path / "c"
    proc = subprocess.run([sys.executable, "-m", "mmbc_casadi", "export-c", "fig4", "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == ["mmbc_config.h", "mmbc_controller.c", "mmbc_controller.h", "mmbc_puma560.c", "mmbc_puma560.h"]
    assert (out / "mmbc_puma560.c").read_bytes() == (CHECKOUT / "generated" / "mmbc_puma560.c").read_bytes()
    again = subprocess.run([sys.executable, "-m", "mmbc_casadi", "export-c", "fig4", "--out", str(out)],
                           capture_output=True, text=True)
    assert again.returncode == 2 and "--force" in again.stderr
    bad = subprocess.run([sys.executable, "-m", "mmbc_casadi", "export-c", "fig4", "--out", str(tmp_path / "d"),
                          "--controller", "slotine-li"], capture_output=True, text=True)
    assert bad.returncode == 2 and "not one of the scenario's controllers" in bad.stderr
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize(("estimator", "settings", "message"), [
    ("slotine-li", None, r"^estimator: the C controller runs MMBC's bank only, not 'slotine-li'"),
    ("mmbc", {"estimator": {"bank_kg": [0.0, 1.0, 2.0, 3.0]}},
     r"^estimator: the C controller runs the default estimator configuration only: the bank must have K in"),
])
def test_what_the_c_controller_does_not_run_is_refused(model, estimator, settings, message):
    move = mmbc_casadi.Trajectory.rest_to_rest(np.zeros(3), np.radians([20.0, -10.0, 10.0]), 1.0)
    with pytest.raises(ValidationError, match=message):
        export_files(Controller(model, move, estimator=estimator, settings=settings))
