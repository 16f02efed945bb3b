"""`mmbc reproduce --quick` end to end into a temporary folder."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from mmbc_casadi.studies.reproduce import STUDIES


def _finite(obj) -> bool:
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_finite(v) for v in obj)
    if isinstance(obj, float):
        return math.isfinite(obj)
    return True


@pytest.mark.usefixtures("kernel_library")  # the subprocess finds the session's build
def test_reproduce_quick_writes_every_study(tmp_path):
    out = tmp_path / "results"
    res = subprocess.run([sys.executable, "-m", "mmbc_casadi", "reproduce", "--quick", "--no-progress",
                          "--out", str(out)], capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "| study | paper's claim | measured | holds |" in res.stdout
    for study in STUDIES:
        folder = out / study
        summary = (folder / "summary.md").read_text()
        assert "| paper's claim | measured | holds |" in summary
        if study not in ("estimators", "future"):  # tables only
            assert (folder / f"{study}.png").stat().st_size > 10_000
            assert (folder / f"{study}.svg").is_file()
    for study in ("fig2", "fig4"):
        m = json.loads((out / study / "metrics.json").read_text())
        assert set(m["controllers"]) == {"mmbc", "smbc", "smbc-informed"} and _finite(m["controllers"])
        assert (out / study / "timeseries.csv").stat().st_size > 0
    for study in ("fig3", "trajectories"):
        index = json.loads((out / study / "index.json").read_text())
        assert index
        for row in index:
            m = json.loads((out / study / "cases" / row["id"] / "metrics.json").read_text())
            assert _finite(m["controllers"])
            for c in m["controllers"].values():
                assert {"rms_error_deg", "peak_abs_error_deg", "final_error_deg"} <= set(c["joints"][1])
