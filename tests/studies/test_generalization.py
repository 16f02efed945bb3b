"""The generalization study: random scenarios, the measures, and the defaults' targets at a small N."""

from __future__ import annotations

import numpy as np
import pytest

import mmbc_casadi
from mmbc_casadi.studies import generalization as g


def test_draws_are_seeded_feasible_and_a_third_of_each_kind(model):
    a, b = g.draw_scenarios(5, 9, model), g.draw_scenarios(5, 9, model)
    assert a == b and a != g.draw_scenarios(6, 9, model)
    kinds = ["static" if not d["payload.events"] else
             "drop" if d["payload.events"][0]["mass_kg"] < d["payload.mass_kg"] else "pick-up" for d in a]
    assert kinds.count("static") == kinds.count("drop") == kinds.count("pick-up") == 3
    for d in a:
        assert 1.0 <= d["trajectory.duration_s"] <= 2.0 and 0.0 <= d["payload.mass_kg"] <= 5.0
        assert d["simulation.duration_s"] == pytest.approx(d["trajectory.duration_s"] + g.HOLD_S)


def test_the_default_estimator_meets_loose_targets_on_a_small_draw(small):
    summary, out = small
    e = summary["estimators"]["mmbc"]
    assert e["lock_within_0_4_s"]["share"] >= 0.5
    assert e["follow_within_0_3_s"]["share"] >= 0.5
    assert e["recovery_j2"]["median"] >= 0.8 and e["recovery_all"]["median"] >= 0.8
    assert e["hold_abs_kg"]["median"] <= 0.3
    # the paper-literal estimator is measured too, and does worse (the comparison can fail)
    assert summary["estimators"]["paper-literal"]["hold_abs_kg"]["median"] > e["hold_abs_kg"]["median"]
    assert (out / "summary.json").is_file() and not (out / "generalization.png").exists()  # figure=False


@pytest.mark.parametrize("index", range(3))
def test_both_engines_agree_on_generalization_scenarios(model, index):
    draw = g.draw_scenarios(g.TEST_SEED, 3, model)[index]
    over = {k.replace(".", "__"): v for k, v in draw.items()}
    a = mmbc_casadi.simulate(model=model, engine="python", **over)
    b = mmbc_casadi.simulate(model=model, engine="fused", **over)
    for name in a.runs:
        np.testing.assert_allclose(b.runs[name].q, a.runs[name].q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.runs[name].payload_estimate, a.runs[name].payload_estimate, rtol=0, atol=1e-12)
