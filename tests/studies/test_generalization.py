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
        assert d["model"] == "puma560"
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


@pytest.mark.parametrize("arm", ["ur5", "panda"])
def test_an_arm_s_draws_keep_within_its_limits_and_rated_payload(arm):
    """Poses inside the joint limits, the desired speed within the URDF's speed limits, torques within the limits
    with the heaviest payload, payloads 0..rated (the Panda's 3 kg, not the PUMA's 5), the arm's default bank."""
    from mmbc_casadi.config.scenario import parse_scenario
    from mmbc_casadi.loop.closed_loop import check_torque_feasible, desired_motion
    from mmbc_casadi.model import load_model

    model = load_model(arm)
    draws = g.draw_scenarios(g.TRAIN_SEED, 6, model)
    assert draws == g.draw_scenarios(g.TRAIN_SEED, 6, model)
    rated, speed = model.params.rated_payload_kg, model.params.array("velocity_limit_rad_s")
    lim = np.degrees(model.params.joint_limits)
    for d in draws:
        masses = [d["payload.mass_kg"]] + [e["mass_kg"] for e in d["payload.events"]]
        assert d["model"] == arm and all(0.0 <= m <= rated for m in masses)
        sc = parse_scenario(overrides=d)
        assert sc.estimator.bank_kg == (0.0, rated / 2, rated)
        for pose in (d["trajectory.start_deg"], d["trajectory.end_deg"]):
            assert np.all(pose >= lim[:, 0] + g.LIMIT_MARGIN_DEG) and np.all(pose <= lim[:, 1] - g.LIMIT_MARGIN_DEG)
        t, desired = desired_motion(sc)
        assert np.all(np.abs(desired[1]).max(axis=0) <= speed)
        check_torque_feasible(model, sc, t, *desired)
    assert [len(d["payload.events"]) for d in draws] == [0, 1, 1] * 2
    assert rated == {"ur5": 5.0, "panda": 3.0}[arm]


def test_the_speed_check_refuses_a_move_too_fast_for_a_joint():
    limit = np.array([1.0, np.inf])
    # a quintic's peak speed is 1.875 times the mean: 30 deg in 1 s peaks at 0.98 rad/s, 31 deg at 1.01 rad/s
    assert g._within_speed(np.zeros(2), np.array([30.0, 1e4]), 1.0, limit)
    assert not g._within_speed(np.zeros(2), np.array([31.0, 0.0]), 1.0, limit)


def test_the_puma_runs_every_variant_and_the_other_arms_a_few(model):
    from mmbc_casadi.model import load_model

    assert g.variants_of(model) is g.VARIANTS
    assert list(g.variants_of(load_model("panda"))) == list(g.ARM_VARIANTS)
    assert g.study_name("puma560") == "generalization" and g.study_name("ur5") == "generalization-ur5"


@pytest.mark.parametrize("index", range(3))
def test_both_engines_agree_on_generalization_scenarios(model, index):
    _engines_agree(model, "puma560", index, 1e-12)


def _engines_agree(model, arm: str, index: int, atol: float) -> None:
    """The python and fused engines on draw ``index`` of the test seed on ``arm``: q, tau, â agree to ``atol``."""
    draw = g.draw_scenarios(g.TEST_SEED, 3, model)[index]
    over = {k.replace(".", "__"): v for k, v in draw.items() if k != "model"}
    a = mmbc_casadi.simulate({"model": arm}, model=model, engine="python", **over)
    b = mmbc_casadi.simulate({"model": arm}, model=model, engine="fused", **over)
    for name in a.runs:
        for series in ("q", "tau", "payload_estimate"):
            np.testing.assert_allclose(getattr(b.runs[name], series), getattr(a.runs[name], series), rtol=0,
                                       atol=atol, err_msg=f"{arm} draw {index}: {name}.{series}")


@pytest.mark.parametrize("arm", ["ur5", "panda"])
@pytest.mark.parametrize("index", range(3))
def test_both_engines_agree_on_the_urdf_arms_draws_to_1e_9(arm, index):
    """Measured: up to 8.5e-11 rad in q (the Panda's MMBC, the plant's states drifting apart at equal torques),
    3.3e-12 N m in tau and 1.9e-12 kg in â (the UR5's); the PUMA's agree to 1e-12 (above)."""
    from mmbc_casadi.model import load_model

    _engines_agree(load_model(arm), arm, index, 1e-9)


@pytest.mark.xfail(strict=True, reason="known: the URDF arms' engines differ by 2e-12 to 8.5e-11 on these draws")
@pytest.mark.parametrize(("arm", "index"), [("ur5", 0), ("panda", 0), ("panda", 2)])
def test_both_engines_agree_on_the_urdf_arms_draws_to_1e_12(arm, index):
    from mmbc_casadi.model import load_model

    _engines_agree(load_model(arm), arm, index, 1e-12)


def test_an_arm_with_no_feasible_draw_is_named_instead_of_drawing_forever(model, monkeypatch):
    from mmbc_casadi.errors import ValidationError

    monkeypatch.setattr(g, "MAX_TRIES_PER_DRAW", 5)
    monkeypatch.setattr(g, "_feasible", lambda over, model: False)
    with pytest.raises(ValidationError, match=r"generalization: puma560: only 0 feasible scenarios of 3 in 5 draws"):
        g.draw_scenarios(g.TEST_SEED, 3, model)
