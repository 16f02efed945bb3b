"""What a run gives back: timeseries.csv, Result.to_pandas, Result.plot, and the package's public names."""

from __future__ import annotations

import csv
import io
import re
import sys

import numpy as np
import pytest

import mmbc_casadi

EVERY = ["mmbc", "mmbc-centroid", "slotine-li", "akf", "imm", "smbc", "smbc-informed"]


@pytest.fixture(scope="module")
def every(model):
    """A figure-4 run (the drop at 0.6 s) of every built-in controller."""
    return mmbc_casadi.simulate("fig4", model=model, controller__controllers=EVERY)


def test_a_shipped_scenario_by_name_from_any_folder(model, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    a = mmbc_casadi.simulate("fig4", model=model, controller__controllers=["smbc"])
    assert a.scenario.payload.events[0].time_s == 0.6 and a.scenario.controller.fixed_estimate_kg == 2.3
    assert mmbc_casadi.parse_scenario("fig4.toml") == mmbc_casadi.parse_scenario("fig4")
    (tmp_path / "fig4.toml").write_text("[payload]\nmass_kg = 1.0\n")  # a file of the user's wins
    assert mmbc_casadi.parse_scenario("fig4.toml").payload.mass_kg == 1.0
    assert set(mmbc_casadi.shipped_files()) >= {"fig2", "fig3", "fig4", "trajectories", "bank_size"}


def test_timeseries_csv(every):
    text = every.timeseries_csv()
    rows = list(csv.DictReader(io.StringIO(text)))
    n = len(every.runs["mmbc"].t)
    assert len(rows) == len(EVERY) * n
    head = next(csv.reader(io.StringIO(text)))
    for col in ("q_des1_deg", "q_des3_deg", "qdot_des2_deg_s", "offset_estimate_m", "p30"):
        assert col in head
    mm = [r for r in rows if r["controller"] == "mmbc"]
    assert [float(r["t_s"]) for r in mm] == every.runs["mmbc"].t.tolist()  # full precision, read back exactly
    assert mm[1]["t_s"] == repr(1 / 142.0)
    assert all("." in r["payload_true_kg"] or "e" in r["payload_true_kg"] for r in rows)  # "2.3", "0.0": floats
    q_des, qd_des = every.desired()
    assert [float(r["q_des2_deg"]) for r in mm] == np.degrees(q_des[:, 1]).tolist()
    assert [float(r["qdot_des2_deg_s"]) for r in mm] == np.degrees(qd_des[:, 1]).tolist()
    centroid = [r for r in rows if r["controller"] == "mmbc-centroid"]
    run = every.runs["mmbc-centroid"]
    assert [float(r["offset_estimate_m"]) for r in centroid] == run.offset_estimate.tolist()
    assert [float(r["p30"]) for r in centroid] == run.probabilities[:, 29].tolist()
    assert mm[0]["p4"] == "" and mm[0]["offset_estimate_m"] == "" and mm[0]["p3"] != ""
    assert {r["p1"] for r in rows if r["controller"] in ("akf", "slotine-li", "smbc")} == {""}


def test_to_pandas(every, monkeypatch):
    pd = pytest.importorskip("pandas")
    df = every.to_pandas()
    assert isinstance(df, pd.DataFrame) and len(df) == len(EVERY) * len(every.runs["mmbc"].t)
    assert list(df["controller"].cat.categories) == EVERY
    assert df.loc[df.controller == "mmbc", "e2_deg"].to_numpy().tolist() == \
        np.degrees(every.runs["mmbc"].error[:, 1]).tolist()
    assert df.loc[df.controller == "akf", "p1"].isna().all()
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError, match=r"mmbc-casadi\[pandas\]"):
        every.to_pandas()


def test_plot_has_every_controller(every):
    import matplotlib.pyplot as plt

    from mmbc_casadi.loop.plotting import STYLE, label

    fig = every.plot()  # writing it: test_cli's --plot, and save_figure's own test
    try:
        fig.draw_without_rendering()  # every artist draws
        titles = [ax.get_title() for ax in fig.axes]
        assert sum("hypothesis probabilities" in t for t in titles) == 3  # mmbc, mmbc-centroid, imm
        payload = next(ax for ax in fig.axes if ax.get_title().startswith("payload"))
        texts = [t.get_text() for t in payload.get_legend().get_texts()]
        assert any(t.startswith("true payload") for t in texts)
        for name in EVERY:
            if name != "smbc-informed":  # its â is the true payload, drawn as the band
                assert f"â, {label(name, every.scenario)}" in texts
        errors = fig.axes[0]
        for line, name in zip(errors.get_lines(), EVERY):
            assert line.get_color() == STYLE[name]["color"]
    finally:
        plt.close(fig)


def test_one_style_per_controller():
    from mmbc_casadi.loop import plotting
    from mmbc_casadi.studies import figures

    assert set(plotting.STYLE) >= set(EVERY)
    assert figures.STYLE is plotting.STYLE
    looks = [(s["color"], str(s["linestyle"])) for s in plotting.STYLE.values()]
    assert len(set(looks)) == len(looks) and len({c for c, _ in looks}) == len(looks)


def test_public_names():
    for name in ("Result", "Run", "Scenario", "ValidationError", "SimulationError", "KernelError", "MMBCError",
                 "Estimator", "Model", "simulate", "load_model", "parse_scenario", "load_scenario"):
        assert name in mmbc_casadi.__all__ and getattr(mmbc_casadi, name) is not None
    from mmbc_casadi.errors import ValidationError
    from mmbc_casadi.loop.results import Result

    assert mmbc_casadi.Result is Result and mmbc_casadi.ValidationError is ValidationError


@pytest.fixture(scope="module")
def short(model):
    """A one-second run of one controller: what the output checks are tried on."""
    return mmbc_casadi.simulate("fig2", model=model, controller__controllers=["smbc"], simulation__duration_s=1.0,
                                trajectory__duration_s=0.9)


def _special(tmp_path, kind: str):
    """Something at ``tmp_path / kind`` that an output must never replace; None where it cannot be made here."""
    import os
    import stat

    path = tmp_path / kind
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "device":  # a /dev/null of its own: the machine's is never touched
        try:
            os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        except PermissionError:
            return None
    elif kind == "symlink":
        (tmp_path / "target.png").write_bytes(b"mine")
        path.symlink_to(tmp_path / "target.png")
    elif kind == "symlink to a device":
        path.symlink_to("/dev/null")
    else:  # a folder
        path.mkdir()
    return path


SPECIAL = ["fifo", "device", "symlink", "symlink to a device", "folder"]


@pytest.mark.parametrize("kind", SPECIAL)
def test_plot_refuses_to_replace_anything_but_a_file(short, tmp_path, kind):
    """Issue 32: ``Result.plot(path)`` makes the CLI's output checks before drawing: it replaces no device,
    FIFO, symlink or folder (as root, ``plot("/dev/null")`` once replaced the machine's /dev/null)."""
    import os

    path = _special(tmp_path, kind)
    if path is None:
        pytest.skip("making a device node needs root")
    before = os.lstat(path)
    with pytest.raises(mmbc_casadi.ValidationError, match=f"^path: {re.escape(str(path))} is a ") as err:
        short.plot(path)
    assert "\n" not in str(err.value)
    after = os.lstat(path)
    assert (after.st_ino, after.st_mode) == (before.st_ino, before.st_mode)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file left


@pytest.mark.parametrize("kind", SPECIAL[:4])
def test_write_refuses_a_folder_that_is_not_a_runs(short, tmp_path, kind):
    """``Result.write(out)`` checks ``out`` as the CLI checks ``--out``: a device, a FIFO or a symlink (to a
    folder too) is refused, and ``replace=True`` replaces only a folder holding a run's regular files."""
    import os

    path = _special(tmp_path, kind)
    if path is None:
        pytest.skip("making a device node needs root")
    with pytest.raises(mmbc_casadi.ValidationError, match=f"^out: {re.escape(str(path))}") as err:
        short.write(path, replace=True)
    assert "\n" not in str(err.value) and os.path.lexists(path)
    folder = tmp_path / "folder"
    folder.mkdir()
    (tmp_path / "link").symlink_to(folder, target_is_directory=True)
    with pytest.raises(mmbc_casadi.ValidationError, match="is a symlink, not a folder"):
        short.write(tmp_path / "link")
    assert (tmp_path / "link").is_symlink()


def test_write_replaces_only_a_runs_own_files(short, tmp_path):
    run = tmp_path / "run"
    short.write(run)
    with pytest.raises(mmbc_casadi.ValidationError, match=r"is not empty .*replace=True"):
        short.write(run)
    (run / "plot.png").write_bytes(b"png")  # mmbc simulate --plot's figure is a run's file
    assert sorted(p.name for p in short.write(run, replace=True)) == ["metrics.json", "timeseries.csv"]
    (run / "timeseries.csv").unlink()
    (run / "timeseries.csv").symlink_to(tmp_path / "elsewhere.csv")
    with pytest.raises(mmbc_casadi.ValidationError, match=r"holds what a run does not write \(timeseries.csv\)"):
        short.write(run, replace=True)
    assert (run / "timeseries.csv").is_symlink()


@pytest.mark.parametrize("bad", [5, 1.5, b"out", ["out"]])
def test_write_and_plot_refuse_a_path_that_is_not_one(short, bad):
    from mmbc_casadi.errors import ValidationError

    with pytest.raises(ValidationError, match=r"^out: expected a folder path, got "):
        short.write(bad)
    with pytest.raises(ValidationError, match=r"^path: expected a file path or None, got "):
        short.plot(bad)


def test_a_failing_plot_leaves_none_of_the_runs_files(short, tmp_path, monkeypatch):
    """plot.png is part of the set write() renames into place: a figure that fails leaves no folder."""
    from mmbc_casadi.loop import plotting

    def broken(result):
        raise RuntimeError("no figure")

    monkeypatch.setattr(plotting, "run_figure", broken)
    with pytest.raises(RuntimeError, match="no figure"):
        short.write(tmp_path / "run", plot=True)
    assert not (tmp_path / "run").exists() and not list(tmp_path.iterdir())
    monkeypatch.undo()
    written = short.write(tmp_path / "run", plot=True)
    assert sorted(p.name for p in written) == ["metrics.json", "plot.png", "timeseries.csv"]
    assert (tmp_path / "run" / "plot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_result_and_run_have_a_short_repr(short):
    text = repr(short)
    assert len(text.splitlines()) == 2 and len(text) < 400, text
    assert text.startswith("Result(model 'puma560', payload 2.3 kg, 1 controller\n  Run('smbc', ")
    assert "RMS error (deg) [" in repr(short.runs["smbc"])
