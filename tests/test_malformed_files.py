"""Malformed scenario and sweep files through the CLI: exit 2, one line, no traceback, nothing written."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from mmbc_casadi import cli, validate
from mmbc_casadi.errors import ValidationError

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
    (S, b"[simulation]\nplant = \"mujoco\"\n", "simulation.plant: 'mujoco' needs a URDF arm"),
    (S, b"model = \"ur5\"\n[simulation]\nmujoco_friction = \"stiction\"\n", "simulation.mujoco_friction"),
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
    (S, b"[payload]\nmass_kg = 1" + b"0" * 400 + b"\n", "payload.mass_kg"),
    (S, b"[simulation]\nduration_s = 120.0\nsample_rate_hz = 10000.0\n", "more than the 500000 a run may have"),
    (S, b"[simulation]\nduration_s = 0.003\n[trajectory]\nduration_s = 0.002\n", "shorter than one control period"),
    (S, b"[simulation]\nduration_s = 1.003\n[trajectory]\nduration_s = 0.9\n[payload]\n"
        b"events = [{time_s = 1.002, mass_kg = 0.0}]\n", "after the last control sample"),
    (S, b"[controller]\nnatural_frequency_rad_s = 300.0\n", "makes the sampled loop unstable"),
    (W, b"[axes]\n\"controller.natural_frequency_rad_s\" = [15.0, 200.0]\n", "sampled loop unstable"),
    (W, b"[axes]\n\"payload.mas_kg\" = [1.0]\n", "axes.payload.mas_kg"),
    (W, b"[axes]\n\"payload.mass_kg\" = []\n", "axes.payload.mass_kg"),
    (W, b"[axes]\n\"payload.mass_kg\" = [1.0, -2.0]\n", "payload.mass_kg"),
    (W, b"[axes]\n\"payload.mass_kg\" = {start = 1.0, stop = 0.5, step = 0.1}\n", "axes.payload.mass_kg"),
    (W, b"seeds = 0\n", "seeds"),
    (W, b"base = \"missing.toml\"\n", "cannot read"),
    (W, b"[axes]\n\"estimator.bank_kg\" = [[0.0]]\n", "estimator.bank_kg"),
    (W, b"[axes\n", "not valid TOML"),
]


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


VALIDATOR_MESSAGES = [
    (lambda: validate.number("x", "heavy"), "x: expected a number, got str 'heavy'"),
    (lambda: validate.number("x", True), "x: expected a number, got bool True"),
    (lambda: validate.number("x", None), "x: expected a number, got NoneType None"),
    (lambda: validate.number("x", math.nan), "x: must be finite, got nan"),
    (lambda: validate.number("x", -math.inf, 0.0), "x: must be finite, got -inf"),
    (lambda: validate.number("x", -10**400), "x: must be finite, got an integer of 401 digits"),
    (lambda: validate.number("x", -1, 0.0, 10.0, unit="kg"), "x: must be in [0, 10] kg, got -1"),
    (lambda: validate.number("x", 0, 0.0, 2.0, open_low=True, unit="s"), "x: must be in (0, 2] s, got 0"),
    (lambda: validate.number("x", 1.0, 0.0, 1.0, open_high=True), "x: must be in [0, 1), got 1"),
    (lambda: validate.number("x", -0.5, 0.0), "x: must be >= 0, got -0.5"),
    (lambda: validate.number("x", 0.0, 0.0, open_low=True, unit="kg"), "x: must be > 0 kg, got 0"),
    (lambda: validate.number("x", 3.0, high=2.0), "x: must be <= 2, got 3"),
    (lambda: validate.integer("n", 2.0, 1, 10), "n: expected an integer, got float 2.0"),
    (lambda: validate.integer("n", False, 0, 1), "n: expected an integer, got bool False"),
    (lambda: validate.integer("n", 0, 1, 1000), "n: must be in [1, 1000], got 0"),
    (lambda: validate.integer("n", -1, 0), "n: must be >= 0, got -1"),
    (lambda: validate.boolean("b", 1), "b: expected true or false, got 1"),
    (lambda: validate.one_of("p", "quintc", ("quintic", "cubic")),
     "p: got 'quintc' (did you mean 'quintic'?); allowed: quintic, cubic"),
    (lambda: validate.one_of("p", 3, ("quintic", "cubic")), "p: got 3; allowed: quintic, cubic"),
    (lambda: validate.items("v", "abc"), "v: expected a list, got str 'abc'"),
    (lambda: validate.items("v", [1, 2], 3), "v: expected 3 values, got 2"),
    (lambda: validate.items("v", [], min_len=1), "v: expected at least 1 values, got 0"),
    (lambda: validate.numbers("v", [1.0, "a"]), "v[1]: expected a number, got str 'a'"),
    (lambda: validate.numbers("v", [1.0, 20.0], low=0.0, high=10.0, unit="kg"), "v[1]: must be in [0, 10] kg, got 20"),
    (lambda: validate.vector("q", "abc", 3), "q: expected 3 numbers, got 'abc'"),
    (lambda: validate.vector("q", [[0.0], [0.0], [0.0]], 3), "q: expected shape (3,), got (3, 1)"),
    (lambda: validate.vector("q", [0.0, math.inf, 0.0], 3), "q: must be finite, got [0.0, inf, 0.0]"),
]


_BOUND = st.floats(-1e3, 1e3) | st.just(-math.inf) | st.just(math.inf)


@settings(max_examples=300, deadline=None)
@given(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=3), _BOUND, _BOUND,
       st.booleans(), st.booleans())
def test_number_returns_a_value_in_range_or_raises_one_line(value, low, high, open_low, open_high):
    try:
        x = validate.number("f", value, low, high, open_low=open_low, open_high=open_high, unit="kg")
    except ValidationError as exc:
        assert str(exc).startswith("f: ") and "\n" not in str(exc)
        return
    assert math.isfinite(x) and low <= x <= high
    assert not (open_low and x == low) and not (open_high and x == high)


@pytest.mark.parametrize(("call", "message"), VALIDATOR_MESSAGES, ids=[m for _, m in VALIDATOR_MESSAGES])
def test_validator_messages(call, message):
    with pytest.raises(ValidationError) as err:
        call()
    assert str(err.value) == message and err.value.field == message.split(":", 1)[0]


def test_validators_return_canonical_types():
    assert type(validate.number("x", 2)) is float and validate.number("x", 0.0, 0.0) == 0.0
    assert validate.integer("n", 2**63 - 1, 0, 2**63 - 1) == 2**63 - 1
    assert validate.numbers("v", (1, 2.5)) == [1.0, 2.5] and validate.items("v", (1, "a")) == [1, "a"]
    assert validate.vector("q", (1, 2, 3), 3).dtype == float


# --- inputs that are not regular files, output paths, --set, options (issue 13) -------------------------


def _one_line(capsys, needle):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mmbc: error: ") and "Traceback" not in err, err
    assert needle in err, err


@pytest.mark.parametrize("kind", [S, W])
def test_devices_fifos_and_huge_files_are_refused_without_reading_them(kind, tmp_path, capsys):
    import os

    from mmbc_casadi.files import MAX_INPUT_BYTES

    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # no writer: reading it would block forever
    huge = tmp_path / "huge.toml"
    huge.write_bytes(b"#" * (MAX_INPUT_BYTES + 1))
    for path, needle in (("/dev/zero", "not a regular file (a character device)"), (fifo, "(a FIFO)"),
                         (huge, f"larger than the {MAX_INPUT_BYTES} bytes allowed"), (tmp_path, "(a folder)")):
        out = tmp_path / "out"
        args = ["simulate", str(path), "--out", str(out)] if kind == S else ["sweep", str(path), "--out", str(out),
                                                                              "--workers", "1", "--no-progress"]
        assert cli.main(args) == 2
        _one_line(capsys, needle)
        assert not out.exists()


@pytest.mark.parametrize(("setting", "needle"), [
    ("payload.mass_kg=1.0\nsimulation.seed = 3", "--set: one FIELD=VALUE per --set, on one line"),
    ("payload.mass_kg=1.0\r", "got a line break"),
    ("payload mass=1.0", "--set: 'payload mass' is not a field name"),
    ("model=foo.toml", "model: unknown model '/"),  # the path made absolute, the cwd's: '/.../foo.toml'
    ("model=3", "model: got 3"),
])
def test_bad_set_values_are_refused(setting, needle, tmp_path, capsys):
    assert cli.main(["simulate", "--set", setting, "--out", str(tmp_path / "o")]) == 2
    _one_line(capsys, needle)
    assert not (tmp_path / "o").exists()


def _outs(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    return [(afile, "is a file, not a folder"), (Path("/dev/null"), "is a character device, not a folder"),
            (afile / "sub", f"is under {afile}, which is a file")]


@pytest.mark.parametrize("command", ["simulate", "reproduce", "sweep"])
def test_an_unusable_out_is_refused_before_running(command, tmp_path, capsys, monkeypatch):
    from mmbc_casadi.loop import closed_loop

    monkeypatch.setattr(closed_loop, "simulate", None)  # any run would fail: nothing may run
    spec = tmp_path / "s.toml"
    spec.write_text("")
    for out, _ in _outs(tmp_path):
        args = {"simulate": ["simulate"], "reproduce": ["reproduce", "fig2", "--no-progress"],
                "sweep": ["sweep", str(spec), "--workers", "1", "--no-progress"]}[command]
        assert cli.main([*args, "--out", str(out)]) == 2
        _one_line(capsys, f"--out: {out} ")
    assert (tmp_path / "afile").read_text() == "x"


def test_bench_json_and_codegen_out_are_checked_before_running(tmp_path, capsys):
    from mmbc_casadi import codegen

    assert cli.main(["bench", "kernels", "--json", str(tmp_path)]) == 2
    _one_line(capsys, f"--json: {tmp_path} is a folder, not a file")
    (tmp_path / "afile").write_text("x")
    assert cli.main(["bench", "kernels", "--json", str(tmp_path / "afile" / "x.json")]) == 2
    _one_line(capsys, "afile is a file, not a folder")
    assert codegen.checked_main(["--out", "/dev/null"]) == 2
    err = capsys.readouterr().err
    assert err == "error: --out: /dev/null is a character device, not a folder\n"


def test_workers_have_an_upper_bound(tmp_path, capsys):
    from mmbc_casadi.cli import MAX_WORKERS

    with pytest.raises(SystemExit) as stop:
        cli.main(["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"), "--workers", str(MAX_WORKERS + 1)])
    assert stop.value.code == 2
    _one_line(capsys, f"argument --workers: at most {MAX_WORKERS} (one per CPU)")


_SWEEP_KEYS = st.sampled_from(["base", "seeds", "axes", "description", "seed", "axis"])
_VALUES = st.recursive(st.none() | st.booleans() | st.integers(-3, 5) | st.floats(-2.0, 12.0) | st.text(max_size=4),
                       lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner,
                                                                                   max_size=3), max_leaves=6)
_AXES = st.dictionaries(st.sampled_from(["payload.mass_kg", "simulation.seed", "estimator.bank_kg", "payload",
                                         "controller.damping_ratio", "payload.mas_kg"]),
                        _VALUES | st.fixed_dictionaries({"start": _VALUES, "stop": _VALUES, "step": _VALUES}),
                        max_size=2)


@settings(max_examples=60, deadline=None)
@given(st.dictionaries(_SWEEP_KEYS, _VALUES, max_size=3), _AXES)
@example({"base": {"\n": None}}, {})  # a key with a newline was echoed raw: a two-line message
def test_any_sweep_mapping_loads_or_raises_one_line(raw, axes):
    from mmbc_casadi.config.sweep import MAX_CASES, load_sweep

    spec = {**raw, "axes": axes} if axes else raw
    try:
        _, cases = load_sweep(spec)
    except ValidationError as exc:
        assert str(exc).startswith(f"{exc.field}: ") and "\n" not in str(exc)
        return
    assert 1 <= len(cases) <= MAX_CASES and len({c.id for c in cases}) == len(cases)
