"""An arm's data (:class:`ArmParams`, its joints and their placements) and the checks both of its readers share.

The readers are :mod:`mmbc_casadi.arm.params` (DH parameter files, and the entry point
:func:`~mmbc_casadi.arm.params.load_params`) and :mod:`mmbc_casadi.arm.urdf` (a URDF and its sidecar); both
import this module, which imports neither, so the two readers form no import cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mmbc_casadi.errors import ValidationError
from mmbc_casadi.files import read_input
from mmbc_casadi.validate import number

MAX_NAME_CHARS = 64
"""The longest arm name (characters): it names the generated files (``mmbc_<name>.c``), the cache's model folder
and every C symbol, and a file name has at most 255 bytes."""

MAX_JOINTS = 12
"""The most moving joints an arm may have.  Generating an arm's kernels grows about as n^2.5: ``generate.render`` of
a chain of n revolute joints took 7 s (n = 3), 13 s (6), 30 s (9) and 33 s (12, 13.7 MB of C) on this 2-core host,
and 84 s (24 MB of C) at n = 16, before the C compiler's own time; every arm shipped has at most 7."""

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


def rated_payload(payload: dict[str, Any], max_kg: float) -> float | None:
    """``payload.rated_kg`` of an arm file's ``[payload]`` table, in (0, max_kg] kg; None where it is absent."""
    if "rated_kg" not in payload:
        return None
    return number("payload.rated_kg", payload["rated_kg"], 0.0, max_kg, open_low=True, unit="kg")


def urdf_source_text(sidecar_text: str, urdf_name: str, urdf_text: str) -> str:
    """The ``source_text`` of a URDF arm: its sidecar's text, then its URDF's."""
    return f"{sidecar_text}\n# --- {urdf_name} ---\n{urdf_text}"
