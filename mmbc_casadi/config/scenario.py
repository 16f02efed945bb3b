"""Scenarios: every assumption of a closed-loop run, with documented defaults.

A scenario is a TOML file (or a dict) with the tables below; every field has a default,
so an empty file is the paper's trajectory-1 case with a 2.3 kg payload.  Degrees in
files, radians in code.  :func:`load_scenario` returns the resolved, validated scenario as
a nested dict (the form written to ``metrics.json``); bad input raises
:class:`~mmbc_casadi.errors.ValidationError` naming the field.
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mmbc_casadi.arm.params import BUILTIN_MODELS, load_params
from mmbc_casadi.errors import ValidationError, did_you_mean, reject_unknown
from mmbc_casadi.sim.trajectory import PROFILES
from mmbc_casadi.validate import boolean, integer, items, number, one_of

CONTROLLERS = ("mmbc", "smbc", "smbc-informed", "slotine-li", "akf", "imm", "mmbc-centroid")
PAPER_CONTROLLERS = ("mmbc", "smbc", "smbc-informed")
READINGS = ("absolute", "incremental")
DIRECTIONS = ("none", "paper", "score")
MODEL_PAYLOADS = ("estimate", "hypothesis")
ESTIMATES = ("interpolated", "mean")

# table -> field -> (default, documentation)
DEFAULTS: dict[str, dict[str, tuple[Any, str]]] = {
    "trajectory": {
        "start_deg": ([0.0, -135.0, 135.0], "start pose, paper angles (deg); the paper's trajectory 1"),
        "end_deg": ([90.0, -90.0, 45.0], "end pose, paper angles (deg)"),
        "duration_s": (1.5, "move time (s); the arm holds the end pose afterwards"),
        "profile": ("quintic", f"one of {', '.join(PROFILES)}"),
    },
    "payload": {
        "mass_kg": (2.3, "payload at t = 0 (kg), a point mass at the wrist centre"),
        "events": ([], "payload changes: a list of {time_s, mass_kg}, in time order"),
        "offset_m": (0.0, "the payload's centre of mass beyond the wrist centre along the forearm (m); MMBC and "
                          "the SMBC assume 0, the informed SMBC and mmbc-centroid do not"),
    },
    "simulation": {
        "duration_s": (2.0, "simulated time (s)"),
        "sample_rate_hz": (142.0, "controller, estimator and measurement rate (Hz)"),
        "substeps": (10, "RK4 sub-steps per control period"),
        "seed": (0, "seed of the torque noise; the same for every controller"),
        "torque_noise": (0.01, "strength Q of the white torque noise added to the plant (N^2 m^2 s)"),
        "quantization": (True, "quantize measured positions to the encoder resolution"),
        "friction": (True, "viscous + Coulomb friction in the plant (and its compensation)"),
    },
    "controller": {
        "natural_frequency_rad_s": (15.0, "PD design natural frequency (rad/s)"),
        "damping_ratio": (1.0, "PD design damping ratio (1 = critical)"),
        "initial_estimate_kg": (0.0, "MMBC's payload estimate at t = 0 (kg)"),
        "fixed_estimate_kg": (0.0, "the SMBC's constant payload estimate (kg); 0 is the paper's worst case"),
        "controllers": (list(PAPER_CONTROLLERS), f"which controllers to run: any of {', '.join(CONTROLLERS)}"),
    },
    "estimator": {
        "bank_kg": ([0.0, 2.5, 5.0], "the filters' payload hypotheses (kg), absolute or variations"),
        "probability_floor": (1e-3, "lower bound on every hypothesis probability, in (0, 1/K)"),
        "reading": ("absolute", f"{' or '.join(READINGS)}: how the hypotheses are read (see README)"),
        "direction": ("none", f"one of {', '.join(DIRECTIONS)}: sign rule f(r) of eq. 16 (incremental only)"),
        "forcing": (True, "filters include their hypothesis' payload forcing term"),
        "process_noise": (0.5, "the filters' torque noise strength Q (N^2 m^2 s), scalar or per joint"),
        "model_payload": ("estimate", f"one of {', '.join(MODEL_PAYLOADS)}: where each filter's F and G are evaluated"),
        "estimate": ("interpolated", f"one of {', '.join(ESTIMATES)}: how a_hat is formed (absolute reading)"),
        "likelihood_memory_s": (0.3, "memory of the interpolated estimate's log-likelihood sums (s)"),
        "centroid_bank_kg": ([0.0, 1.0, 2.0, 3.0, 4.0, 5.0], "mmbc-centroid: the masses of its two-dimensional bank"),
        "centroid_bank_m": ([0.0, 0.1, 0.2, 0.3, 0.4], "mmbc-centroid: the centre-of-mass offsets of its bank (m)"),
        "measured_joints": ([1, 2, 3], "joints (1-based) whose encoders feed the estimators; [2] is the paper's "
                                       "single-joint bank"),
    },
}
DEFAULTS["comparators"] = {
    "slotine_li_gain": (200.0, "Slotine-Li adaptation gain gamma in a_hat' = -gamma Y_p' s (kg^2 / (N m rad))"),
    "akf_payload_noise": (10.0, "augmented-state filter: random-walk strength of the payload (kg^2/s)"),
    "akf_prior_sd_kg": (5.0, "augmented-state filter: standard deviation of the initial payload estimate (kg)"),
    "imm_stay_probability": (0.99, "IMM: probability of staying in a hypothesis from one sample to the next"),
}
TOP_LEVEL = {"model": ("puma560", "arm model: built-in name or parameter file"),
             "description": ("", "free text")}

MAX_SAMPLE_RATE_HZ = 10_000.0
MAX_SUBSTEPS = 1000
MAX_DURATION_S = 600.0
MAX_OFFSET_M = 0.5


def defaults() -> dict[str, Any]:
    """The default scenario, resolved."""
    out: dict[str, Any] = {k: v[0] for k, v in TOP_LEVEL.items()}
    for table, fields in DEFAULTS.items():
        out[table] = {k: copy.deepcopy(v[0]) for k, v in fields.items()}
    return out


def merge(base: dict[str, Any], update: Mapping[str, Any], where: str = "") -> dict[str, Any]:
    """Deep-merge ``update`` into a copy of ``base``; unknown tables and keys are rejected."""
    out = copy.deepcopy(base)
    allowed = set(base)
    for key, value in update.items():
        name = f"{where}{key}"
        if key not in allowed:
            raise ValidationError(name, f"unknown key{did_you_mean(key, allowed)}; "
                                  f"allowed: {', '.join(sorted(allowed))}")
        if isinstance(base[key], dict):
            if not isinstance(value, Mapping):
                raise ValidationError(name, f"expected a table, got {type(value).__name__}")
            out[key] = merge(base[key], value, f"{name}.")
        else:
            out[key] = copy.deepcopy(value)
    return out


def set_dotted(data: Mapping[str, Any], dotted: Mapping[str, Any]) -> dict[str, Any]:
    """Apply overrides given as ``{"payload.mass_kg": 3.0, ...}``."""
    update: dict[str, Any] = {}
    for key, value in dotted.items():
        parts = key.split(".")
        node = update
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return merge(dict(data), update)


def validate(raw: Mapping[str, Any]) -> dict[str, Any]:
    """Fill defaults into ``raw`` and check every field; return the resolved scenario."""
    if not isinstance(raw, Mapping):
        raise ValidationError("scenario", f"expected a table, got {type(raw).__name__}")
    s = merge(defaults(), raw)
    model = s["model"]
    if not isinstance(model, str) or not (model in BUILTIN_MODELS or model.endswith(".toml")):
        raise ValidationError("model", f"got {model!r}; allowed: {', '.join(BUILTIN_MODELS)} or a .toml file")
    if not isinstance(s["description"], str):
        raise ValidationError("description", "expected a string")
    params = load_params(model)
    n, max_kg = params.dof, params.payload_max_kg

    sim = s["simulation"]
    sim["duration_s"] = number("simulation.duration_s", sim["duration_s"], 0.0, MAX_DURATION_S, open_low=True)
    sim["sample_rate_hz"] = number("simulation.sample_rate_hz", sim["sample_rate_hz"], 1.0, MAX_SAMPLE_RATE_HZ)
    sim["substeps"] = integer("simulation.substeps", sim["substeps"], 1, MAX_SUBSTEPS)
    sim["seed"] = integer("simulation.seed", sim["seed"], 0, 2**63 - 1)
    sim["torque_noise"] = number("simulation.torque_noise", sim["torque_noise"], 0.0, 1e6)
    for key in ("quantization", "friction"):
        sim[key] = boolean(f"simulation.{key}", sim[key])

    tr = s["trajectory"]
    lim = params.joint_limits
    for key in ("start_deg", "end_deg"):
        vals = [number(f"trajectory.{key}[{i}]", v) for i, v in enumerate(items(f"trajectory.{key}", tr[key], n))]
        for i, v in enumerate(vals):
            lo, hi = math.degrees(lim[i, 0]), math.degrees(lim[i, 1])
            if not lo <= v <= hi:
                raise ValidationError(f"trajectory.{key}[{i}]", f"joint {i + 1} at {v:g} deg is outside its limits "
                                      f"[{lo:g}, {hi:g}] deg")
        tr[key] = vals
    tr["duration_s"] = number("trajectory.duration_s", tr["duration_s"], 0.0, sim["duration_s"], open_low=True)
    tr["profile"] = one_of("trajectory.profile", tr["profile"], PROFILES)

    pay = s["payload"]
    pay["mass_kg"] = number("payload.mass_kg", pay["mass_kg"], 0.0, max_kg)
    pay["offset_m"] = number("payload.offset_m", pay["offset_m"], 0.0, MAX_OFFSET_M)
    events = []
    last = 0.0
    for i, ev in enumerate(items("payload.events", pay["events"])):
        field = f"payload.events[{i}]"
        if not isinstance(ev, Mapping):
            raise ValidationError(field, "expected a table {time_s, mass_kg}")
        reject_unknown(field, ev, ("time_s", "mass_kg"))
        for key in ("time_s", "mass_kg"):
            if key not in ev:
                raise ValidationError(f"{field}.{key}", "missing")
        t = number(f"{field}.time_s", ev["time_s"], 0.0, sim["duration_s"], open_low=True)
        if t <= last:
            raise ValidationError(f"{field}.time_s",
                                  f"events must be in increasing time order, got {t:g} after {last:g}")
        if t >= sim["duration_s"]:
            raise ValidationError(f"{field}.time_s", f"{t:g} s is not before the end ({sim['duration_s']:g} s)")
        events.append({"time_s": t, "mass_kg": number(f"{field}.mass_kg", ev["mass_kg"], 0.0, max_kg)})
        last = t
    pay["events"] = events

    ctl = s["controller"]
    ctl["natural_frequency_rad_s"] = number("controller.natural_frequency_rad_s", ctl["natural_frequency_rad_s"],
                                          0.0, math.pi * sim["sample_rate_hz"], open_low=True)
    ctl["damping_ratio"] = number("controller.damping_ratio", ctl["damping_ratio"], 0.0, 100.0, open_low=True)
    for key in ("initial_estimate_kg", "fixed_estimate_kg"):
        ctl[key] = number(f"controller.{key}", ctl[key], 0.0, max_kg)
    names = items("controller.controllers", ctl["controllers"], min_len=1)
    for i, c in enumerate(names):
        one_of(f"controller.controllers[{i}]", c, CONTROLLERS)
    if len(set(names)) != len(names):
        raise ValidationError("controller.controllers", f"lists a controller twice: {names}")

    cmp_ = s["comparators"]
    cmp_["slotine_li_gain"] = number("comparators.slotine_li_gain", cmp_["slotine_li_gain"], 0.0, 1e6)
    cmp_["akf_payload_noise"] = number("comparators.akf_payload_noise", cmp_["akf_payload_noise"], 0.0, 1e6)
    cmp_["akf_prior_sd_kg"] = number("comparators.akf_prior_sd_kg", cmp_["akf_prior_sd_kg"], 0.0, 1e3, open_low=True)
    cmp_["imm_stay_probability"] = number("comparators.imm_stay_probability", cmp_["imm_stay_probability"], 0.0,
                                        1.0, open_low=True)
    if cmp_["imm_stay_probability"] >= 1.0:
        raise ValidationError("comparators.imm_stay_probability", "must be below 1 (1 never lets the mode change)")

    est = s["estimator"]
    est["reading"] = one_of("estimator.reading", est["reading"], READINGS)
    est["direction"] = one_of("estimator.direction", est["direction"], DIRECTIONS)
    if est["reading"] == "absolute" and est["direction"] != "none":
        raise ValidationError("estimator.direction", f"{est['direction']!r} is only used with reading = "
                              "'incremental'; the absolute reading needs direction = 'none'")
    low = 0.0 if est["reading"] == "absolute" else -max_kg
    bank = [number(f"estimator.bank_kg[{i}]", v, low, max_kg)
            for i, v in enumerate(items("estimator.bank_kg", est["bank_kg"], min_len=2))]
    if len(set(bank)) != len(bank):
        raise ValidationError("estimator.bank_kg", f"duplicate hypotheses in {bank}")
    est["bank_kg"] = bank
    est["probability_floor"] = number("estimator.probability_floor", est["probability_floor"], 0.0, 1.0, open_low=True)
    if est["probability_floor"] >= 1.0 / len(bank):
        raise ValidationError("estimator.probability_floor", f"must be below 1/K = {1 / len(bank):.4g} for "
                              f"K = {len(bank)} hypotheses, got {est['probability_floor']:g}")
    est["forcing"] = boolean("estimator.forcing", est["forcing"])
    est["model_payload"] = one_of("estimator.model_payload", est["model_payload"], MODEL_PAYLOADS)
    est["estimate"] = one_of("estimator.estimate", est["estimate"], ESTIMATES)
    if est["estimate"] == "interpolated" and est["reading"] != "absolute":
        raise ValidationError("estimator.estimate", "'interpolated' needs reading = 'absolute'; the incremental "
                              "reading uses eq. 15 ('mean')")
    if est["estimate"] == "interpolated" and len(bank) < 3:
        raise ValidationError("estimator.estimate", f"'interpolated' fits a quadratic and needs at least 3 "
                              f"hypotheses, got {len(bank)}; use 'mean'")
    offsets = [number(f"estimator.centroid_bank_m[{i}]", v, 0.0, MAX_OFFSET_M)
               for i, v in enumerate(items("estimator.centroid_bank_m", est["centroid_bank_m"], min_len=2))]
    if len(set(offsets)) != len(offsets):
        raise ValidationError("estimator.centroid_bank_m", f"duplicate hypotheses in {offsets}")
    est["centroid_bank_m"] = offsets
    masses = [number(f"estimator.centroid_bank_kg[{i}]", v, 0.0, max_kg)
              for i, v in enumerate(items("estimator.centroid_bank_kg", est["centroid_bank_kg"], min_len=2))]
    if len(set(masses)) != len(masses):
        raise ValidationError("estimator.centroid_bank_kg", f"duplicate hypotheses in {masses}")
    est["centroid_bank_kg"] = masses
    joints = items("estimator.measured_joints", est["measured_joints"], min_len=1)
    est["measured_joints"] = [integer(f"estimator.measured_joints[{i}]", j, 1, n) for i, j in enumerate(joints)]
    if len(set(est["measured_joints"])) != len(joints):
        raise ValidationError("estimator.measured_joints", f"lists a joint twice: {joints}")
    est["likelihood_memory_s"] = number("estimator.likelihood_memory_s", est["likelihood_memory_s"], 0.0,
                                      MAX_DURATION_S, open_low=True)
    qn = est["process_noise"]
    if isinstance(qn, list):
        est["process_noise"] = [number(f"estimator.process_noise[{i}]", v, 0.0, 1e6, open_low=True)
                                for i, v in enumerate(items("estimator.process_noise", qn, n))]
    else:
        est["process_noise"] = number("estimator.process_noise", qn, 0.0, 1e6, open_low=True)
    return s


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; unreadable, non-UTF-8 or malformed files raise ValidationError."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ValidationError(str(p), f"cannot read: {exc.strerror}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValidationError(str(p), f"not UTF-8 text (byte {exc.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValidationError(str(p), f"not valid TOML: {exc}") from None


def load_scenario(source: str | Path | Mapping[str, Any] | None = None,
                  overrides: Mapping[str, Any] | None = None, **tables: Mapping[str, Any]) -> dict[str, Any]:
    """Resolve a scenario from a TOML path, a dict, or nothing (the defaults).

    ``overrides`` takes dotted names (``{"payload.mass_kg": 3.0}``); keyword arguments take
    whole tables (``payload={"mass_kg": 3.0}``).  Returns the validated, resolved dict.
    """
    if source is None:
        raw: dict[str, Any] = {}
    elif isinstance(source, Mapping):
        raw = copy.deepcopy(dict(source))
    else:
        raw = read_toml(source)
        model = raw.get("model")
        if isinstance(model, str) and model.endswith(".toml") and not Path(model).is_absolute():
            raw["model"] = str(Path(source).parent / model)
    resolved = merge(defaults(), raw)
    if tables:
        resolved = merge(resolved, tables)
    if overrides:
        resolved = set_dotted(resolved, overrides)
    return validate(resolved)


def describe() -> str:
    """Every field, its default and meaning, as Markdown (for the README)."""
    lines = []
    for table, fields in DEFAULTS.items():
        lines.append(f"`[{table}]`\n")
        for key, (default, doc) in fields.items():
            lines.append(f"- `{key}` = `{default!r}`: {doc}")
        lines.append("")
    return "\n".join(lines)


