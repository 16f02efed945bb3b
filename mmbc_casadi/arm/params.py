"""Arm parameter files: read, check and hold the physical data of a serial arm.

An arm is a DH parameter file (TOML, see ``data/puma560.toml``) or a URDF with a TOML sidecar
(:mod:`mmbc_casadi.arm.urdf`, see ``data/ur5.toml``).  Lengths in metres, masses in kg,
inertias in kg m^2, angles in degrees in the files and radians everywhere in code.
"""

from __future__ import annotations

import functools
import math
import os
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from mmbc_casadi.arm import urdf  # the URDF reader; it imports the shared data types from arm.core, not this module
from mmbc_casadi.arm.core import (  # re-exported: ArmParams and its kin have been imported from here
    MAX_JOINTS,
    MAX_NAME_CHARS,
    ArmParams,
    DHPlacement,
    Joint,
    OriginPlacement,
    arm_name,
    check_joint_count,
    rated_payload,
    read_text,
    urdf_source_text,
)
from mmbc_casadi.errors import ValidationError, reject_unknown
from mmbc_casadi.validate import integer, number, numbers

_JOINT_KEYS = {
    "d_m": "float", "a_m": "float", "alpha_deg": "float", "mass_kg": "nonneg",
    "com_m": "vec3", "inertia_kg_m2": "vec6", "motor_inertia_kg_m2": "nonneg",
    "gear_ratio": "nonzero", "motor_viscous_nm_s_rad": "nonneg", "motor_coulomb_nm": "vec2",
    "torque_limit_nm": "positive", "encoder_counts_per_deg": "positive",
    "limits_deg": "vec2", "paper_sign": "sign", "paper_offset_deg": "float",
}
_TOP_KEYS = {"name", "description", "gravity_m_s2", "coulomb_smoothing_rad_s", "payload", "joints"}
_PAYLOAD_KEYS = {"link", "offset_m", "max_kg", "rated_kg"}
__all__ = ["BUILTIN_MODELS", "MAX_JOINTS", "MAX_NAME_CHARS", "ArmParams", "DHPlacement", "Joint", "OriginPlacement",
           "arm_name", "builtin_source_text", "check_joint_count", "load_params", "parse_params", "rated_payload",
           "read_text", "urdf_source_text"]

# Each kind of number in a parameter file: the bounds it is checked against (mmbc_casadi.validate.number).
_BOUNDS: dict[str, dict[str, Any]] = {"float": {}, "nonneg": {"low": 0.0}, "positive": {"low": 0.0, "open_low": True},
                                      "nonzero": {}, "sign": {}}


def _number(field: str, value: object, kind: str) -> float:
    """One number of a parameter file, checked as its ``kind`` of :data:`_JOINT_KEYS` says."""
    v = number(field, value, **_BOUNDS[kind])
    if kind == "nonzero" and v == 0:
        raise ValidationError(field, "must be non-zero")
    if kind == "sign" and v not in (-1.0, 1.0):
        raise ValidationError(field, f"must be 1 or -1, got {v:g}")
    return v


def _joint(i: int, raw: object) -> Joint:
    table = f"joints[{i}]"
    if not isinstance(raw, dict):
        raise ValidationError(table, "expected a table")
    reject_unknown(table, raw, _JOINT_KEYS)
    vals: dict[str, object] = {}
    for key, kind in _JOINT_KEYS.items():
        if key not in raw:
            raise ValidationError(f"{table}.{key}", "missing")
        field = f"{table}.{key}"
        if kind.startswith("vec"):
            vals[key] = tuple(numbers(field, raw[key], int(kind[3:])))
        else:
            vals[key] = _number(field, raw[key], kind)
    lo, hi = vals["limits_deg"]  # type: ignore[misc]
    if not lo < hi:
        raise ValidationError(f"{table}.limits_deg", f"lower limit must be below upper, got {[lo, hi]}")
    inertia = vals["inertia_kg_m2"]
    if min(inertia[:3]) < 0:  # type: ignore[index]
        raise ValidationError(f"{table}.inertia_kg_m2", "principal moments must be >= 0")
    g = abs(vals["gear_ratio"])  # type: ignore[arg-type]
    coulomb = vals["motor_coulomb_nm"]
    return Joint(
        name=f"joint{i + 1}",
        placement=DHPlacement(d_m=vals["d_m"], a_m=vals["a_m"], alpha_rad=math.radians(vals["alpha_deg"])),  # type: ignore[arg-type]
        mass_kg=vals["mass_kg"], com_m=vals["com_m"], inertia_kg_m2=inertia,  # type: ignore[arg-type]
        reflected_inertia=vals["motor_inertia_kg_m2"] * g**2,  # type: ignore[operator]
        viscous_link=vals["motor_viscous_nm_s_rad"] * g**2,  # type: ignore[operator]
        coulomb_link=(coulomb[0] * g, coulomb[1] * g),  # type: ignore[index]
        torque_limit_nm=vals["torque_limit_nm"],  # type: ignore[arg-type]
        encoder_counts_per_deg=vals["encoder_counts_per_deg"],  # type: ignore[arg-type]
        limits_rad=(math.radians(lo), math.radians(hi)),
        paper_sign=int(vals["paper_sign"]), paper_offset_rad=math.radians(vals["paper_offset_deg"]),  # type: ignore[arg-type]
    )


@functools.lru_cache(maxsize=64)
def parse_params(text: str, origin: str = "<string>") -> ArmParams:
    """Parse and check the TOML text of a parameter file (one parse per text and origin in a process: the
    parameters are immutable, and a sweep loads its arm at every case)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValidationError(origin, f"not valid TOML: {exc}") from None
    reject_unknown("", raw, _TOP_KEYS)
    for key in ("name", "joints", "payload", "gravity_m_s2"):
        if key not in raw:
            raise ValidationError(key, "missing")
    arm_name("name", raw["name"])
    joints_raw = raw["joints"]
    if not isinstance(joints_raw, list) or not joints_raw:
        raise ValidationError("joints", "expected at least one [[joints]] table")
    check_joint_count("joints", len(joints_raw), f"[[joints]] tables in {origin}")
    joints = tuple(_joint(i, j) for i, j in enumerate(joints_raw))
    pay = raw["payload"]
    if not isinstance(pay, dict):
        raise ValidationError("payload", "expected a table")
    reject_unknown("payload", pay, _PAYLOAD_KEYS)
    link = integer("payload.link", pay.get("link", len(joints)), 1, len(joints))
    return ArmParams(
        name=raw["name"],
        description=str(raw.get("description", "")),
        gravity_m_s2=_number("gravity_m_s2", raw["gravity_m_s2"], "nonneg"),
        coulomb_smoothing_rad_s=_number("coulomb_smoothing_rad_s", raw.get("coulomb_smoothing_rad_s", 0.0), "nonneg"),
        joints=joints,
        payload_link=link,
        payload_offset_m=tuple(numbers("payload.offset_m", pay.get("offset_m", [0.0, 0.0, 0.0]), 3)),  # type: ignore[arg-type]
        payload_max_kg=(most := _number("payload.max_kg", pay.get("max_kg", 10.0), "positive")),
        source_text=text,
        payload_rated_kg=rated_payload(pay, most),
    )


BUILTIN_MODELS = ("puma560", "ur5", "panda")
"""The shipped arms: the PUMA-560's DH file and the UR5's and Panda's URDF sidecars (``data/``)."""


def _data_folder() -> Path:
    return Path(str(resources.files("mmbc_casadi.arm.data")))


def load_params(name_or_path: str | Path = "puma560", *, tip: str | None = None) -> ArmParams:
    """Load a shipped arm by name, or an arm file by path.

    Parameters
    ----------
    name_or_path : str or Path
        A name of :data:`BUILTIN_MODELS`, the path of a DH parameter file (``.toml``, see
        ``data/puma560.toml``), of a URDF sidecar (``.toml`` with a ``urdf`` key) or of a ``.urdf``
        (with its sidecar ``<stem>.toml`` beside it, if there is one; see :mod:`mmbc_casadi.arm.urdf`).
    tip : str, optional
        A URDF arm's last link (default: its sidecar's ``tip``).

    Raises
    ------
    ValidationError
        An unknown name, a missing or malformed file, or ``tip`` given for a DH file.
    """
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_MODELS:
        path = _data_folder() / f"{name_or_path}.toml"
    else:
        path = Path(name_or_path)
        if path.suffix not in (".toml", ".urdf") or not os.path.lexists(path):
            raise ValidationError(
                "name", f"unknown model {str(name_or_path)!r}; built-in models: {', '.join(BUILTIN_MODELS)}, "
                "or the path of a .toml parameter file or a .urdf"
            )
    text = read_text(path)
    if path.suffix == ".urdf" or _references_urdf(text):
        return urdf.load(path, tip)
    if tip is not None:
        raise ValidationError("tip", f"only for a URDF arm; {path.name} is a DH parameter file")
    return parse_params(text, path.name if isinstance(name_or_path, str) and name_or_path in BUILTIN_MODELS
                        else str(path))


@functools.lru_cache(maxsize=64)
def _references_urdf(text: str) -> bool:
    try:
        return "urdf" in tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return False  # parse_params names the error


def builtin_source_text(name: str) -> str:
    """The ``source_text`` a shipped arm's parameters carry (its files as shipped), read without parsing them."""
    text = (_data_folder() / f"{name}.toml").read_text("utf-8")
    if not _references_urdf(text):
        return text
    urdf_name = tomllib.loads(text)["urdf"]
    return urdf_source_text(text, Path(urdf_name).name, (_data_folder() / urdf_name).read_text("utf-8"))
