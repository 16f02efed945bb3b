"""`mmbc reproduce --quick` end to end into a temporary folder."""

from __future__ import annotations

import json
import math

from mmbc_casadi.studies import STUDIES


def _finite(obj) -> bool:
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_finite(v) for v in obj)
    if isinstance(obj, float):
        return math.isfinite(obj)
    return True


def test_reproduce_quick_writes_every_study(quick):
    """Every study writes its summary, its figure and the data behind it, as the README says; progress comes as
    plain lines when standard error is not a terminal."""
    code, stdout, stderr, out = quick
    assert code == 0, stderr
    assert "| study | paper's claim | measured | holds |" in stdout
    # stderr is not a terminal here: progress comes as plain lines, no carriage-return redraws
    assert "\r" not in stderr and f"studies: {len(STUDIES)}/{len(STUDIES)} (" in stderr
    assert "cases: 2/2 (" in stderr
    for study in STUDIES:
        folder = out / study
        summary = (folder / "summary.md").read_text()
        assert "| paper's claim | measured | holds |" in summary
        assert (folder / f"{study}.png").stat().st_size > 10_000
        assert (folder / f"{study}.svg").is_file()
        assert list(folder.glob("*.json")) or list(folder.glob("*/*.json"))
    for study in ("estimators", "future", "trajectories"):
        assert _finite(json.loads((out / study / f"{study}.json").read_text()))
    assert "cost" not in (out / "future" / "summary.md").read_text().split("|---", 1)[0].rsplit("\n", 2)[-2]
    assert "µs" not in (out / "future" / "summary.md").read_text()  # timings live in `mmbc bench estimators`
    for study, more in (("fig2", ()), ("fig4", ()), ("future/centroid", ("mmbc-centroid",))):
        m = json.loads((out / study / "metrics.json").read_text())  # fig2's and the centroid's replaced STALE's
        assert set(m["controllers"]) == {"mmbc", "smbc", "smbc-informed", *more}
        assert _finite(m["controllers"]) and (out / study / "timeseries.csv").stat().st_size > 0
    for study in ("fig3", "trajectories"):
        index = json.loads((out / study / "index.json").read_text())
        assert index
        for row in index:
            m = json.loads((out / study / "cases" / row["id"] / "metrics.json").read_text())
            assert _finite(m["controllers"])
            for c in m["controllers"].values():
                assert {"rms_error_deg", "peak_abs_error_deg", "final_error_deg"} <= set(c["joints"][1])


def test_fig3_tables_are_the_cases_metrics_and_its_figure_their_time_series(quick):
    import numpy as np

    from mmbc_casadi.config.scenario import scenario_file
    from mmbc_casadi.config.sweep import load_sweep
    from mmbc_casadi.studies import sweeps

    out = quick[3] / "fig3"
    summary = (out / "summary.md").read_text()
    _, cases = load_sweep(scenario_file("fig3.toml"), seeds=1, quick=True)
    done = sweeps.load_results(out, cases)
    assert len(done) == len(cases) == 2
    for case, m in done:  # each row: that payload's metrics.json, as written by the sweep
        p = case.labels["payload.mass_kg"]
        row = f"| {p:g} | " + " | ".join(f"{m['controllers'][c]['joints'][1]['rms_error_deg']:.4f} / "
                                         f"{m['controllers'][c]['joints'][1]['peak_abs_error_deg']:.4f}"
                                         for c in ("mmbc", "smbc-informed", "smbc"))
        assert row in summary
        ts = sweeps.read_timeseries(sweeps.case_folder(out, case) / sweeps.TIMESERIES_CSV)
        e = ts["mmbc"]["e2_deg"]
        assert abs(np.sqrt(np.mean(e**2)) - m["controllers"]["mmbc"]["joints"][1]["rms_error_deg"]) < 1e-8
    samples = len(sweeps.read_timeseries(sweeps.case_folder(out, cases[0]) / sweeps.TIMESERIES_CSV)["mmbc"]["t_s"])
    assert f"of the {samples} samples" in summary.split("| paper's claim |", 1)[1].splitlines()[2]


def test_the_generalization_study_writes_its_claims_and_a_summary(quick):
    """At --quick the study draws the small draw (its cases resumed here) and writes its four claims and the
    summary of every estimator from them."""
    _, stdout, _, out = quick
    assert sum(line.startswith("| generalization |") for line in stdout.splitlines()) == 4
    text = (out / "generalization" / "summary.md").read_text()
    assert "seed 2" in text and "| mmbc |" in text and "| paper-literal |" in text


def test_sweep_axis_names_and_no_seed_plot(tmp_path):
    """`mmbc sweep` plots the RMS error against each axis with a readable name and a title, and none against
    the seed (every figure is already a mean over the seeds)."""
    from mmbc_casadi import cli
    from mmbc_casadi.studies import figures

    assert figures.axis_name("payload.mass_kg") == "payload mass (kg)"
    assert figures.axis_name("controller.natural_frequency_rad_s") == "controller natural frequency (rad/s)"
    assert figures.axis_name("trajectory") == "trajectory"
    spec = tmp_path / "s.toml"
    spec.write_text(f'base = "{reproduce_file("fig2.toml")}"\nseeds = 2\n[axes]\n"payload.mass_kg" = [1.0, 2.0]\n'
                    '"controller.natural_frequency_rad_s" = [15.0]\n')
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    assert sorted(p.name for p in out.glob("rms_vs_*.png")) == ["rms_vs_controller_natural_frequency_rad_s.png",
                                                              "rms_vs_payload_mass_kg.png"]


def reproduce_file(name: str):
    from mmbc_casadi.config.scenario import scenario_file

    return scenario_file(name)
