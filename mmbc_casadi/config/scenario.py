"""Scenarios: every assumption of a closed-loop run, typed, with documented defaults.

A scenario is a TOML file (or a dict) with the tables below; every field has a default,
so an empty file is the paper's trajectory-1 case with a 2.3 kg payload.  Degrees in
files, radians in code.  :func:`parse_scenario` returns a :class:`Scenario`, a frozen,
keyword-only dataclass with one dataclass per table; :func:`load_scenario` returns the same
as the nested dict :meth:`Scenario.to_dict` (the form written to ``metrics.json``).  Bad
input raises :class:`~mmbc_casadi.errors.ValidationError` with one line naming the field.

The dataclass fields are the one source of each field's type, default and documentation
(``field.metadata["doc"]``); :func:`describe` renders them for the README's scenario
reference.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import itertools
import math
import tomllib
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, overload

import numpy as np

from mmbc_casadi.arm.params import BUILTIN_MODELS, ArmParams, load_params
from mmbc_casadi.errors import ValidationError, did_you_mean, reject_unknown
from mmbc_casadi.estimators import delta_mmae as dm
from mmbc_casadi.estimators.base import estimator_options
from mmbc_casadi.estimators.delta_mmae import (
    DIRECTIONS,
    ESTIMATES,
    FILTER_MODELS,
    MODEL_PAYLOADS,
    READINGS,
    START_COVARIANCES,
    Direction,
    Estimate,
    FilterModel,
    ModelPayload,
    Reading,
    StartCovariance,
)
from mmbc_casadi.estimators.registry import lookup, registered
from mmbc_casadi.files import read_input
from mmbc_casadi.kernels.declaration import WINDOWS
from mmbc_casadi.sim import mujoco_plant
from mmbc_casadi.sim.controller import check_sampled_loop
from mmbc_casadi.sim.mujoco_plant import DEFAULT_TIMESTEP_S as MUJOCO_TIMESTEP_S
from mmbc_casadi.sim.mujoco_plant import FRICTIONS as MUJOCO_FRICTIONS
from mmbc_casadi.sim.mujoco_plant import INTEGRATORS as MUJOCO_INTEGRATORS
from mmbc_casadi.sim.plant import FRICTION_MODELS
from mmbc_casadi.sim.trajectory import PROFILES, Trajectory
from mmbc_casadi.validate import boolean, integer, items, number, numbers, one_of

# The controllers the paper compares: the default of ``controller.controllers``.
PAPER_CONTROLLERS = ("mmbc", "smbc", "smbc-informed")


MAX_SAMPLE_RATE_HZ = 10_000.0
MAX_SUBSTEPS = 1000
MAX_DURATION_S = 600.0
MAX_SAMPLES = 500_000
"""The most control periods a run may have (e.g. 50 s at 10 kHz): its logs and time series are held in memory."""
MAX_OFFSET_M = 0.5
NOISE = "N^2 m^2 s"  # the unit of a torque noise strength
PLANTS = ("package", "mujoco")
"""``simulation.plant``: the package's own model, or MuJoCo (:mod:`mmbc_casadi.sim.mujoco_plant`)."""


def allowed_controllers() -> tuple[str, ...]:
    """The registered controller names (:mod:`mmbc_casadi.estimators`); ``module:Class`` names are allowed too."""
    return registered()


def _doc(text: str, optional: bool = False) -> dict[str, Any]:
    """A field's metadata: its documentation (the README's scenario reference); ``optional``: left out of the
    recorded scenario while at its default (:func:`_plain`)."""
    return {"doc": text, "optional": optional}


def _plain(value: Any, recorded: bool = False) -> Any:
    """Dataclasses as dicts (in field order), tuples as lists: the scenario as plain data.

    ``recorded``: the form ``metrics.json`` records, without the optional fields at their defaults
    (``metadata["optional"]``: a field added later leaves the record of a scenario without it unchanged)."""
    if is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name), recorded) for f in fields(value)
                if not (recorded and f.metadata.get("optional") and getattr(value, f.name) == _default(f))}
    if isinstance(value, (list, tuple)):
        return [_plain(v, recorded) for v in value]
    return value


def _default(f: Any) -> Any:
    """A dataclass field's default value (its factory's product for a mutable one)."""
    return f.default_factory() if f.default is MISSING else f.default


def _hypotheses(name: str, value: object, low: float, high: float, unit: str) -> tuple[float, ...]:
    """A bank: at least two distinct numbers in [low, high] ``unit``."""
    bank = numbers(name, value, min_len=2, low=low, high=high, unit=unit)
    if len(set(bank)) != len(bank):
        raise ValidationError(name, f"duplicate hypotheses in {bank}")
    return tuple(bank)


@dataclass(frozen=True)
class _Arm:
    """What the checks need to know of the arm model."""

    n: int
    max_kg: float
    limits_deg: tuple[tuple[float, float], ...]
    name: str = ""
    urdf: bool = False  # a URDF arm (MuJoCo can simulate it)
    source_sha256: str = ""  # of the parameter file's text (a URDF arm's sidecar and URDF)
    rated_kg: float = 5.0  # the rated payload: the default bank spans it

    @classmethod
    def of(cls, params: ArmParams) -> _Arm:
        lim = tuple((math.degrees(lo), math.degrees(hi)) for lo, hi in params.joint_limits)
        return cls(params.dof, params.payload_max_kg, lim, params.name, params.tip is not None,
                   hashlib.sha256(params.source_text.encode()).hexdigest(), params.rated_payload_kg)


def default_bank(rated_kg: float) -> tuple[float, float, float]:
    """The bank a scenario gets when it sets no ``estimator.bank_kg``: 0, half and all of the rated payload (kg).

    The paper's 0 / 2.5 / 5 kg on the PUMA-560 (``rated_kg = 5``), 0 / 1.5 / 3 kg on the Panda.
    """
    return (0.0, rated_kg / 2.0, rated_kg)


_ARMS: dict[tuple, _Arm] = {}


def _arm_of(model: str) -> _Arm:
    """The checks' view of the arm ``model``, read once per parameter file version (a sweep validates many cases).

    A parameter file's errors are named ``model``.
    """
    try:
        st = None if model in BUILTIN_MODELS else Path(model).stat()
    except OSError:
        st = None
    key = (model, None if st is None else (st.st_mtime_ns, st.st_size, st.st_ino))
    if key not in _ARMS or (st is None and model not in BUILTIN_MODELS):
        try:
            _ARMS[key] = _Arm.of(load_params(model))
        except ValidationError as exc:
            what = str(exc).split(": ", 1)[1] if exc.field == "name" else str(exc)
            raise ValidationError("model", what) from None
    return _ARMS[key]


def _check_mujoco_plant(arm: _Arm) -> None:
    """Raise a ValidationError (``simulation.plant``) unless MuJoCo can simulate ``arm``: a URDF arm, and the
    ``mujoco`` package installed (found without importing it)."""
    if not arm.urdf:
        raise ValidationError("simulation.plant", mujoco_plant.not_urdf(arm.name))
    if not mujoco_plant.installed():
        raise ValidationError("simulation.plant", mujoco_plant.MISSING)


_FILE_DIGESTS: dict[tuple, str] = {}


def _file_sha256(path: str) -> str:
    """The SHA-256 of a file's bytes, read once per version of it (path, mtime, size, inode); "" if unreadable."""
    try:
        st = Path(path).stat()
    except OSError:
        return ""
    key = (path, st.st_mtime_ns, st.st_size, st.st_ino)
    if key not in _FILE_DIGESTS:
        try:
            _FILE_DIGESTS[key] = hashlib.sha256(read_input(Path(path))).hexdigest()
        except ValidationError:
            return ""
    return _FILE_DIGESTS[key]


def source_digests(scenario: Mapping[str, Any]) -> dict[str, str]:
    """The SHA-256 of every file a resolved scenario names, by the field naming it.

    Parameters
    ----------
    scenario : Mapping
        A resolved scenario (:meth:`Scenario.to_dict`): its file paths absolute.

    Returns
    -------
    dict
        ``{"model": ..., "controller.controllers[1]": ...}`` for an arm file (its text and its
        URDF's) and each estimator's ``file.py``; empty when it names none (a shipped arm,
        registered estimators).
    """
    out = {}
    model = scenario.get("model")
    if isinstance(model, str) and model not in BUILTIN_MODELS:
        out["model"] = _arm_of(model).source_sha256
    names = scenario.get("controller", {}).get("controllers", ())
    for i, c in enumerate(names):
        if isinstance(c, str) and ".py:" in c:
            out[f"controller.controllers[{i}]"] = _file_sha256(c.rpartition(":")[0])
    return out


# --- the tables ------------------------------------------------------------------------------
# A table's ``_checked`` returns it validated, with canonical types (floats, tuples,
# PayloadEvent), or raises ValidationError naming the first bad field.  Some bounds depend on
# the arm (dof, joint limits, payload range) or on the simulation (duration, sample rate), so
# a table alone is not validated: Scenario.__post_init__ runs the checks, simulation first.


@dataclass(frozen=True, kw_only=True)
class Simulation:
    """``[simulation]``: the simulated time, rates and plant noise."""

    duration_s: float = field(default=2.0, metadata=_doc("simulated time (s)"))
    sample_rate_hz: float = field(default=142.0, metadata=_doc("controller, estimator and measurement rate (Hz)"))
    substeps: int = field(default=10, metadata=_doc("RK4 sub-steps per control period (plant 'package')"))
    seed: int = field(default=0, metadata=_doc("seed of the torque noise; the same for every controller"))
    torque_noise: float = field(
        default=0.01, metadata=_doc("strength Q of the white torque noise added to the plant (N^2 m^2 s)"))
    quantization: bool = field(default=True, metadata=_doc("quantize measured positions to the encoder resolution"))
    friction: bool = field(
        default=True, metadata=_doc("viscous + Coulomb friction in the plant (and its compensation)"))
    friction_model: str = field(default="smooth", metadata=_doc(
        f"plant 'package': its Coulomb friction law, one of {', '.join(FRICTION_MODELS)} (the model's own "
        "Fc tanh(qdot / eps), or dry friction with the same levels that can hold a joint still; the python engine)",
        optional=True))
    plant: str = field(default="package", metadata=_doc(
        "the simulated arm: 'package' (the package's own model, RK4) or 'mujoco' (MuJoCo built from the arm's "
        "URDF, URDF arms only, the python engine; pip install 'mmbc-casadi[mujoco]')", optional=True))
    mujoco_friction: str = field(default="package", metadata=_doc(
        f"plant 'mujoco': its joint friction, one of {', '.join(MUJOCO_FRICTIONS)} (the package's smooth law, or "
        "MuJoCo's dry friction, frictionloss, which can hold a joint still)", optional=True))
    mujoco_integrator: str = field(
        default="RK4", metadata=_doc(f"plant 'mujoco': MuJoCo's integrator, one of {', '.join(MUJOCO_INTEGRATORS)}",
                                       optional=True))
    mujoco_timestep_s: float = field(default=MUJOCO_TIMESTEP_S, metadata=_doc(
        "plant 'mujoco': MuJoCo's step (s), rounded to divide the control period evenly (at most the period)",
        optional=True))

    def _checked(self) -> Simulation:
        """Validated: duration in (0, 600] s, from one to MAX_SAMPLES periods, rate in [1, 10000] Hz, 1-1000
        sub-steps."""
        sim = Simulation(
            duration_s=number("simulation.duration_s", self.duration_s, 0.0, MAX_DURATION_S, open_low=True, unit="s"),
            sample_rate_hz=number("simulation.sample_rate_hz", self.sample_rate_hz, 1.0, MAX_SAMPLE_RATE_HZ,
                                  unit="Hz"),
            substeps=integer("simulation.substeps", self.substeps, 1, MAX_SUBSTEPS),
            seed=integer("simulation.seed", self.seed, 0, 2**63 - 1),
            torque_noise=number("simulation.torque_noise", self.torque_noise, 0.0, 1e6, unit=NOISE),
            quantization=boolean("simulation.quantization", self.quantization),
            friction=boolean("simulation.friction", self.friction),
            friction_model=one_of("simulation.friction_model", self.friction_model, FRICTION_MODELS),
            plant=one_of("simulation.plant", self.plant, PLANTS),
            mujoco_friction=one_of("simulation.mujoco_friction", self.mujoco_friction, MUJOCO_FRICTIONS),
            mujoco_integrator=one_of("simulation.mujoco_integrator", self.mujoco_integrator, MUJOCO_INTEGRATORS),
            mujoco_timestep_s=number("simulation.mujoco_timestep_s", self.mujoco_timestep_s, 0.0, 1.0,
                                     open_low=True, unit="s"),
        )
        if sim.samples > MAX_SAMPLES:
            raise ValidationError("simulation", f"{sim.duration_s:g} s at {sim.sample_rate_hz:g} Hz is {sim.samples} "
                                  f"control periods, more than the {MAX_SAMPLES} a run may have (every controller's "
                                  "time series is held in memory); shorten the run or lower the rate")
        if sim.plant != "package" and sim.friction_model != "smooth":
            raise ValidationError("simulation.friction_model", f"{sim.friction_model!r} is the package plant's; "
                                  f"plant {sim.plant!r} takes its friction from simulation.mujoco_friction")
        if sim.samples < 1:
            raise ValidationError("simulation.duration_s", f"{sim.duration_s:g} s is shorter than one control period "
                                  f"({1 / sim.sample_rate_hz:g} s at {sim.sample_rate_hz:g} Hz): no sample would run")
        return sim

    @property
    def samples(self) -> int:
        """Control periods simulated: the duration times the rate, rounded (the last sample is at samples / rate)."""
        return round(self.duration_s * self.sample_rate_hz)


@dataclass(frozen=True, kw_only=True)
class TrajectorySpec:
    """``[trajectory]``: the commanded move (see :class:`mmbc_casadi.sim.trajectory.Trajectory`)."""

    start_deg: tuple[float, ...] = field(
        default=(0.0, -135.0, 135.0), metadata=_doc("start pose, paper angles (deg); the paper's trajectory 1"))
    end_deg: tuple[float, ...] = field(default=(90.0, -90.0, 45.0), metadata=_doc("end pose, paper angles (deg)"))
    duration_s: float = field(default=1.5, metadata=_doc("move time (s); the arm holds the end pose afterwards"))
    profile: str = field(default="quintic", metadata=_doc(f"one of {', '.join(PROFILES)} (a move without via points)"))
    via_deg: tuple[tuple[float, ...], ...] = field(
        default=(), metadata=_doc("poses to pass through between start and end, paper angles (deg), one list per pose; "
                                  "the motion is then a smooth spline through them, at rest at both ends",
                                  optional=True))
    via_times_s: tuple[float, ...] = field(
        default=(), metadata=_doc("the time of each via pose (s), increasing, within (0, duration_s)", optional=True))

    def _checked(self, arm: _Arm, sim: Simulation) -> TrajectorySpec:
        """Validated: poses within the joint limits (deg), a move no longer than the run (s), via poses at increasing
        times inside it."""
        duration = number("trajectory.duration_s", self.duration_s, 0.0, sim.duration_s, open_low=True, unit="s")
        profile = one_of("trajectory.profile", self.profile, PROFILES)
        poses = items("trajectory.via_deg", self.via_deg)
        via = tuple(self._pose(f"via_deg[{j}]", arm, pose) for j, pose in enumerate(poses))
        times = tuple(numbers("trajectory.via_times_s", self.via_times_s, len(via), low=0.0, high=duration,
                              open_low=True, open_high=True, unit="s"))
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ValidationError("trajectory.via_times_s", f"must increase, got {list(times)}")
        if via and profile != "quintic":
            raise ValidationError("trajectory.profile", f"{profile!r} applies to a move without via points; a move "
                                  "through via points is a spline at rest at both ends: remove profile")
        return TrajectorySpec(start_deg=self._pose("start_deg", arm), end_deg=self._pose("end_deg", arm),
                              duration_s=duration, profile=profile, via_deg=via, via_times_s=times)

    def _pose(self, key: str, arm: _Arm, value: object = None) -> tuple[float, ...]:
        """``start_deg``, ``end_deg`` or a via pose: one angle per joint (deg), each within its joint's limits."""
        pose = numbers(f"trajectory.{key}", getattr(self, key) if value is None else value, arm.n)
        for i, (v, (lo, hi)) in enumerate(zip(pose, arm.limits_deg)):
            if not lo <= v <= hi:
                raise ValidationError(f"trajectory.{key}[{i}]", f"joint {i + 1} at {v:g} deg is outside its limits "
                                      f"[{lo:g}, {hi:g}] deg")
        return tuple(pose)

    def motion(self) -> Trajectory:
        """The move as a :class:`~mmbc_casadi.sim.trajectory.Trajectory` (radians): rest to rest, or through the
        via poses."""
        if self.via_deg:
            return Trajectory.via_points(np.array([0.0, *self.via_times_s, self.duration_s]),
                                         np.radians([self.start_deg, *self.via_deg, self.end_deg]))
        return Trajectory.rest_to_rest(np.radians(self.start_deg), np.radians(self.end_deg), self.duration_s,
                                       self.profile)


@dataclass(frozen=True, kw_only=True)
class PayloadEvent:
    """One payload change, an entry of ``payload.events``; both fields are required."""

    time_s: float = field(metadata=_doc("when the payload changes (s), after 0 and before the end"))
    mass_kg: float = field(metadata=_doc("the payload from then on (kg)"))

    @classmethod
    def _checked(cls, name: str, raw: object, after: float, arm: _Arm, sim: Simulation) -> PayloadEvent:
        """The event ``raw`` (a table or a PayloadEvent) named ``name``, later than ``after`` (s)."""
        if isinstance(raw, PayloadEvent):
            raw = _plain(raw)
        if not isinstance(raw, Mapping):
            raise ValidationError(name, "expected a table {time_s, mass_kg}")
        keys = [f.name for f in fields(cls)]
        reject_unknown(name, raw, keys)
        for key in keys:
            if key not in raw:
                raise ValidationError(f"{name}.{key}", "missing")
        end = sim.duration_s
        t = number(f"{name}.time_s", raw["time_s"], 0.0, end, open_low=True, unit="s")
        if t <= after:
            raise ValidationError(f"{name}.time_s", f"events must be in increasing time order, got {t:g} after "
                                  f"{after:g}")
        if t >= end:
            raise ValidationError(f"{name}.time_s", f"{t:g} s is not before the end ({end:g} s)")
        last = sim.samples / sim.sample_rate_hz
        if t > last + 1e-12:
            raise ValidationError(f"{name}.time_s", f"{t:g} s is after the last control sample ({last:g} s at "
                                  f"{sim.sample_rate_hz:g} Hz): it would never apply")
        return cls(time_s=t, mass_kg=number(f"{name}.mass_kg", raw["mass_kg"], 0.0, arm.max_kg, unit="kg"))


@dataclass(frozen=True, kw_only=True)
class Payload:
    """``[payload]``: the true payload, and when it changes."""

    mass_kg: float = field(default=2.3, metadata=_doc("payload at t = 0 (kg), a point mass at the wrist centre"))
    events: tuple[PayloadEvent, ...] = field(
        default=(), metadata=_doc("payload changes: a list of {time_s, mass_kg}, in time order"))
    offset_m: float = field(
        default=0.0, metadata=_doc("the payload's centre of mass beyond the wrist centre along the forearm (m); MMBC "
                                   "and the SMBC assume 0, the informed SMBC and mmbc-centroid do not"))

    def _checked(self, arm: _Arm, sim: Simulation) -> Payload:
        """Validated: masses within the arm's payload range (kg), events in order before the end (s)."""
        mass = number("payload.mass_kg", self.mass_kg, 0.0, arm.max_kg, unit="kg")
        offset = number("payload.offset_m", self.offset_m, 0.0, MAX_OFFSET_M, unit="m")
        events: list[PayloadEvent] = []
        for i, raw in enumerate(items("payload.events", self.events)):
            events.append(PayloadEvent._checked(f"payload.events[{i}]", raw, events[-1].time_s if events else 0.0,
                                               arm, sim))
        return Payload(mass_kg=mass, events=tuple(events), offset_m=offset)


@dataclass(frozen=True, kw_only=True)
class Controller:
    """``[controller]``: the PD design, the initial estimates, and which controllers run."""

    natural_frequency_rad_s: float = field(default=15.0, metadata=_doc("PD design natural frequency (rad/s)"))
    damping_ratio: float = field(default=1.0, metadata=_doc("PD design damping ratio (1 = critical)"))
    initial_estimate_kg: float = field(default=0.0, metadata=_doc("MMBC's payload estimate at t = 0 (kg)"))
    fixed_estimate_kg: float = field(
        default=0.0, metadata=_doc("the SMBC's constant payload estimate (kg); 0 is the paper's worst case"))
    controllers: tuple[str, ...] = field(
        default=PAPER_CONTROLLERS,
        metadata=_doc(f"which controllers to run: any of {', '.join(allowed_controllers())}, or an estimator of "
                      "your own as 'module:Class' or 'file.py:Class' (a path relative to the scenario file)"))

    def _checked(self, arm: _Arm, sim: Simulation) -> Controller:
        """Validated: natural frequency up to pi times the sample rate (rad/s) and a stable sampled loop, known
        controllers, once each."""
        nyquist = math.pi * sim.sample_rate_hz
        kw = dict(
            natural_frequency_rad_s=number("controller.natural_frequency_rad_s", self.natural_frequency_rad_s, 0.0,
                                           nyquist, open_low=True, unit="rad/s"),
            damping_ratio=number("controller.damping_ratio", self.damping_ratio, 0.0, 100.0, open_low=True),
            initial_estimate_kg=number("controller.initial_estimate_kg", self.initial_estimate_kg, 0.0, arm.max_kg,
                                       unit="kg"),
            fixed_estimate_kg=number("controller.fixed_estimate_kg", self.fixed_estimate_kg, 0.0, arm.max_kg,
                                     unit="kg"),
        )
        names = items("controller.controllers", self.controllers, min_len=1)
        for i, c in enumerate(names):
            if not (isinstance(c, str) and ":" in c):  # a 'module:Class' is imported once every field has passed
                one_of(f"controller.controllers[{i}]", c, allowed_controllers())
        if len(set(names)) != len(names):
            raise ValidationError("controller.controllers", f"lists a controller twice: {names}")
        # the sampled loop at the design inertia; the model's inertia range is checked when the gains are made
        check_sampled_loop(kw["natural_frequency_rad_s"], kw["damping_ratio"], 1.0 / sim.sample_rate_hz)
        return Controller(**kw, controllers=tuple(names))


@dataclass(frozen=True, kw_only=True)
class EstimatorSpec:
    """``[estimator]``: the Delta-MMAE bank (and the mmbc-centroid bank)."""

    bank_kg: tuple[float, ...] = field(
        default=(), metadata=_doc("the filters' payload hypotheses (kg), absolute or variations; [] = 0, half and "
                                  "all of the arm's rated payload (payload.rated_kg: 0, 2.5, 5 kg on the PUMA-560, "
                                  "0, 1.5, 3 kg on the Panda)"))
    probability_floor: float = field(
        default=1e-3, metadata=_doc("lower bound on every hypothesis probability, in (0, 1/K)"))
    reading: Reading = field(
        default="absolute", metadata=_doc(f"{' or '.join(READINGS)}: how the hypotheses are read (see README)"))
    direction: Direction = field(
        default="none", metadata=_doc(f"one of {', '.join(DIRECTIONS)}: sign rule f(r) of eq. 16 (incremental only)"))
    forcing: bool = field(default=True, metadata=_doc("filters include their hypothesis' payload forcing term"))
    process_noise: float | tuple[float, ...] = field(
        default=dm.DEFAULT_PROCESS_NOISE,
        metadata=_doc("the filters' torque noise strength Q (N^2 m^2 s), scalar or per joint"))
    model_payload: ModelPayload = field(
        default="estimate", metadata=_doc(f"one of {', '.join(MODEL_PAYLOADS)}: where each filter's F and G are "
                                          "evaluated"))
    estimate: Estimate = field(
        default=dm.DEFAULT_ESTIMATE,
        metadata=_doc(f"one of {', '.join(ESTIMATES)}: how a_hat is formed (absolute reading; see README)"))
    likelihood_memory_s: float = field(
        default=0.3, metadata=_doc("memory of the interpolated estimate's log-likelihood sums (s)"))
    window_memories_s: tuple[float, ...] = field(
        default=dm.DEFAULT_WINDOWS_S,
        metadata=_doc(f"the windowed estimate's {WINDOWS} memories (s), short to long"))
    window_gamma: float = field(
        default=dm.DEFAULT_WINDOW_GAMMA,
        metadata=_doc("the windowed estimate's confidence intervals, +- this many standard deviations"))
    filter_model: FilterModel = field(
        default=dm.DEFAULT_FILTER_MODEL,
        metadata=_doc(f"one of {', '.join(FILTER_MODELS)}: the filters' model, the paper's "
                      "closed loop (eqs. 19-23), the arm driven by the torque applied (F' at the measured "
                      "state, the desired torque held over the period), or that arm linearised about the "
                      "desired motion (its torque ramped over the period)"))
    restart_memory_s: float = field(
        default=dm.DEFAULT_RESTART_MEMORY_S,
        metadata=_doc("a change the windowed estimate detects, falling back to a window of shorter memory "
                      "than this (s), restarts it: the windows cleared, the filters' states moved to the "
                      "state at the new estimate (with model_payload = 'estimate'); 0 = never"))
    start_covariance: StartCovariance = field(
        default=dm.DEFAULT_START_COVARIANCE,
        metadata=_doc(f"one of {', '.join(START_COVARIANCES)}: the filters' position covariance at "
                      "t0: zero (the paper's P(t0) = 0) or the encoder's rounding variance q^2/12"))
    friction_gate_kg: float = field(
        default=0.0, metadata=_doc("gate the bank's evidence by the payload's excitation against the friction "
                                   "band: each sample counts w = g^2 / (g^2 + d^2), d the payload (kg) the "
                                   "Coulomb friction the model cannot pin down at the desired speed could hide, "
                                   "g this (kg); 0 = off (the python engine)", optional=True))
    centroid_bank_kg: tuple[float, ...] = field(
        default=(0.0, 1.0, 2.0, 3.0, 4.0, 5.0), metadata=_doc("mmbc-centroid: the masses of its two-dimensional bank"))
    centroid_bank_m: tuple[float, ...] = field(
        default=(0.0, 0.1, 0.2, 0.3, 0.4), metadata=_doc("mmbc-centroid: the centre-of-mass offsets of its bank (m)"))
    measured_joints: tuple[int, ...] = field(
        default=(), metadata=_doc("joints (1-based) whose encoders feed the estimators, [] = every joint; [2] is "
                                  "the paper's single-joint bank"))

    def _checked(self, arm: _Arm, controllers: tuple[str, ...] = ()) -> EstimatorSpec:
        """Validated, with the cross-field rules: reading/direction/estimate, floor below 1/K, distinct banks."""
        reading = one_of("estimator.reading", self.reading, READINGS)
        direction = one_of("estimator.direction", self.direction, DIRECTIONS)
        if reading == "absolute" and direction != "none":
            raise ValidationError("estimator.direction", f"{direction!r} is only used with reading = 'incremental'; "
                                  "the absolute reading needs direction = 'none'")
        unset = isinstance(self.bank_kg, (list, tuple)) and not self.bank_kg
        bank = _hypotheses("estimator.bank_kg", default_bank(arm.rated_kg) if unset else self.bank_kg,
                           0.0 if reading == "absolute" else -arm.max_kg, arm.max_kg, "kg")
        floor = number("estimator.probability_floor", self.probability_floor, 0.0, 1.0, open_low=True)
        if floor >= 1.0 / len(bank):
            raise ValidationError("estimator.probability_floor", f"must be below 1/K = {1 / len(bank):.4g} for "
                                  f"K = {len(bank)} hypotheses, got {floor:g}")
        forcing = boolean("estimator.forcing", self.forcing)
        model_payload = one_of("estimator.model_payload", self.model_payload, MODEL_PAYLOADS)
        estimate = one_of("estimator.estimate", self.estimate, ESTIMATES)
        if estimate == "interpolated" and reading != "absolute":
            raise ValidationError("estimator.estimate", "'interpolated' needs reading = 'absolute'; the incremental "
                                  "reading uses eq. 15 ('mean')")
        if estimate == "interpolated" and len(bank) < 3:
            raise ValidationError("estimator.estimate", f"'interpolated' fits a quadratic and needs at least 3 "
                                  f"hypotheses, got {len(bank)}; use 'mean'")
        offsets = _hypotheses("estimator.centroid_bank_m", self.centroid_bank_m, 0.0, MAX_OFFSET_M, "m")
        # the centroid bank is held to the arm's payload range where it runs (its default spans 0-5 kg)
        masses = _hypotheses("estimator.centroid_bank_kg", self.centroid_bank_kg, 0.0,
                             arm.max_kg if "mmbc-centroid" in controllers else math.inf, "kg")
        joints = items("estimator.measured_joints", self.measured_joints) or list(range(1, arm.n + 1))
        measured = tuple(integer(f"estimator.measured_joints[{i}]", j, 1, arm.n) for i, j in enumerate(joints))
        if len(set(measured)) != len(measured):
            raise ValidationError("estimator.measured_joints", f"lists a joint twice: {joints}")
        memory = number("estimator.likelihood_memory_s", self.likelihood_memory_s, 0.0, MAX_DURATION_S,
                        open_low=True, unit="s")
        windows = tuple(numbers("estimator.window_memories_s", self.window_memories_s, WINDOWS, low=0.0,
                                high=MAX_DURATION_S, open_low=True, unit="s"))
        if list(windows) != sorted(set(windows)):
            raise ValidationError("estimator.window_memories_s", f"must increase from short to long, got {windows}")
        gamma = number("estimator.window_gamma", self.window_gamma, 0.0, 100.0, open_low=True)
        if estimate == "windowed" and reading != "absolute":
            raise ValidationError("estimator.estimate", "'windowed' needs reading = 'absolute'")
        if estimate == "windowed" and len(bank) < 3:
            raise ValidationError("estimator.estimate", f"'windowed' fits quadratics and needs at least 3 "
                                  f"hypotheses, got {len(bank)}; use 'mean'")
        start = one_of("estimator.start_covariance", self.start_covariance, START_COVARIANCES)
        filter_model = one_of("estimator.filter_model", self.filter_model, FILTER_MODELS)
        restart = number("estimator.restart_memory_s", self.restart_memory_s, 0.0, MAX_DURATION_S, unit="s")
        gate = number("estimator.friction_gate_kg", self.friction_gate_kg, 0.0, 1e3, unit="kg")
        qn = self.process_noise
        noise = (tuple(numbers("estimator.process_noise", qn, arm.n, low=0.0, high=1e6, open_low=True, unit=NOISE))
                 if isinstance(qn, (list, tuple)) else
                 number("estimator.process_noise", qn, 0.0, 1e6, open_low=True, unit=NOISE))
        return EstimatorSpec(bank_kg=bank, probability_floor=floor, reading=reading, direction=direction,
                         forcing=forcing, process_noise=noise, model_payload=model_payload,
                         estimate=estimate, likelihood_memory_s=memory, window_memories_s=windows,
                         window_gamma=gamma, start_covariance=start, filter_model=filter_model,
                         restart_memory_s=restart, friction_gate_kg=gate,
                         centroid_bank_kg=masses, centroid_bank_m=offsets, measured_joints=measured)


@dataclass(frozen=True, kw_only=True)
class Comparators:
    """``[comparators]``: the options of the comparison schemes (slotine-li, akf, imm)."""

    slotine_li_gain: float = field(
        default=200.0, metadata=_doc("Slotine-Li adaptation gain gamma in a_hat' = -gamma Y_p' s (kg^2 / (N m rad))"))
    akf_payload_noise: float = field(
        default=10.0, metadata=_doc("augmented-state filter: random-walk strength of the payload (kg^2/s)"))
    akf_prior_sd_kg: float = field(
        default=5.0, metadata=_doc("augmented-state filter: standard deviation of the initial payload estimate (kg)"))
    imm_stay_probability: float = field(
        default=0.99, metadata=_doc("IMM: probability of staying in a hypothesis from one sample to the next"))

    def _checked(self) -> Comparators:
        """Validated: non-negative gains and noises, a stay probability in (0, 1)."""
        stay = self.imm_stay_probability
        out = Comparators(
            slotine_li_gain=number("comparators.slotine_li_gain", self.slotine_li_gain, 0.0, 1e6,
                                   unit="kg^2 / (N m rad)"),
            akf_payload_noise=number("comparators.akf_payload_noise", self.akf_payload_noise, 0.0, 1e6,
                                     unit="kg^2/s"),
            akf_prior_sd_kg=number("comparators.akf_prior_sd_kg", self.akf_prior_sd_kg, 0.0, 1e3, open_low=True,
                                   unit="kg"),
            imm_stay_probability=number("comparators.imm_stay_probability", stay, 0.0, 1.0, open_low=True),
        )
        if out.imm_stay_probability >= 1.0:
            raise ValidationError("comparators.imm_stay_probability", "must be below 1 (1 never lets the mode change)")
        return out


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A whole closed-loop run: the arm model and one dataclass per table.

    Constructing one validates it (``__post_init__``), so every instance is valid, also one
    made by :func:`dataclasses.replace`; its tables then hold canonical types (floats,
    tuples, :class:`PayloadEvent`).  Build one from file data with :meth:`from_mapping`,
    change it by dotted names with :meth:`with_overrides`, and get the plain form recorded
    in ``metrics.json`` with :meth:`to_dict`.

    Attributes
    ----------
    model : str
        The arm: a built-in name or a parameter file.
    description : str
        Free text.
    trajectory : TrajectorySpec
        The commanded move.
    payload : Payload
        The true payload and its changes.
    simulation : Simulation
        Simulated time, rates and plant noise.
    controller : Controller
        PD design, initial estimates, which controllers run.
    estimator : EstimatorSpec
        The Delta-MMAE bank.
    comparators : Comparators
        Options of the comparison schemes.
    estimators : dict
        ``[estimators.<name>]``: the own options of the listed estimators that have an ``Options`` class,
        by controller name (validated by it; recorded only where given).
    """

    model: str = field(default="puma560", metadata=_doc("arm model: built-in name or parameter file"))
    description: str = field(default="", metadata=_doc("free text"))
    trajectory: TrajectorySpec = field(default_factory=TrajectorySpec, metadata=_doc("the commanded move"))
    payload: Payload = field(default_factory=Payload, metadata=_doc("the true payload and its changes"))
    simulation: Simulation = field(default_factory=Simulation, metadata=_doc("simulated time, rates and plant noise"))
    controller: Controller = field(
        default_factory=Controller, metadata=_doc("PD design, initial estimates, which controllers run"))
    estimator: EstimatorSpec = field(default_factory=EstimatorSpec, metadata=_doc("the Delta-MMAE bank"))
    comparators: Comparators = field(default_factory=Comparators, metadata=_doc("options of the comparison schemes"))
    estimators: dict[str, dict[str, Any]] = field(
        default_factory=dict, hash=False,
        metadata={**_doc("[estimators.<name>]: the options of an estimator of the scenario's controllers that has "
                         "its own (its Options class)", optional=True), "free": True})

    def __post_init__(self) -> None:
        model = self.model
        if not isinstance(model, str) or not (model in BUILTIN_MODELS or model.endswith((".toml", ".urdf"))):
            raise ValidationError("model", f"got {model!r}; allowed: {', '.join(BUILTIN_MODELS)}, a .toml arm file or "
                                           "a .urdf with its sidecar")
        if not isinstance(self.description, str):
            raise ValidationError("description", "expected a string")
        for name, cls in TABLES.items():
            if not isinstance(getattr(self, name), cls):
                raise ValidationError(name, f"expected a {cls.__name__}, got {type(getattr(self, name)).__name__}")
        arm = _arm_of(model)
        sim = self.simulation._checked()
        if sim.plant == "mujoco":
            _check_mujoco_plant(arm)
        controller = self.controller._checked(arm, sim)
        checked = {"simulation": sim, "trajectory": self.trajectory._checked(arm, sim),
                   "payload": self.payload._checked(arm, sim), "controller": controller,
                   "comparators": self.comparators._checked(),
                   "estimator": self.estimator._checked(arm, controller.controllers)}
        for name, table in checked.items():
            object.__setattr__(self, name, table)
        for c in controller.controllers:  # last: importing the user's 'module:Class' runs its code
            if ":" in c:
                lookup(c)
        object.__setattr__(self, "estimators", self._checked_estimators(controller.controllers))

    def _checked_estimators(self, controllers: tuple[str, ...]) -> dict[str, dict[str, Any]]:
        """Validated ``[estimators.<name>]`` tables: each of a listed controller whose Options accepts it."""
        given = self.estimators
        if not isinstance(given, Mapping):
            raise ValidationError("estimators", f"expected a table of tables, got {type(given).__name__}")
        out: dict[str, dict[str, Any]] = {}
        for name, table in given.items():
            if name not in controllers:
                raise ValidationError(f"estimators.{name}", f"is not one of controller.controllers {list(controllers)}")
            if not isinstance(table, Mapping):
                raise ValidationError(f"estimators.{name}", f"expected a table, got {type(table).__name__}")
            estimator_options(lookup(name), table, f"estimators.{name}")
            out[name] = copy.deepcopy(dict(table))
        return out

    def options_of(self, name: str) -> Any:
        """The options of one of the scenario's controllers.

        Parameters
        ----------
        name : str
            One of ``controller.controllers``.

        Returns
        -------
        object or None
            Its ``Options`` built from ``[estimators.<name>]`` (the defaults where the table is missing),
            or None for an estimator without options.
        """
        return estimator_options(lookup(name), self.estimators.get(name), f"estimators.{name}")

    @classmethod
    def from_mapping(cls, raw: Mapping[str, Any], *, source: str | Path | None = None) -> Scenario:
        """Validate a scenario given as tables (a TOML file's data or a dict).

        Parameters
        ----------
        raw : Mapping
            ``{"payload": {"mass_kg": 3.0}, ...}``; a missing field takes its default.
        source : str or Path, optional
            The file ``raw`` was read from: a relative ``model`` path is taken relative to
            its folder.

        Returns
        -------
        Scenario
            Validated, every missing field at its default.

        Raises
        ------
        ValidationError
            One line naming the first bad field; unknown keys get a "did you mean" hint.
        """
        if not isinstance(raw, Mapping):
            raise ValidationError("scenario", f"expected a table, got {type(raw).__name__}")
        folder = Path.cwd() if source is None else Path(source).parent
        return cls._from_resolved(merge(_defaults(), _rooted(raw, folder)))

    @classmethod
    def _from_resolved(cls, s: Mapping[str, Any]) -> Scenario:
        """From a mapping that has every table and key (:func:`merge` over :func:`defaults`)."""
        return cls(model=s["model"], description=s["description"], estimators=s.get("estimators", {}),
                   **{k: t(**s[k]) for k, t in TABLES.items()})

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario as plain data.

        Returns
        -------
        dict
            Dicts and lists of every table and field: what ``metrics.json`` records (the optional fields only
            where they are set).
        """
        return _plain(self, recorded=True)

    def check_arm(self, params: ArmParams, field: str = "model") -> None:
        """Refuse an arm other than the scenario's ``model`` (a model loaded from another file, or another arm).

        Parameters
        ----------
        params : ArmParams
            The arm's parameters (``Model.params``).
        field : str
            The argument the message names.

        Raises
        ------
        ValidationError
            The arm's parameter file text or joint count differ from the scenario's model's.
        """
        arm = _arm_of(self.model)
        if params.dof != arm.n or hashlib.sha256(params.source_text.encode()).hexdigest() != arm.source_sha256:
            raise ValidationError(field, f"the arm {params.name!r} ({params.dof} joints) is not the scenario's "
                                  f"model {self.model!r} ({arm.n} joints); load that one, or set the scenario's model")

    def with_overrides(self, dotted: Mapping[str, Any]) -> Scenario:
        """A validated copy with fields replaced by dotted name.

        Parameters
        ----------
        dotted : Mapping
            ``{"payload.mass_kg": 3.0, ...}``.

        Returns
        -------
        Scenario
            The new scenario.

        Raises
        ------
        ValidationError
            A bad field or value, named.
        """
        return Scenario.from_mapping(set_dotted(self.to_dict(), dotted))


TABLES: dict[str, type] = {f.name: f.default_factory for f in fields(Scenario)  # type: ignore[misc]
                           if f.default_factory is not MISSING and not f.metadata.get("free")}
"""The typed tables of a scenario (``[estimators.<name>]``, whose keys are the estimators' own, is not one)."""

FREE_TABLES = tuple(f.name for f in fields(Scenario) if f.metadata.get("free"))
"""Tables whose keys are not the schema's: ``estimators`` (checked by each estimator's Options)."""


def defaults() -> dict[str, Any]:
    """The default scenario as plain data, from the dataclass fields' defaults (a new copy each call)."""
    return copy.deepcopy(_defaults())


@functools.cache
def _defaults() -> dict[str, Any]:
    """:func:`defaults`, made once: the base every resolution merges over (:func:`merge` copies it)."""
    return {f.name: _plain(f.default if f.default_factory is MISSING else f.default_factory())  # type: ignore[misc]
            for f in fields(Scenario)}


def merge(base: dict[str, Any], update: Mapping[str, Any], where: str = "") -> dict[str, Any]:
    """Deep-merge ``update`` into a copy of ``base``; unknown tables and keys are rejected.

    Each value of the result is copied once: ``update``'s where it gives one, else ``base``'s."""
    given = {}
    for key, value in update.items():
        name = f"{where}{key}"
        if key not in base:
            raise ValidationError(name, f"unknown key{did_you_mean(key, base)}; allowed: {', '.join(sorted(base))}")
        if not where and key in FREE_TABLES:
            if not isinstance(value, Mapping):
                raise ValidationError(name, f"expected a table, got {type(value).__name__}")
            merged = copy.deepcopy(base[key])
            for sub, table in value.items():  # one estimator's table merged key by key, as a typed table is
                old = merged.get(sub)
                both = isinstance(old, dict) and isinstance(table, Mapping)
                merged[sub] = {**old, **copy.deepcopy(dict(table))} if both else copy.deepcopy(table)
            given[key] = merged
        elif isinstance(base[key], dict):
            if not isinstance(value, Mapping):
                raise ValidationError(name, f"expected a table, got {type(value).__name__}")
            given[key] = merge(base[key], value, f"{name}.")
        else:
            given[key] = copy.deepcopy(value)
    return {key: given[key] if key in given else copy.deepcopy(value) for key, value in base.items()}


@overload
def set_dotted(data: Scenario, dotted: Mapping[str, Any]) -> Scenario: ...
@overload
def set_dotted(data: Mapping[str, Any], dotted: Mapping[str, Any]) -> dict[str, Any]: ...
def set_dotted(data: Scenario | Mapping[str, Any], dotted: Mapping[str, Any]) -> Scenario | dict[str, Any]:
    """Apply overrides given as ``{"payload.mass_kg": 3.0, ...}``.

    A :class:`Scenario` gives a validated Scenario; a mapping gives the merged dict
    (unknown keys rejected, values checked when it is loaded).
    """
    if isinstance(data, Scenario):
        return data.with_overrides(dotted)
    update: dict[str, Any] = {}
    for key, value in dotted.items():
        parts = key.split(".")
        node = update
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return merge(dict(data), update)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; unreadable, non-UTF-8 or malformed files, and anything but a regular file of at most
    :data:`mmbc_casadi.files.MAX_INPUT_BYTES`, raise ValidationError."""
    p = Path(path)
    data = read_input(p)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValidationError(str(p), f"not UTF-8 text (byte {exc.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValidationError(str(p), f"not valid TOML: {exc}") from None


def _rooted_path(path: str, folder: Path) -> str:
    """``path`` as an absolute, normalised path, a relative one taken relative to ``folder``."""
    return str((folder / path).resolve())


def _rooted(raw: Mapping[str, Any], folder: Path) -> Mapping[str, Any]:
    """``raw`` with its file paths made absolute, relative ones taken relative to ``folder``.

    The paths are a ``model`` parameter file (``.toml``, ``.urdf``) and the ``file.py`` of a
    ``controller.controllers`` entry ``file.py:Class``.  Absolute and normalised, they name the
    same files whatever the working directory (a Dask worker's, or a later run's) and however
    they were spelled.

    Parameters
    ----------
    raw : Mapping
        A scenario's tables (unchecked).
    folder : Path
        The folder relative paths are relative to: the scenario file's, else the working directory.

    Returns
    -------
    Mapping
        ``raw`` itself when nothing changes, else a shallow copy.
    """
    model = raw.get("model")
    if isinstance(model, str) and model.endswith((".toml", ".urdf")):
        raw = {**raw, "model": _rooted_path(model, folder)}

    def rooted(c: object) -> object:
        if not (isinstance(c, str) and ".py:" in c):
            return c
        path, _, cls = c.rpartition(":")
        return f"{_rooted_path(path, folder)}:{cls}"

    ctl = raw.get("controller")
    names = ctl.get("controllers") if isinstance(ctl, Mapping) else None
    if isinstance(names, (list, tuple)) and any(isinstance(c, str) and ".py:" in c for c in names):
        raw = {**raw, "controller": {**ctl, "controllers": [rooted(c) for c in names]}}
    options = raw.get("estimators")
    if isinstance(options, Mapping):  # [estimators."file.py:Class"] names the controller as the list does
        raw = {**raw, "estimators": {rooted(name): table for name, table in options.items()}}
    return raw


def rooted_overrides(dotted: Mapping[str, Any], folder: Path) -> dict[str, Any]:
    """Dotted overrides (``{"model": "arm.toml"}``, ``{"controller.controllers": [...]}``) with their file
    paths made absolute as :func:`_rooted` does, relative ones taken relative to ``folder``.

    Parameters
    ----------
    dotted : Mapping
        Fields by dotted name.
    folder : Path
        The folder relative paths are relative to.

    Returns
    -------
    dict
        The same keys; values naming files rooted.
    """
    out = {}
    for key, value in dotted.items():
        parts = key.split(".")
        rooted: Any = _rooted(_nest(parts, value), folder)
        for p in parts:
            rooted = rooted[p]
        out[key] = rooted
    return out


def _nest(parts: list[str], value: Any) -> dict[str, Any]:
    """``{"a": {"b": value}}`` for ``parts`` ``["a", "b"]``."""
    for p in reversed(parts):
        value = {p: value}
    return value


ScenarioSource = str | Path | Mapping[str, Any] | Scenario | None  # what parse_scenario reads

SHIPPED_PACKAGE = "mmbc_casadi.config.scenarios"
"""Where the shipped scenario and sweep files live (installed with the package)."""


def _shipped_folder() -> Path:
    from importlib import resources

    return Path(str(resources.files(SHIPPED_PACKAGE)))


def shipped_files() -> dict[str, Path]:
    """The shipped scenario and sweep files by name: ``{"fig2": .../fig2.toml, ...}``, sorted by name."""
    return {p.stem: p for p in sorted(_shipped_folder().glob("*.toml"))}


def scenario_file(name: str) -> Path:
    """The path of a shipped scenario or sweep file, e.g. ``scenario_file("fig2.toml")``."""
    return _shipped_folder() / name


def resolve_source(source: str | Path) -> Path:
    """A file path as given, or a shipped file's path for a bare name such as ``"fig4"`` (or ``"fig4.toml"``).

    A file that exists at ``source`` always wins; otherwise a name without a folder that matches a shipped
    file (:func:`shipped_files`) gives that file, so shipped studies can be named from any folder, also one
    holding a folder of that name (``mmbc simulate fig2 --out fig2`` makes one).
    """
    path = Path(source)
    if (path.exists() and not path.is_dir()) or path.parent != Path():
        return path
    return shipped_files().get(path.name.removesuffix(".toml"), path)


def parse_scenario(source: ScenarioSource = None, overrides: Mapping[str, Any] | None = None,
                   **tables: Mapping[str, Any]) -> Scenario:
    """Resolve a scenario from a TOML path, a dict, a Scenario, or nothing (the defaults).

    Parameters
    ----------
    source : str, Path, Mapping, Scenario or None
        A scenario file, the name of a shipped one (``"fig4"``, see :func:`shipped_files`), its data,
        or None for every default.
    overrides : Mapping, optional
        Fields by dotted name, applied last: ``{"payload.mass_kg": 3.0}``.
    **tables : Mapping
        Whole tables merged over ``source``: ``payload={"mass_kg": 3.0}``.

    Returns
    -------
    Scenario
        Validated; :class:`~mmbc_casadi.errors.ValidationError` names the first bad field.
    """
    folder = Path.cwd()
    if source is None:
        raw: Mapping[str, Any] = {}
    elif isinstance(source, Scenario):
        raw = source.to_dict()
    elif isinstance(source, Mapping):
        raw = source
    else:
        source = resolve_source(source)
        raw, folder = read_toml(source), Path(source).parent
    # file paths, in the file, its overrides and tables alike, are the file's folder's (else the cwd's), made
    # absolute now: the scenario names the same files wherever it later runs
    resolved = merge(_defaults(), _rooted(raw, folder))
    if tables:
        resolved = merge(resolved, _rooted(tables, folder))
    if overrides:
        resolved = set_dotted(resolved, rooted_overrides(overrides, folder))
    return Scenario._from_resolved(resolved)


def load_scenario(source: ScenarioSource = None, overrides: Mapping[str, Any] | None = None,
                  **tables: Mapping[str, Any]) -> dict[str, Any]:
    """:func:`parse_scenario` as the resolved nested dict (``Scenario.to_dict()``).

    ``overrides`` takes dotted names (``{"payload.mass_kg": 3.0}``); keyword arguments take
    whole tables (``payload={"mass_kg": 3.0}``).
    """
    return parse_scenario(source, overrides, **tables).to_dict()


def describe() -> str:
    """Every field, its default and meaning, as Markdown (the README's scenario reference)."""
    lines = []
    for table, cls in TABLES.items():
        lines.append(f"`[{table}]`\n")
        for f in fields(cls):
            lines.append(f"- `{f.name}` = `{_plain(f.default)!r}`: {f.metadata['doc']}")
        lines.append("")
    return "\n".join(lines)
