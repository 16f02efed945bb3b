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
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from mmbc_casadi.errors import ValidationError, reject_unknown
from mmbc_casadi.files import read_input
from mmbc_casadi.validate import integer, number, numbers

_JOINT_KEYS = {
    "d_m": "float", "a_m": "float", "alpha_deg": "float", "mass_kg": "nonneg",
    "com_m": "vec3", "inertia_kg_m2": "vec6", "motor_inertia_kg_m2": "nonneg",
    "gear_ratio": "nonzero", "motor_viscous_nm_s_rad": "nonneg", "motor_coulomb_nm": "vec2",
    "torque_limit_nm": "positive", "encoder_counts_per_deg": "positive",
    "limits_deg": "vec2", "paper_sign": "sign", "paper_offset_deg": "float",
}
MAX_NAME_CHARS = 64
"""The longest arm name (characters): it names the generated files (``mmbc_<name>.c``), the cache's model folder
and every C symbol, and a file name has at most 255 bytes."""

MAX_JOINTS = 12
"""The most moving joints an arm may have.  Generating an arm's kernels grows about as n^2.5: ``generate.render`` of
a chain of n revolute joints took 7 s (n = 3), 13 s (6), 30 s (9) and 33 s (12, 13.7 MB of C) on this 2-core host,
and 84 s (24 MB of C) at n = 16, before the C compiler's own time; every arm shipped has at most 7."""

_TOP_KEYS = {"name", "description", "gravity_m_s2", "coulomb_smoothing_rad_s", "payload", "joints"}
_PAYLOAD_KEYS = {"link", "offset_m", "max_kg", "rated_kg"}


@dataclass(frozen=True)
class DHPlacement:
    """Standard Denavit-Hartenberg placement: frame i = frame i-1 Rz(theta) Tz(d) Tx(a) Rx(alpha).

    The joint turns about z of frame i-1 (``theta`` is the DH angle); lengths in m, angle in rad.
    """

    d_m: float
    a_m: float
    alpha_rad: float


@dataclass(frozen=True)
class OriginPlacement:
    """A URDF joint's placement: frame i = frame i-1 T(origin) Rot(axis, q).

    ``rotation`` (3x3, row by row) and ``translation`` (m) are the joint origin in frame i-1, fixed
    joints before it merged in; ``axis`` is the unit rotation axis in the joint's own frame.
    """

    rotation: tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
    translation: tuple[float, float, float]
    axis: tuple[float, float, float]


@dataclass(frozen=True)
class Joint:
    """One revolute joint and the rigid body it drives (SI units, link side).

    The body's centre of mass and inertia are in the joint's child frame i (the DH frame i of a
    DH arm, the URDF child link's frame of a URDF arm, fixed children merged in).
    """

    name: str
    placement: DHPlacement | OriginPlacement
    mass_kg: float
    com_m: tuple[float, float, float]
    inertia_kg_m2: tuple[float, ...]  # about the COM, in frame i: xx, yy, zz, xy, yz, xz
    reflected_inertia: float  # rotor inertia seen at the link, Jm G^2 (kg m^2)
    viscous_link: float  # viscous friction at the link (N m s/rad), in the joint's own direction
    coulomb_link: tuple[float, float]  # Coulomb friction at the link (N m) for qdot > 0 and qdot < 0
    torque_limit_nm: float
    encoder_counts_per_deg: float
    limits_rad: tuple[float, float]  # paper angles
    paper_sign: int
    paper_offset_rad: float
    velocity_limit_rad_s: float = math.inf  # the joint's speed limit (a URDF's <limit velocity>); inf: none given

    @property
    def quantum_rad(self) -> float:
        """Joint position resolution of the encoder (rad)."""
        return math.radians(1.0 / self.encoder_counts_per_deg)


@dataclass(frozen=True)
class ArmParams:
    """Everything the symbolic builder needs to know about an arm."""

    name: str
    description: str
    gravity_m_s2: float
    coulomb_smoothing_rad_s: float  # Coulomb friction ~ tanh(qdot / this); 0 = a discontinuous sign
    joints: tuple[Joint, ...]
    payload_link: int  # 1-based index of the link carrying the payload
    payload_offset_m: tuple[float, float, float]  # the payload's position in that link's frame i (m)
    payload_max_kg: float
    source_text: str  # the parameter file's text (and its URDF's): part of the kernels' content hash
    payload_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)  # the centroid offset's direction, in frame i
    tip: str | None = None  # a URDF arm's last link (the chain runs from the root to it); None for a DH arm
    payload_rated_kg: float | None = None  # the arm's rated payload (kg), at most payload_max_kg; None = max

    @property
    def rated_payload_kg(self) -> float:
        """The arm's rated payload (kg): ``payload.rated_kg`` of its file, else ``payload.max_kg``.

        The default bank spans it (0, half, all) and the generalization study draws payloads up to it.
        """
        return self.payload_max_kg if self.payload_rated_kg is None else self.payload_rated_kg

    @property
    def dof(self) -> int:
        return len(self.joints)

    def array(self, attr: str) -> np.ndarray:
        """One joint attribute as an array over the joints, e.g. ``array('torque_limit_nm')``."""
        return np.array([getattr(j, attr) for j in self.joints], dtype=float)

    @property
    def paper_sign(self) -> np.ndarray:
        return self.array("paper_sign")

    @property
    def paper_offset(self) -> np.ndarray:
        return self.array("paper_offset_rad")

    @property
    def joint_limits(self) -> np.ndarray:
        """(dof, 2) lower and upper limits in the paper's angles (rad)."""
        return np.array([j.limits_rad for j in self.joints])

    @property
    def quantum(self) -> np.ndarray:
        return self.array("quantum_rad")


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


def arm_name(field: str, value: object, hint: str = "") -> str:
    """An arm's name: an identifier (letters, digits, ``_``) of at most :data:`MAX_NAME_CHARS` characters.

    Parameters
    ----------
    field : str
        The name the message starts with.
    value : object
        The name.
    hint : str
        What to do instead, appended to the message of a name too long.

    Raises
    ------
    ValidationError
        Naming ``field``: not a string, not an identifier, or too long.
    """
    if not isinstance(value, str) or not value.isidentifier():
        raise ValidationError(field, "must be an identifier (letters, digits, _)")
    if len(value) > MAX_NAME_CHARS:
        raise ValidationError(field, f"{len(value)} characters is longer than the {MAX_NAME_CHARS} allowed (the name "
                                     f"names the generated files){'; ' + hint if hint else ''}")
    return value


def check_joint_count(field: str, count: int, what: str) -> None:
    """Refuse an arm of more than :data:`MAX_JOINTS` moving joints before any work.

    Parameters
    ----------
    field : str
        The name the message starts with.
    count : int
        The arm's moving joints.
    what : str
        What was counted, for the message (``"moving joints between the root and 'tool'"``).

    Raises
    ------
    ValidationError
        ``count`` is above :data:`MAX_JOINTS`.
    """
    if count > MAX_JOINTS:
        raise ValidationError(field, f"{count} {what}: at most {MAX_JOINTS} are supported (generating the kernels "
                                     "grows about as n^2.5 with the joint count n)")


def read_text(path: Path) -> str:
    """The UTF-8 text of an arm file, read as :func:`mmbc_casadi.files.read_input` reads (a regular file of at most
    1 MiB).

    Raises
    ------
    ValidationError
        Naming the path: it cannot be read, is not a regular file, is too large or is not UTF-8.
    """
    try:
        return read_input(path).decode("utf-8")
    except UnicodeDecodeError:
        raise ValidationError(str(path), "not UTF-8 text") from None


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


def rated_payload(payload: dict[str, Any], max_kg: float) -> float | None:
    """``payload.rated_kg`` of an arm file's ``[payload]`` table, in (0, max_kg] kg; None where it is absent."""
    if "rated_kg" not in payload:
        return None
    return number("payload.rated_kg", payload["rated_kg"], 0.0, max_kg, open_low=True, unit="kg")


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
        from mmbc_casadi.arm import urdf  # the URDF reader: only for URDF arms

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


def urdf_source_text(sidecar_text: str, urdf_name: str, urdf_text: str) -> str:
    """The ``source_text`` of a URDF arm: its sidecar's text, then its URDF's."""
    return f"{sidecar_text}\n# --- {urdf_name} ---\n{urdf_text}"


def builtin_source_text(name: str) -> str:
    """The ``source_text`` a shipped arm's parameters carry (its files as shipped), read without parsing them."""
    text = (_data_folder() / f"{name}.toml").read_text("utf-8")
    if not _references_urdf(text):
        return text
    urdf_name = tomllib.loads(text)["urdf"]
    return urdf_source_text(text, Path(urdf_name).name, (_data_folder() / urdf_name).read_text("utf-8"))
