"""Scenario loading and validation: every bad field is named; any mapping loads or raises the documented error."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmbc_casadi.config.scenario import DEFAULTS, defaults, load_scenario
from mmbc_casadi.errors import ValidationError

BAD = [
    ({"payload": {"mas_kg": 1.0}}, "payload.mas_kg", "did you mean 'mass_kg'"),
    ({"paylod": {}}, "paylod", "did you mean 'payload'"),
    ({"payload": {"mass_kg": -1.0}}, "payload.mass_kg", "must be in"),
    ({"payload": {"mass_kg": float("nan")}}, "payload.mass_kg", "finite"),
    ({"payload": {"mass_kg": "heavy"}}, "payload.mass_kg", "expected a number"),
    ({"payload": {"events": [{"time_s": 0.8, "mass_kg": 0}, {"time_s": 0.5, "mass_kg": 1}]}},
     "payload.events[1].time_s", "increasing"),
    ({"payload": {"events": [{"time_s": 5.0, "mass_kg": 0}]}}, "payload.events[0].time_s", "must be in"),
    ({"payload": {"events": [{"time_s": 0.5}]}}, "payload.events[0].mass_kg", "missing"),
    ({"payload": {"events": [{"time_s": 0.5, "mass_kg": 0, "when": 1}]}}, "payload.events[0].when", "unknown"),
    ({"simulation": {"sample_rate_hz": 0}}, "simulation.sample_rate_hz", "must be in"),
    ({"simulation": {"sample_rate_hz": 1e9}}, "simulation.sample_rate_hz", "must be in"),
    ({"simulation": {"substeps": 0}}, "simulation.substeps", "must be in"),
    ({"simulation": {"substeps": 2.5}}, "simulation.substeps", "integer"),
    ({"simulation": {"duration_s": -2}}, "simulation.duration_s", "must be in"),
    ({"simulation": {"friction": "yes"}}, "simulation.friction", "true or false"),
    ({"simulation": {"torque_noise": float("inf")}}, "simulation.torque_noise", "finite"),
    ({"trajectory": {"start_deg": [0, -300, 135]}}, "trajectory.start_deg[1]", "outside its limits"),
    ({"trajectory": {"end_deg": [0, 0]}}, "trajectory.end_deg", "expected 3 values"),
    ({"trajectory": {"duration_s": 3.0}}, "trajectory.duration_s", "must be in"),
    ({"trajectory": {"profile": "quintc"}}, "trajectory.profile", "did you mean 'quintic'"),
    ({"controller": {"controllers": ["mmbc", "mmbc"]}}, "controller.controllers", "twice"),
    ({"controller": {"controllers": []}}, "controller.controllers", "at least 1"),
    ({"controller": {"controllers": ["mmbcc"]}}, "controller.controllers[0]", "did you mean 'mmbc'"),
    ({"controller": {"natural_frequency_rad_s": 0}}, "controller.natural_frequency_rad_s", "must be in"),
    ({"controller": {"initial_estimate_kg": 50}}, "controller.initial_estimate_kg", "must be in"),
    ({"estimator": {"bank_kg": [1.0]}}, "estimator.bank_kg", "at least 2"),
    ({"estimator": {"bank_kg": [0.0, 2.5, 2.5]}}, "estimator.bank_kg", "duplicate"),
    ({"estimator": {"probability_floor": 0.5}}, "estimator.probability_floor", "below 1/K"),
    ({"estimator": {"probability_floor": 0}}, "estimator.probability_floor", "must be in"),
    ({"estimator": {"reading": "relative"}}, "estimator.reading", "allowed"),
    ({"estimator": {"direction": "paper"}}, "estimator.direction", "only used with reading = 'incremental'"),
    ({"estimator": {"reading": "incremental", "direction": "none"}}, "estimator.estimate", "needs reading"),
    ({"estimator": {"bank_kg": [0, 5]}}, "estimator.estimate", "at least 3"),
    ({"estimator": {"process_noise": [1, 2]}}, "estimator.process_noise", "expected 3 values"),
    ({"model": "puma600"}, "model", "allowed"),
]


@pytest.mark.parametrize(("raw", "field", "text"), BAD, ids=[b[1] for b in BAD])
def test_bad_scenarios_name_the_field(raw, field, text):
    with pytest.raises(ValidationError) as err:
        load_scenario(raw)
    assert err.value.field == field, str(err.value)
    assert text in str(err.value)


def test_empty_scenario_is_the_paper_case():
    s = load_scenario({})
    assert s == load_scenario() == load_scenario(defaults())
    assert s["trajectory"]["start_deg"] == [0.0, -135.0, 135.0]
    assert s["payload"]["mass_kg"] == 2.3 and s["simulation"]["sample_rate_hz"] == 142.0


def test_toml_file_and_overrides(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[payload]\nmass_kg = 3.0\nevents = [{time_s = 0.6, mass_kg = 0.0}]\n')
    s = load_scenario(p, overrides={"simulation.seed": 4}, controller={"controllers": ["mmbc"]})
    assert s["payload"]["mass_kg"] == 3.0 and s["payload"]["events"] == [{"time_s": 0.6, "mass_kg": 0.0}]
    assert s["simulation"]["seed"] == 4 and s["controller"]["controllers"] == ["mmbc"]


def test_unreadable_files(tmp_path):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes("description = 'caf\xe9'\n".encode("latin-1"))
    with pytest.raises(ValidationError, match="not UTF-8"):
        load_scenario(bad)
    trunc = tmp_path / "trunc.toml"
    trunc.write_text("[payload]\nmass_kg = ")
    with pytest.raises(ValidationError, match="not valid TOML"):
        load_scenario(trunc)
    with pytest.raises(ValidationError, match="cannot read"):
        load_scenario(tmp_path / "missing.toml")


@pytest.mark.parametrize(("field", "value"), [("comparators.imm_stay_probability", 1.0),
                                               ("comparators.imm_stay_probability", 0.0),
                                               ("comparators.slotine_li_gain", -1.0),
                                               ("comparators.akf_prior_sd_kg", 0.0)])
def test_bad_comparator_options(field, value):
    with pytest.raises(ValidationError) as err:
        load_scenario(overrides={field: value})
    assert err.value.field == field


def test_measured_joints_are_checked():
    for bad, field in (([0], "estimator.measured_joints[0]"), ([2, 2], "estimator.measured_joints"),
                       ([], "estimator.measured_joints")):
        with pytest.raises(ValidationError) as err:
            load_scenario(overrides={"estimator.measured_joints": bad})
        assert err.value.field == field


_KEYS = [k for t in DEFAULTS.values() for k in t] + ["model", "description", "bogus", "mass", "seed_"]
_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(_KEYS), inner, max_size=4),
    max_leaves=12,
)
_TABLES = st.dictionaries(st.sampled_from([*DEFAULTS, "model", "description", "extra"]),
                          st.dictionaries(st.sampled_from(_KEYS), _VALUES, max_size=4) | _VALUES, max_size=4)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_TABLES)
def test_any_mapping_loads_or_raises_the_documented_error(raw):
    try:
        s = load_scenario(raw)
    except ValidationError as exc:
        assert str(exc).split(":", 1)[0]  # names a field
        return
    assert s["payload"]["mass_kg"] >= 0 and math.isfinite(s["payload"]["mass_kg"])
    assert len(s["estimator"]["bank_kg"]) >= 2
    assert load_scenario(s) == s  # a resolved scenario is a fixed point
