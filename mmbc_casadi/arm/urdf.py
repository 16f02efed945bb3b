"""Serial arms from URDF: the chain from the root link to a tip link, read with urdf-parser-py.

A URDF gives the joints' origins, axes, limits and efforts, the links' inertials and, where
present, ``<dynamics damping friction>``.  What it lacks (encoder resolution, rotor inertia,
friction of the real arm) comes from a small TOML *sidecar* beside it (``data/ur5.toml``)::

    name = "ur5"
    urdf = "ur5_robot.urdf"            # relative to the sidecar
    tip = "tool0"                      # the chain runs from the root link to this link
    gravity_m_s2 = 9.81                # along -z of the root link's frame
    [payload]
    offset_m = [0.0, 0.0, 0.0]         # point mass at the tip frame's origin, offset in the tip frame
    max_kg = 5.0
    rated_kg = 5.0                     # the rated payload (default: max_kg): the default bank spans it
    [joints.shoulder_pan_joint]        # by URDF joint name; every key optional
    rotor_inertia_kg_m2 = 0.0          # link side, J_m G^2
    viscous_nm_s_rad = 0.0             # link side; default: <dynamics damping>, else 0
    coulomb_nm = 0.0                   # link side, symmetric; default: <dynamics friction>, else 0
    encoder_counts_per_deg = 2912.7    # default DEFAULT_ENCODER_COUNTS_PER_DEG, with a warning
    torque_limit_nm = 150.0            # default: <limit effort>
    limits_deg = [-360.0, 360.0]       # default: <limit lower upper>; lower = upper = 0 reads as no limit

What the URDF gives is checked under its own names (``arm.urdf: joint 'j2' <limit effort>: must be > 0 ...``), what
the sidecar gives under the sidecar's (``joints.j2.torque_limit_nm``).  Every number of a joint's ``<origin>``,
``<axis>``, ``<limit>`` and ``<dynamics>`` and of a link's ``<inertial>`` must be finite; link and joint names must
be unique; a ``<mimic>`` joint cannot be in the chain; an inertia must be positive semi-definite (a massless frame,
or a point mass, has zero inertia); a chain has at most :data:`~mmbc_casadi.arm.params.MAX_JOINTS` moving joints.
A ``<limit lower="0" upper="0">`` (what URDF exporters write for "none", and the URDF default when ``lower`` and
``upper`` are absent) reads as no limit, :data:`CONTINUOUS_LIMITS_RAD`, as for a ``continuous`` joint.

Conventions: the joint angles are the URDF's own; fixed joints are merged into the moving body
before them (their links' inertials added, whether inside the chain, off it or between the last
moving joint and the tip; their transforms folded into the next joint's origin); links below the
tip, and fixed links before the first moving joint, are left out.  What is left out below the tip
is named in one warning with its mass, unless it has none or the sidecar's ``below_tip_kg`` says
that mass (the sidecar's author left it out knowingly: the Panda's hand, beyond its flange)::

    below_tip_kg = 0.76                # the links below the tip weigh this much and are left out

The payload is a point mass at the tip frame's origin (plus the sidecar's offset), carried by
the last moving body; the centroid estimator's offset moves it along the tip frame's z axis.
"""

from __future__ import annotations

import math
import os
import re
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mmbc_casadi.arm.core import (
    ArmParams,
    Joint,
    OriginPlacement,
    arm_name,
    check_joint_count,
    rated_payload,
    read_text,
    urdf_source_text,
)
from mmbc_casadi.errors import ValidationError, did_you_mean, reject_unknown
from mmbc_casadi.validate import number, numbers

DEFAULT_ENCODER_COUNTS_PER_DEG = 2**20 / 360
"""Joint-side encoder resolution assumed where a sidecar gives none: a 20-bit absolute encoder per turn."""

CONTINUOUS_LIMITS_RAD = (-2 * math.pi, 2 * math.pi)
"""Joint limits given to a ``continuous`` joint (the URDF gives none)."""

SNAP = 1e-9
"""Rotation entries within this of 0 or +-1 are snapped to it: URDFs write pi/2 as 1.57079632679,
whose cosine (5e-12) would otherwise fill the symbolic expressions with vanishing terms."""

PSD_TOLERANCE = 1e-9
"""An inertia's smallest eigenvalue may be this much of its largest below zero (the rounding of the URDF's digits)."""

_SIDECAR_KEYS = {"name", "description", "urdf", "tip", "gravity_m_s2", "coulomb_smoothing_rad_s", "below_tip_kg",
                 "payload", "joints"}
_SIDECAR_JOINT_KEYS = {"rotor_inertia_kg_m2", "viscous_nm_s_rad", "coulomb_nm", "encoder_counts_per_deg",
                       "torque_limit_nm", "limits_deg"}
_PAYLOAD_KEYS = {"offset_m", "max_kg", "rated_kg"}
_MOVING = ("revolute", "continuous")


@dataclass(frozen=True)
class Sidecar:
    """The checked contents of a sidecar TOML (see the module docstring)."""

    text: str
    origin: str
    raw: dict[str, Any]

    def joint(self, name: str) -> dict[str, Any]:
        return self.raw.get("joints", {}).get(name, {})


def parse_sidecar(text: str, origin: str) -> Sidecar:
    """Check a sidecar's keys and types (joint names are checked against the URDF later)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValidationError(origin, f"not valid TOML: {exc}") from None
    reject_unknown("", raw, _SIDECAR_KEYS)
    if "name" in raw:
        arm_name("name", raw["name"])
    for key in ("urdf", "tip", "description"):
        if key in raw and not isinstance(raw[key], str):
            raise ValidationError(key, f"expected a string, got {raw[key]!r}")
    payload = raw.get("payload", {})
    if not isinstance(payload, dict):
        raise ValidationError("payload", "expected a table")
    reject_unknown("payload", payload, _PAYLOAD_KEYS)
    joints = raw.get("joints", {})
    if not isinstance(joints, dict):
        raise ValidationError("joints", "expected tables [joints.<URDF joint name>]")
    for name, table in joints.items():
        if not isinstance(table, dict):
            raise ValidationError(f"joints.{name}", "expected a table")
        reject_unknown(f"joints.{name}", table, _SIDECAR_JOINT_KEYS)
    return Sidecar(text, origin, raw)


def _snap(m: np.ndarray) -> np.ndarray:
    out = m.copy()
    for target in (0.0, 1.0, -1.0):
        out[np.abs(out - target) < SNAP] = target
    return out


def _rotation_of(t: np.ndarray) -> np.ndarray:
    return _snap(t[:3, :3])


def _inertia_tuple(inertia: np.ndarray) -> tuple[float, ...]:
    return tuple(float(inertia[i, j]) for i, j in ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (0, 2)))


@dataclass(frozen=True)
class _Joint:
    """What the chain needs of a URDF joint (origin a 4x4 transform, rotation snapped)."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: tuple[float, float, float] | None
    limit: Any  # lower, upper, effort (None where absent)
    dynamics: Any  # damping, friction (None where absent)
    mimic: str | None = None  # the joint a <mimic> joint follows


@dataclass(frozen=True)
class _Inertial:
    mass: float | None
    origin: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class _Robot:
    name: str
    links: list[str]
    inertials: dict[str, _Inertial | None]
    joints: list[_Joint]


def _pose(element: Any) -> np.ndarray:
    """A URDF ``<origin xyz rpy>`` as a 4x4 transform: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    t = np.eye(4)
    if element is None:
        return t
    roll, pitch, yaw = element.rpy if element.rpy is not None else (0.0, 0.0, 0.0)
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    t[:3, :3] = _snap(np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                                [-sp, cp * sr, cp * cr]]))
    t[:3, 3] = element.xyz if element.xyz is not None else (0.0, 0.0, 0.0)
    return t


def _read(urdf_text: str, origin: str) -> _Robot:
    """Parse the URDF text with urdf-parser-py (it never opens a mesh path); one-line errors.

    The parser reports what it does not know (the Panda's extra ``<dynamics>`` attributes) through
    ``xml_reflection.core.on_error``; those notes are collected, not printed: they are harmless.
    """
    from urdf_parser_py import urdf as parser  # imported here: loading the PUMA needs no URDF library
    from urdf_parser_py.xml_reflection import core

    notes: list[str] = []
    quiet, core.on_error = core.on_error, notes.append
    try:
        robot = parser.URDF.from_xml_string(urdf_text.encode())
    except Exception as exc:  # the parser's and the XML library's errors: one line naming the file
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValidationError(origin, f"not a valid URDF: {message}") from None
    finally:
        core.on_error = quiet
    _check_numbers(robot, origin)
    inertials: dict[str, _Inertial | None] = {}
    for link in robot.links:
        i = link.inertial
        inertials[link.name] = None if i is None else _Inertial(
            None if i.mass is None else float(i.mass), _pose(i.origin),
            np.zeros((3, 3)) if i.inertia is None else np.array(i.inertia.to_matrix(), dtype=float))
    joints = [_Joint(j.name, j.type, j.parent, j.child, _pose(j.origin),
                     None if j.axis is None else tuple(float(v) for v in j.axis), j.limit, j.dynamics,
                     None if j.mimic is None else str(j.mimic.joint))
              for j in robot.joints]
    return _Robot(robot.name or "", [link.name for link in robot.links], inertials, joints)


def _unique(origin: str, kind: str, names: list[str]) -> None:
    """Refuse a name given to two links (or two joints): the second would silently replace the first."""
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise ValidationError(f"{origin}: {kind} {name!r}", f"is defined twice; {kind} names must be unique")
        seen.add(name)


def _finite(field: str, values: Any) -> None:
    """Refuse a URDF attribute holding NaN or inf (``values``: a number, a list of them, or None where absent)."""
    if values is None:
        return
    listed = list(values) if isinstance(values, (list, tuple)) else [values]
    if not all(math.isfinite(float(v)) for v in listed):
        raise ValidationError(field, f"must be finite, got {listed if len(listed) > 1 else listed[0]}")


def _check_numbers(robot: Any, origin: str) -> None:
    """Every name unique, every number the model reads finite: each joint's ``<origin>``, ``<axis>``, ``<limit>``
    and ``<dynamics>``, each link's ``<inertial>`` (``robot``: urdf-parser-py's robot)."""
    _unique(origin, "link", [link.name for link in robot.links])
    _unique(origin, "joint", [joint.name for joint in robot.joints])
    for joint in robot.joints:
        where = f"{origin}: joint {joint.name!r}"
        if joint.origin is not None:
            _finite(f"{where} <origin xyz>", joint.origin.xyz)
            _finite(f"{where} <origin rpy>", joint.origin.rpy)
        _finite(f"{where} <axis xyz>", joint.axis)
        for element, attrs in (("limit", ("lower", "upper", "effort", "velocity")),
                               ("dynamics", ("damping", "friction"))):
            for attr in attrs:
                _finite(f"{where} <{element} {attr}>", getattr(getattr(joint, element), attr, None))
    for link in robot.links:
        inertial, where = link.inertial, f"{origin}: link {link.name!r} <inertial>"
        if inertial is None:
            continue
        if inertial.origin is not None:
            _finite(f"{where}<origin xyz>", inertial.origin.xyz)
            _finite(f"{where}<origin rpy>", inertial.origin.rpy)
        _finite(f"{where}<mass value>", inertial.mass)
        for attr in ("ixx", "iyy", "izz", "ixy", "iyz", "ixz"):
            _finite(f"{where}<inertia {attr}>", getattr(inertial.inertia, attr, None))


def _chain(robot: _Robot, origin: str, tip: str) -> tuple[str, list[Any]]:
    """(root link, joints from the root to ``tip``): a tree is required."""
    links = robot.links
    if tip not in links:
        raise ValidationError("tip", f"no link {tip!r} in {origin}{did_you_mean(tip, links)}")
    parent_of: dict[str, Any] = {}
    for joint in robot.joints:
        if joint.child in parent_of:
            first = parent_of[joint.child].name
            raise ValidationError(origin, f"link {joint.child!r} is the child of two joints ({first!r} and "
                                          f"{joint.name!r}): a URDF with a loop is not a serial arm")
        for end in (joint.parent, joint.child):
            if end not in links:
                raise ValidationError(f"{origin}: joint {joint.name!r}", f"names a missing link {end!r}")
        parent_of[joint.child] = joint
    path, link, seen = [], tip, {tip}
    while link in parent_of:
        joint = parent_of[link]
        link = joint.parent
        if link in seen:
            raise ValidationError(origin, f"the joints above link {tip!r} form a loop through link {link!r}")
        seen.add(link)
        path.insert(0, joint)
    for joint in path:
        if joint.type not in (*_MOVING, "fixed"):
            raise ValidationError(f"{origin}: joint {joint.name!r}",
                                  f"is {joint.type}; only revolute, continuous and fixed joints are supported "
                                  "in the chain")
        if joint.mimic is not None and joint.type in _MOVING:
            raise ValidationError(f"{origin}: joint {joint.name!r} <mimic joint={joint.mimic!r}>",
                                  "a mimic joint is not supported in the chain (it would move as an independent "
                                  "joint); end the chain above it (tip) or remove its <mimic>")
    if not any(j.type in _MOVING for j in path):
        raise ValidationError("tip", f"link {tip!r} is not downstream of a moving joint of {origin}: there is no arm "
                                     f"between it and the root {link!r}")
    return link, path


def _children(robot: _Robot) -> dict[str, list[_Joint]]:
    """Each link's child joints, in the URDF's order."""
    children: dict[str, list[_Joint]] = {}
    for joint in robot.joints:
        children.setdefault(joint.parent, []).append(joint)
    return children


def _body_links(robot: _Robot, origin: str, start: str, next_bodies: set[str],
                tip: str) -> list[tuple[str, np.ndarray]]:
    """The links rigidly attached to ``start`` (itself included), with their transforms from it.

    Fixed joints are followed, on the chain and off it, except below the tip; the moving joint into the chain's
    next body (its child in ``next_bodies``) ends the body; any other moving joint is refused: its subtree would
    move the arm's bodies.
    """
    children = _children(robot)
    found, todo = [], [(start, np.eye(4))]
    while todo:
        link, t = todo.pop()
        found.append((link, t))
        if link == tip:
            continue  # links below the tip are left out
        for joint in children.get(link, []):
            if joint.child in next_bodies:
                continue
            if joint.type != "fixed":
                raise ValidationError(f"{origin}: joint {joint.name!r}",
                                      f"({joint.type}) branches off the chain at link {link!r}; only a serial chain "
                                      f"to the tip {tip!r} is supported")
            todo.append((joint.child, t @ _transform(joint)))
    return found


def _below_tip(robot: _Robot, tip: str) -> list[tuple[str, float]]:
    """The links below ``tip`` that have mass, in the URDF's order, with their masses (kg)."""
    children, below, todo = _children(robot), set(), [tip]
    while todo:
        for joint in children.get(todo.pop(), []):
            below.add(joint.child)
            todo.append(joint.child)
    masses = [(name, robot.inertials[name]) for name in robot.links if name in below]
    return [(name, float(i.mass)) for name, i in masses if i is not None and i.mass]


def _warn_below_tip(robot: _Robot, origin: str, tip: str, acknowledged_kg: float | None) -> None:
    """One warning naming what :func:`_below_tip` leaves out and its total mass, unless it is massless or the
    sidecar's ``below_tip_kg`` (``acknowledged_kg``) says that mass."""
    below = _below_tip(robot, tip)
    total = sum(m for _, m in below)
    if total == 0.0 or (acknowledged_kg is not None and math.isclose(total, acknowledged_kg, rel_tol=1e-9)):
        return
    names = ", ".join(name for name, _ in below)
    said = "" if acknowledged_kg is None else f" (its sidecar's below_tip_kg says {acknowledged_kg:g} kg)"
    warnings.warn(f"{origin}: {names} ({total:.3g} kg) {'is' if len(below) == 1 else 'are'} below the tip "
                  f"{tip!r} and left out{said}", stacklevel=4)


def _transform(joint: _Joint) -> np.ndarray:
    return joint.origin


def _inertial(robot: _Robot, origin: str, links: list[tuple[str, np.ndarray]]) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, centre of mass and inertia about it (in the body's frame) of rigidly joined links."""
    parts = []
    for name, t in links:
        inertial = robot.inertials[name]
        if inertial is None or inertial.mass is None or inertial.mass == 0.0:
            continue
        field = f"{origin}: link {name!r}"
        mass = number(f"{field} <inertial><mass value>", float(inertial.mass), 0.0)
        inertia = np.array(inertial.inertia, dtype=float)
        if not np.all(np.isfinite(inertia)) or not np.allclose(inertia, inertia.T):
            raise ValidationError(field, "inertia must be a finite symmetric matrix")
        eig = np.linalg.eigvalsh(inertia)
        if eig[0] < -PSD_TOLERANCE * eig[2]:  # zero inertia (a massless frame, a point mass) is a rigid body's
            raise ValidationError(field, f"inertia is not positive semi-definite (eigenvalues "
                                         f"{np.round(eig, 9).tolist()} kg m^2)")
        if eig[2] > eig[0] + eig[1] + 1e-12 * eig[2]:
            raise ValidationError(field, f"inertia violates the triangle inequality (eigenvalues "
                                         f"{np.round(eig, 9).tolist()} kg m^2): no rigid body has it")
        pose = t @ inertial.origin
        rot = _rotation_of(pose)
        parts.append((mass, pose[:3, 3], rot @ inertia @ rot.T))
    total = sum(m for m, _, _ in parts)
    if total == 0.0:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    if len(parts) == 1:
        return parts[0]  # the URDF's numbers, untouched by the sums below
    com = sum(m * c for m, c, _ in parts) / total
    inertia = np.zeros((3, 3))
    for m, c, i in parts:
        d = c - com
        inertia += i + m * (d @ d * np.eye(3) - np.outer(d, d))
    return total, com, inertia


def _name(robot: _Robot, origin: str, sidecar: Sidecar | None) -> str:
    """The sidecar's ``name`` (checked), else an identifier made of the URDF's ``<robot name>``."""
    if sidecar is not None and "name" in sidecar.raw:
        return sidecar.raw["name"]
    name = re.sub(r"\W", "_", robot.name or "urdf_arm")
    return arm_name(f"{origin}: <robot name>", name if name.isidentifier() else f"arm_{name}",
                    hint="give a shorter one as name = ... in a sidecar")


def build_params(urdf_text: str, urdf_origin: str, tip: str | None, sidecar: Sidecar | None) -> ArmParams:
    """The :class:`ArmParams` of the chain from the URDF's root to ``tip``.

    Parameters
    ----------
    urdf_text : str
        The URDF's XML.
    urdf_origin : str
        Its file name, for messages.
    tip : str, optional
        The chain's last link; default the sidecar's ``tip``.
    sidecar : Sidecar, optional
        What the URDF lacks (see the module docstring); without one every default applies, and
        the encoder resolution's with a warning.

    Raises
    ------
    ValidationError
        A malformed URDF, a loop, a missing or unreachable tip, a prismatic or floating joint in the
        chain, a moving joint branching off it, a ``<mimic>`` joint in it, more than
        :data:`~mmbc_casadi.arm.params.MAX_JOINTS` moving joints, two links or joints of one name, NaN or inf
        in an origin, axis, limit, dynamics or inertial, a negative effort or friction, an inertia that is not
        positive semi-definite, a moving body with no mass, a name too long, a sidecar key or joint name that
        is unknown: one line naming the element (as the URDF writes it, or as the sidecar does).

    Warns
    -----
    UserWarning
        One naming the links below the tip that are left out, with their mass (none if they are massless or the
        sidecar's ``below_tip_kg`` says their mass); one per joint whose encoder resolution is assumed.
    """
    tip = tip if tip is not None else (sidecar.raw.get("tip") if sidecar is not None else None)
    if tip is None:
        raise ValidationError("tip", f"missing: name the chain's last link of {urdf_origin} (tip=...)")
    robot = _read(urdf_text, urdf_origin)
    _, path = _chain(robot, urdf_origin, tip)
    moving = [j for j in path if j.type in _MOVING]
    check_joint_count("tip", len(moving), f"moving joints between the root of {urdf_origin} and {tip!r}")
    if sidecar is not None:
        names = [j.name for j in moving]
        for name in sidecar.raw.get("joints", {}):
            if name not in names:
                raise ValidationError(f"joints.{name}", f"no moving joint {name!r} between the root and {tip!r}"
                                                        f"{did_you_mean(name, names)}; joints: {', '.join(names)}")
    next_bodies = {j.child for j in moving}
    joints, before = [], np.eye(4)  # before: fixed transforms since the last moving joint
    for joint in path:
        if joint.type == "fixed":
            before = before @ _transform(joint)
            continue
        placement_t = before @ _transform(joint)
        before = np.eye(4)
        axis = np.array(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), dtype=float)
        if np.linalg.norm(axis) == 0.0:
            raise ValidationError(f"{urdf_origin}: joint {joint.name!r}", "has a zero axis")
        axis = _snap(axis / np.linalg.norm(axis))
        body = _body_links(robot, urdf_origin, joint.child, next_bodies, tip)
        mass, com, inertia = _inertial(robot, urdf_origin, body)
        joints.append(_joint(joint, urdf_origin, placement_t, axis, mass, com, inertia,
                             sidecar.joint(joint.name) if sidecar is not None else {}, sidecar is not None))
    tip_t = before  # from the last moving body's frame to the tip frame
    for j, joint in zip(joints, moving):
        if j.mass_kg == 0.0 and j.reflected_inertia == 0.0 and j is not joints[-1]:
            raise ValidationError(f"{urdf_origin}: link {joint.child!r}",
                                  f"moved by joint {joint.name!r} has zero mass and inertia and no rotor inertia")
    raw = sidecar.raw if sidecar is not None else {}
    acknowledged = number("below_tip_kg", raw["below_tip_kg"], 0.0) if "below_tip_kg" in raw else None
    _warn_below_tip(robot, urdf_origin, tip, acknowledged)
    payload = raw.get("payload", {})
    offset = np.array(numbers("payload.offset_m", payload.get("offset_m", [0.0, 0.0, 0.0]), 3))
    rot_tip = _rotation_of(tip_t)
    return ArmParams(
        name=_name(robot, urdf_origin, sidecar),
        description=str(raw.get("description", f"{urdf_origin}, root to {tip}")),
        gravity_m_s2=number("gravity_m_s2", raw.get("gravity_m_s2", 9.81), 0.0),
        coulomb_smoothing_rad_s=number("coulomb_smoothing_rad_s", raw.get("coulomb_smoothing_rad_s", 0.05), 0.0),
        joints=tuple(joints),
        payload_link=len(joints),
        payload_offset_m=tuple(float(v) for v in tip_t[:3, 3] + rot_tip @ offset),  # type: ignore[arg-type]
        payload_max_kg=(most := number("payload.max_kg", payload.get("max_kg", 10.0), 0.0, open_low=True)),
        source_text=urdf_source_text(sidecar.text if sidecar is not None else "", urdf_origin, urdf_text),
        payload_axis=tuple(float(v) for v in rot_tip[:, 2]),  # type: ignore[arg-type]
        tip=tip,
        payload_rated_kg=rated_payload(payload, most),
    )


def _sidecar_or_urdf(extra: dict[str, Any], key: str, table: str, urdf_value: float | None, element: str,
                     **bounds: Any) -> float:
    """The sidecar's ``key`` if given, checked under its name (``joints.<joint>.<key>``); else the URDF's value,
    checked under the element's name (``arm.urdf: joint 'j2' <dynamics damping>``); else 0.

    ``bounds`` are :func:`mmbc_casadi.validate.number`'s.
    """
    if key in extra:
        return number(f"{table}.{key}", extra[key], **bounds)
    return 0.0 if urdf_value is None else number(element, float(urdf_value), **bounds)


def _limits(joint: Any, origin: str, extra: dict[str, Any]) -> tuple[float, float]:
    """(lower, upper) in rad: the sidecar's ``limits_deg``, else the URDF's ``<limit lower upper>``, else (and for
    ``continuous`` or lower = upper = 0) :data:`CONTINUOUS_LIMITS_RAD`."""
    limit = joint.limit
    if "limits_deg" in extra:
        field = f"joints.{joint.name}.limits_deg"
        lo_deg, hi_deg = numbers(field, extra["limits_deg"], 2)
        if not lo_deg < hi_deg:
            raise ValidationError(field, f"lower limit must be below upper, got {[lo_deg, hi_deg]} deg")
        return math.radians(lo_deg), math.radians(hi_deg)
    if (joint.type == "continuous" or limit is None or limit.lower is None or limit.upper is None
            or limit.lower == limit.upper == 0.0):
        return CONTINUOUS_LIMITS_RAD
    lo, hi = float(limit.lower), float(limit.upper)
    if not lo < hi:
        raise ValidationError(f"{origin}: joint {joint.name!r} <limit lower upper>",
                              f"lower must be below upper, got {[lo, hi]} rad (lower = upper = 0 reads as no limit)")
    return lo, hi


def _effort(joint: Any, origin: str, extra: dict[str, Any]) -> float:
    """The torque limit (N m): the sidecar's ``torque_limit_nm``, else the URDF's ``<limit effort>``."""
    table = f"joints.{joint.name}"
    if "torque_limit_nm" in extra:
        return number(f"{table}.torque_limit_nm", extra["torque_limit_nm"], 0.0, open_low=True)
    instead = f"give torque_limit_nm under [{table}] in the sidecar"
    if joint.limit is None or joint.limit.effort is None:
        raise ValidationError(f"{origin}: joint {joint.name!r}", f"has no effort limit (<limit effort>); {instead}")
    effort = float(joint.limit.effort)
    if not effort > 0.0:
        raise ValidationError(f"{origin}: joint {joint.name!r} <limit effort>", f"must be > 0 N m, got {effort:g}; "
                                                                              f"or {instead}")
    return effort


def _joint(joint: Any, origin: str, t: np.ndarray, axis: np.ndarray, mass: float, com: np.ndarray,
           inertia: np.ndarray, extra: dict[str, Any], has_sidecar: bool) -> Joint:
    """One moving joint: the URDF's placement, limits and dynamics, with the sidecar's values over them."""
    field, where, dynamics = f"joints.{joint.name}", f"{origin}: joint {joint.name!r}", joint.dynamics
    lo, hi = _limits(joint, origin, extra)
    effort = _effort(joint, origin, extra)
    damping = None if dynamics is None else dynamics.damping
    friction = None if dynamics is None else dynamics.friction
    coulomb = _sidecar_or_urdf(extra, "coulomb_nm", field, friction, f"{where} <dynamics friction>", low=0.0)
    viscous = _sidecar_or_urdf(extra, "viscous_nm_s_rad", field, damping, f"{where} <dynamics damping>", low=0.0)
    if "encoder_counts_per_deg" not in extra:
        warnings.warn(f"{origin}: no encoder_counts_per_deg for joint {joint.name!r} "
                      f"{'in its sidecar' if has_sidecar else '(no sidecar TOML beside it)'}: assuming "
                      f"{DEFAULT_ENCODER_COUNTS_PER_DEG:g} counts/deg, a 20-bit encoder", stacklevel=4)
    rot = t[:3, :3]
    return Joint(
        name=joint.name,
        placement=OriginPlacement(rotation=tuple(tuple(float(v) for v in row) for row in rot),  # type: ignore[arg-type]
                                  translation=tuple(float(v) for v in t[:3, 3]),  # type: ignore[arg-type]
                                  axis=tuple(float(v) for v in axis)),  # type: ignore[arg-type]
        mass_kg=mass, com_m=tuple(float(v) for v in com), inertia_kg_m2=_inertia_tuple(inertia),  # type: ignore[arg-type]
        reflected_inertia=number(f"{field}.rotor_inertia_kg_m2", extra.get("rotor_inertia_kg_m2", 0.0), 0.0),
        viscous_link=viscous,
        coulomb_link=(coulomb, -coulomb),
        torque_limit_nm=effort,
        encoder_counts_per_deg=number(f"{field}.encoder_counts_per_deg",
                                      extra.get("encoder_counts_per_deg", DEFAULT_ENCODER_COUNTS_PER_DEG), 0.0,
                                      open_low=True),
        limits_rad=(lo, hi),
        paper_sign=1,
        paper_offset_rad=0.0,
        velocity_limit_rad_s=_velocity(joint, origin),
    )


def _velocity(joint: Any, origin: str) -> float:
    """The speed limit (rad/s): the URDF's ``<limit velocity>``; absent or 0 (as ``effort`` = 0): none, inf."""
    velocity = getattr(joint.limit, "velocity", None)
    if not velocity:
        return math.inf
    return number(f"{origin}: joint {joint.name!r} <limit velocity>", velocity, 0.0, open_low=True, unit="rad/s")


def load(path: Path, tip: str | None = None) -> ArmParams:
    """An arm from a ``.urdf`` file (its sidecar ``<stem>.toml`` beside it, if any) or a sidecar ``.toml``."""
    if path.suffix == ".toml":
        sidecar = parse_sidecar(read_text(path), str(path))
        if "urdf" not in sidecar.raw:
            raise ValidationError(f"{path}: urdf", "missing: the URDF file this sidecar describes")
        urdf_path = path.parent / sidecar.raw["urdf"]
    else:
        beside = path.with_suffix(".toml")
        sidecar = parse_sidecar(read_text(beside), str(beside)) if os.path.lexists(beside) else None
        urdf_path = path
    if not os.path.lexists(urdf_path):
        raise ValidationError("urdf", f"no file {urdf_path}")
    return build_params(read_text(urdf_path), urdf_path.name, tip, sidecar)
