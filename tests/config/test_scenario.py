"""Scenario loading and validation: every bad field is named; any mapping loads or raises the documented error."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import fields
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmbc_casadi.arm.params import load_params
from mmbc_casadi.config import scenario as sc_mod
from mmbc_casadi.config.scenario import (
    TABLES,
    Payload,
    PayloadEvent,
    Scenario,
    defaults,
    describe,
    load_scenario,
    parse_scenario,
    set_dotted,
)
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.estimators import registered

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


@pytest.mark.parametrize("load", [load_scenario, parse_scenario, Scenario.from_mapping])
@pytest.mark.parametrize(("raw", "field", "text"), BAD, ids=[b[1] for b in BAD])
def test_bad_scenarios_name_the_field(raw, field, text, load):
    with pytest.raises(ValidationError) as err:
        load(raw)
    assert err.value.field == field, str(err.value)
    assert text in str(err.value) and "\n" not in str(err.value)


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
                       ([4], "estimator.measured_joints[0]")):
        with pytest.raises(ValidationError) as err:
            load_scenario(overrides={"estimator.measured_joints": bad})
        assert err.value.field == field
    assert parse_scenario({"estimator": {"measured_joints": []}}).estimator.measured_joints == (1, 2, 3)  # every joint


_KEYS = ([f.name for t in (*TABLES.values(), PayloadEvent) for f in fields(t)]
         + ["model", "description", "bogus", "mass", "seed_"])
_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(_KEYS), inner, max_size=4),
    max_leaves=12,
)
_TABLES = st.dictionaries(st.sampled_from([*TABLES, "model", "description", "extra"]),
                          st.dictionaries(st.sampled_from(_KEYS), _VALUES, max_size=4) | _VALUES, max_size=4)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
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
    sc = parse_scenario(raw)
    assert sc.to_dict() == s and Scenario.from_mapping(s) == sc and hash(sc) == hash(Scenario.from_mapping(s))


DEFAULT_JSON = """{"model": "puma560", "description": "",
"trajectory": {"start_deg": [0.0, -135.0, 135.0], "end_deg": [90.0, -90.0, 45.0], "duration_s": 1.5,
               "profile": "quintic"},
"payload": {"mass_kg": 2.3, "events": [], "offset_m": 0.0},
"simulation": {"duration_s": 2.0, "sample_rate_hz": 142.0, "substeps": 10, "seed": 0, "torque_noise": 0.01,
               "quantization": true, "friction": true},
"controller": {"natural_frequency_rad_s": 15.0, "damping_ratio": 1.0, "initial_estimate_kg": 0.0,
               "fixed_estimate_kg": 0.0, "controllers": ["mmbc", "smbc", "smbc-informed"]},
"estimator": {"bank_kg": [0.0, 2.5, 5.0], "probability_floor": 0.001, "reading": "absolute", "direction": "none",
              "forcing": true, "process_noise": 0.01, "model_payload": "estimate", "estimate": "windowed",
              "likelihood_memory_s": 0.3, "window_memories_s": [0.01, 0.02, 0.05, 0.1, 0.4], "window_gamma": 2.5,
              "filter_model": "desired", "restart_memory_s": 0.1, "start_covariance": "quantization",
              "centroid_bank_kg": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0],
              "centroid_bank_m": [0.0, 0.1, 0.2, 0.3, 0.4], "measured_joints": [1, 2, 3]},
"comparators": {"slotine_li_gain": 200.0, "akf_payload_noise": 10.0, "akf_prior_sd_kg": 5.0,
                "imm_stay_probability": 0.99}}"""


SCENARIOS = Path(sc_mod.__file__).parent / "scenarios"


def _before(name: str) -> dict:
    """The resolved shipped scenario ``name`` as load_scenario returned it before (f0ca887), with the estimator's
    fields and defaults of issue 12 (the windowed estimate, the start covariance, Q = 0.01) and of the figure-4 work
    (the model about the desired motion, the restart on a detected change, the 0.01 s window)."""
    out = json.loads(DEFAULT_JSON)
    if name == "fig2":
        out["description"] = "Figure 2: trajectory 1 with a 2.3 kg payload"
    if name == "fig4":
        out["description"] = "Figure 4: 2.3 kg payload dropped at 0.6 s"
        out["payload"]["events"] = [{"time_s": 0.6, "mass_kg": 0.0}]
        out["controller"]["fixed_estimate_kg"] = 2.3
    return out


def test_a_relative_model_file_is_found_beside_the_scenario(tmp_path):
    (tmp_path / "arm.toml").write_text(load_params().source_text, "utf-8")
    (tmp_path / "s.toml").write_text('model = "arm.toml"\n')
    assert parse_scenario(tmp_path / "s.toml").model == str(tmp_path / "arm.toml")
    sc = Scenario.from_mapping({"model": "arm.toml"}, source=tmp_path / "s.toml")
    assert sc.model == str(tmp_path / "arm.toml") and sc.payload.mass_kg == 2.3


def test_an_estimator_file_beside_the_scenario_is_found_and_checked(tmp_path):
    (tmp_path / "mine.py").write_text("from mmbc_casadi.estimators import Estimator\n\n"
                                      "class Mine(Estimator):\n"
                                      "    @classmethod\n"
                                      "    def from_setup(cls, setup):\n"
                                      "        return cls()\n\n"
                                      "    def update(self, sample):\n"
                                      "        return self.estimate\n\n"
                                      "NotOne = dict\n")
    (tmp_path / "s.toml").write_text('[controller]\ncontrollers = ["mine.py:Mine", "smbc"]\n')
    assert parse_scenario(tmp_path / "s.toml").controller.controllers == (f"{tmp_path / 'mine.py'}:Mine", "smbc")
    (tmp_path / "bad.toml").write_text('[controller]\ncontrollers = ["mine.py:NotOne"]\n')
    with pytest.raises(ValidationError, match=r"controller\.controllers: .*NotOne' is not an .*Estimator subclass"):
        parse_scenario(tmp_path / "bad.toml")
    (tmp_path / "gone.toml").write_text('[controller]\ncontrollers = ["nothere.py:Mine"]\n')
    with pytest.raises(ValidationError, match=r"controller\.controllers: cannot load .*nothere\.py:Mine"):
        parse_scenario(tmp_path / "gone.toml")


@pytest.mark.parametrize("cls", [Scenario, PayloadEvent, *TABLES.values()], ids=lambda c: c.__name__)
def test_dataclasses_are_frozen_and_keyword_only(cls):
    params = dataclasses.fields(cls)
    assert all(f.kw_only for f in params)
    with pytest.raises(TypeError):
        cls(*[0.0] * len(params))
    obj = parse_scenario() if cls is Scenario else cls(time_s=0.5, mass_kg=1.0) if cls is PayloadEvent else cls()
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(obj, params[0].name, None)


def test_every_field_has_a_type_a_default_and_a_doc():
    for cls in (Scenario, *TABLES.values()):
        for f in dataclasses.fields(cls):
            assert f.type and f.metadata["doc"], f"{cls.__name__}.{f.name}"
            assert f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
    assert [f.name for f in dataclasses.fields(Scenario)] == list(defaults())


def test_every_shipped_scenario_file_loads():
    for path in SCENARIOS.glob("*.toml"):
        raw = sc_mod.read_toml(path)
        if "axes" not in raw:  # a sweep file has a base and axes; a scenario has tables
            assert parse_scenario(path).to_dict() == load_scenario(path)


def test_replace_and_overrides_are_validated():
    sc = parse_scenario()
    heavier = dataclasses.replace(sc, payload=dataclasses.replace(sc.payload, mass_kg=3))
    assert heavier.payload.mass_kg == 3.0 and type(heavier.payload.mass_kg) is float
    with pytest.raises(ValidationError) as err:
        dataclasses.replace(sc, payload=Payload(mass_kg=-1.0))
    assert err.value.field == "payload.mass_kg"
    with pytest.raises(ValidationError, match="simulation: expected a Simulation, got dict"):
        dataclasses.replace(sc, simulation={"seed": 1})
    over = sc.with_overrides({"payload.mass_kg": 3.0, "simulation.seed": 4})
    assert over == set_dotted(sc, {"payload.mass_kg": 3.0, "simulation.seed": 4}) == heavier.with_overrides(
        {"simulation.seed": 4})
    assert set_dotted(sc.to_dict(), {"simulation.seed": 4})["simulation"]["seed"] == 4  # a dict stays a dict
    with pytest.raises(ValidationError) as err:
        sc.with_overrides({"payload.mas_kg": 3.0})
    assert err.value.field == "payload.mas_kg" and "did you mean 'mass_kg'" in str(err.value)
    with pytest.raises(ValidationError) as err:
        sc.with_overrides({"trajectory.duration_s": 5.0})
    assert err.value.field == "trajectory.duration_s"


def test_the_controller_names_are_the_registry():
    assert sc_mod.allowed_controllers() == registered()
    builtin = ("mmbc", "mmbc-centroid", "slotine-li", "akf", "imm", "smbc", "smbc-informed")
    assert registered()[:len(builtin)] == builtin
    doc = next(f.metadata["doc"] for f in dataclasses.fields(TABLES["controller"]) if f.name == "controllers")
    assert f"any of {', '.join(builtin)}, or" in doc
    for name in builtin:
        assert parse_scenario(overrides={"controller.controllers": [name]}).controller.controllers == (name,)


def test_the_readme_scenario_reference_is_describe():
    readme = next(p / "README.md" for p in Path(__file__).resolve().parents if (p / "README.md").exists())
    text = readme.read_text("utf-8")
    ref = describe()
    assert ref.startswith("`[trajectory]`") and ref in text, "README's scenario reference: paste describe()"


def test_the_typed_scenario_holds_canonical_types():
    sc = parse_scenario(SCENARIOS / "fig4.toml", overrides={"estimator.process_noise": [1, 2, 3]})
    assert sc.payload.events == (PayloadEvent(time_s=0.6, mass_kg=0.0),)
    assert sc.estimator.bank_kg == (0.0, 2.5, 5.0) and sc.estimator.process_noise == (1.0, 2.0, 3.0)
    assert all(type(v) is float for v in sc.estimator.process_noise)
    assert sc.controller.controllers == ("mmbc", "smbc", "smbc-informed") and sc.simulation.seed == 0
    assert hash(sc) == hash(parse_scenario(sc.to_dict()))


@pytest.mark.parametrize("name", ["defaults", "fig2", "fig4"])
def test_to_dict_is_the_resolved_dict_of_before(name):
    source = None if name == "defaults" else SCENARIOS / f"{name}.toml"
    sc = parse_scenario(source)
    expected = json.dumps(_before(name), indent=2)
    assert json.dumps(sc.to_dict(), indent=2) == expected  # metrics.json's "scenario", byte for byte
    assert json.dumps(load_scenario(source), indent=2) == expected
    assert Scenario.from_mapping(sc.to_dict()) == sc and parse_scenario(sc) == sc


def test_a_move_through_via_points():
    """Via poses between start and end: the desired motion passes through each at its time, at rest at both ends."""
    import numpy as np

    from mmbc_casadi.loop.closed_loop import desired_motion

    via = {"trajectory.via_deg": [[30.0, -120.0, 110.0], [60.0, -100.0, 70.0]], "trajectory.via_times_s": [0.5, 1.0]}
    sc = parse_scenario(overrides=via)
    t, (q, qd, _) = desired_motion(sc)
    for pose, time in zip(via["trajectory.via_deg"], via["trajectory.via_times_s"]):
        k = int(np.argmin(np.abs(t - time)))
        np.testing.assert_allclose(np.degrees(sc.trajectory.motion().sample(time)[0]), pose, atol=1e-9)
        assert abs(t[k] - time) <= 0.5 / 142.0
    np.testing.assert_allclose(np.degrees(q[-1]), sc.trajectory.end_deg, atol=1e-9)
    assert np.abs(qd[0]).max() == 0.0 and np.abs(qd[-1]).max() == 0.0


@pytest.mark.parametrize(("overrides", "message"), [
    ({"trajectory.via_deg": [[30.0, -120.0, 110.0]], "trajectory.via_times_s": []},
     r"^trajectory\.via_times_s: expected 1 values, got 0"),
    ({"trajectory.via_deg": [[30.0, -120.0, 110.0]], "trajectory.via_times_s": [1.5]},
     r"^trajectory\.via_times_s\[0\]: must be in \(0, 1\.5\) s"),
    ({"trajectory.via_deg": [[30.0, -120.0]], "trajectory.via_times_s": [0.5]},
     r"^trajectory\.via_deg\[0\]: expected 3 values, got 2"),
    ({"trajectory.via_deg": [[30.0, -400.0, 110.0]], "trajectory.via_times_s": [0.5]},
     r"^trajectory\.via_deg\[0\]\[1\]: joint 2 at -400 deg is outside its limits"),
    ({"trajectory.via_deg": [[30.0, -120.0, 110.0], [40.0, -120.0, 110.0]], "trajectory.via_times_s": [0.9, 0.5]},
     r"^trajectory\.via_times_s: must increase"),
    ({"trajectory.via_deg": [[30.0, -120.0, 110.0]], "trajectory.via_times_s": [0.5], "trajectory.profile": "cubic"},
     r"^trajectory\.profile: 'cubic' applies to a move without via points"),
])
def test_bad_via_points_are_named(overrides, message):
    with pytest.raises(ValidationError, match=message):
        parse_scenario(overrides=overrides)


def test_a_set_plugin_path_is_the_scenario_files_folders(tmp_path, monkeypatch):
    """A file path given as an override (``--set``) is relative to the scenario file, like the file's own, and made
    absolute: a stranger est_v.py in the cwd is not the one named."""
    from mmbc_casadi.config.scenario import parse_scenario

    (tmp_path / "study").mkdir()
    (tmp_path / "study" / "est_v.py").write_text("from mmbc_casadi.estimators.fixed import FixedEstimate\n\n\n"
                                                 "class Est(FixedEstimate):\n    pass\n")
    (tmp_path / "study" / "s.toml").write_text("")
    (tmp_path / "est_v.py").write_text("raise RuntimeError('the stranger in the cwd')\n")
    monkeypatch.chdir(tmp_path)
    sc = parse_scenario("study/s.toml", {"controller.controllers": ["est_v.py:Est"]})
    assert sc.controller.controllers == (f"{tmp_path / 'study' / 'est_v.py'}:Est",)


def test_a_scenario_without_a_bank_gets_the_arm_s_rated_span():
    """0, half and all of the rated payload: the paper's 0 / 2.5 / 5 kg on the PUMA, 0 / 1.5 / 3 kg on the Panda
    (whose scenario without a bank was refused: 5 kg is above its 3 kg)."""
    assert parse_scenario().estimator.bank_kg == (0.0, 2.5, 5.0)
    assert parse_scenario(SCENARIOS / "ur5-fig2.toml").estimator.bank_kg == (0.0, 2.5, 5.0)
    panda = load_scenario(SCENARIOS / "panda-fig2.toml")
    del panda["estimator"]["bank_kg"]
    assert parse_scenario(panda).estimator.bank_kg == (0.0, 1.5, 3.0)
    assert parse_scenario(panda, overrides={"estimator.bank_kg": [0, 1, 2]}).estimator.bank_kg == (0.0, 1.0, 2.0)
    with pytest.raises(ValidationError, match=r"estimator.bank_kg\[2\]: must be in \[0, 3\] kg, got 5"):
        parse_scenario(panda, overrides={"estimator.bank_kg": [0, 2.5, 5]})
