"""Malformed scenario and sweep files through the CLI: exit 2, one line, no traceback, nothing written."""

from __future__ import annotations

import pytest

from mmbc_casadi import cli

S = "scenario"
W = "sweep"
# (kind, file content, a field or text the one-line message must name)
MALFORMED = [
    (S, b"[payload]\nmass_kg = -1.0\n", "payload.mass_kg"),
    (S, b"[payload]\nmass_kg = nan\n", "payload.mass_kg"),
    (S, b"[payload]\nmass_kg = inf\n", "payload.mass_kg"),
    (S, b"[payload]\nmas_kg = 1.0\n", "did you mean 'mass_kg'"),
    (S, b"[paylaod]\nmass_kg = 1.0\n", "did you mean 'payload'"),
    (S, b"[payload]\nmass_kg = \"2.3\"\n", "payload.mass_kg"),
    (S, b"[payload]\nevents = [{time_s = 0.9, mass_kg = 0.0}, {time_s = 0.3, mass_kg = 1.0}]\n", "events[1].time_s"),
    (S, b"[payload]\nevents = [{time_s = 9.0, mass_kg = 0.0}]\n", "events[0].time_s"),
    (S, b"[payload]\nevents = [{time_s = 0.5, mass_kg = -1.0}]\n", "events[0].mass_kg"),
    (S, b"[simulation]\nsample_rate_hz = 0\n", "simulation.sample_rate_hz"),
    (S, b"[simulation]\nsample_rate_hz = 1e7\n", "simulation.sample_rate_hz"),
    (S, b"[simulation]\nsubsteps = 0\n", "simulation.substeps"),
    (S, b"[simulation]\nduration_s = -1.0\n", "simulation.duration_s"),
    (S, b"[simulation]\nseed = -4\n", "simulation.seed"),
    (S, b"[simulation]\nquantization = 1\n", "simulation.quantization"),
    (S, b"[simulation]\ntorque_noise = -0.1\n", "simulation.torque_noise"),
    (S, b"[trajectory]\nstart_deg = [0.0, -300.0, 135.0]\n", "trajectory.start_deg[1]"),
    (S, b"[trajectory]\nend_deg = [0.0, 0.0]\n", "trajectory.end_deg"),
    (S, b"[trajectory]\nduration_s = 0.0\n", "trajectory.duration_s"),
    (S, b"[trajectory]\nprofile = \"quintik\"\n", "did you mean 'quintic'"),
    (S, b"[trajectory]\nduration_s = 0.3\n[simulation]\nduration_s = 1.0\n", "N m"),  # beyond the torque limits
    (S, b"[controller]\nnatural_frequency_rad_s = -3.0\n", "controller.natural_frequency_rad_s"),
    (S, b"[controller]\ncontrollers = [\"mmbc\", \"mmbc\"]\n", "controller.controllers"),
    (S, b"[controller]\ncontrollers = [\"lqr\"]\n", "controller.controllers[0]"),
    (S, b"[estimator]\nbank_kg = [2.5]\n", "estimator.bank_kg"),
    (S, b"[estimator]\nbank_kg = [0.0, 2.5, 2.5]\n", "estimator.bank_kg"),
    (S, b"[estimator]\nprobability_floor = 0.4\n", "estimator.probability_floor"),
    (S, b"[estimator]\nprobability_floor = 0.0\n", "estimator.probability_floor"),
    (S, b"[estimator]\nreading = \"relative\"\n", "estimator.reading"),
    (S, b"[estimator]\nprocess_noise = [1.0]\n", "estimator.process_noise"),
    (S, "description = 'caf\u00e9'\n".encode("latin-1"), "not UTF-8"),
    (S, b"[payload]\nmass_kg = ", "not valid TOML"),
    (S, b"[payload\n", "not valid TOML"),
    (S, b"model = \"puma600\"\n", "model"),
    (W, b"[axes]\n\"payload.mas_kg\" = [1.0]\n", "axes.payload.mas_kg"),
    (W, b"[axes]\n\"payload.mass_kg\" = []\n", "axes.payload.mass_kg"),
    (W, b"[axes]\n\"payload.mass_kg\" = [1.0, -2.0]\n", "payload.mass_kg"),
    (W, b"[axes]\n\"payload.mass_kg\" = {start = 1.0, stop = 0.5, step = 0.1}\n", "axes.payload.mass_kg"),
    (W, b"seeds = 0\n", "seeds"),
    (W, b"base = \"missing.toml\"\n", "cannot read"),
    (W, b"[axes]\n\"estimator.bank_kg\" = [[0.0]]\n", "estimator.bank_kg"),
    (W, b"[axes\n", "not valid TOML"),
]


def test_the_table_is_large_enough():
    assert len(MALFORMED) >= 30


@pytest.mark.parametrize(("kind", "content", "needle"), MALFORMED, ids=[f"{k}-{i}" for i, (k, _, _) in
                                                                        enumerate(MALFORMED)])
def test_malformed_file_exits_2_with_one_line(kind, content, needle, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    out = tmp_path / "out"
    args = ["simulate", str(path), "--out", str(out)] if kind == S else ["sweep", str(path), "--out", str(out),
                                                                         "--workers", "1", "--no-progress"]
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mmbc: error: "), err
    assert needle in err
    assert "Traceback" not in err
    assert not out.exists()
