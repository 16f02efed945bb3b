"""Pinocchio models of the arms: the independent oracle of ``tests/arm/test_pinocchio_oracle.py``.

Nothing here uses the toolkit's loader or its Newton-Euler code.  The shipped arms come from
example-robot-data's URDFs, read by Pinocchio's own URDF parser, with the sidecar TOML's rotor
inertia as Pinocchio's armature; the PUMA-560 is built joint by joint from ``puma560.toml``'s
standard-DH numbers.  The payload is a point mass at the tip frame's origin plus an offset in the
tip frame, appended to the inertia of the joint that carries the tip.

Everything beyond the tip (the Panda's hand and fingers) is left out by default (``beyond_tip="drop"``,
the issue's "joints beyond the tip are left out"): the URDF's subtree below the tip link is removed
before Pinocchio reads it.  ``beyond_tip="lock"`` instead locks the joints off the chain at the neutral
configuration with ``pin.buildReducedModel``, which welds the hand and fingers (0.76 kg) to joint 7.

Pinocchio and example-robot-data are test-only dependencies: import this module after
``pytest.importorskip("pinocchio")``.
"""

from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import metadata, resources
from pathlib import Path

import numpy as np
import pinocchio as pin

# arm -> (URDF path inside example-robot-data's robots/ folder, tip link)
ARMS = {
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "tool0"),
    "panda": ("panda_description/urdf/panda.urdf", "panda_link8"),
}
_ROBOTS = "cmeel.prefix/share/example-robot-data/robots"


def example_robot_data_urdf(arm: str) -> Path:
    """The installed example-robot-data's URDF of ``arm``; raises ``LookupError`` when it is not installed."""
    return example_robot_data_file(ARMS[arm][0])


def example_robot_data_file(relative: str) -> Path:
    """A file of the installed example-robot-data's ``robots/`` folder, e.g. ``z1_description/urdf/z1.urdf``;
    raises ``LookupError`` when example-robot-data is not installed or has no such file."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise LookupError("example-robot-data is not installed") from None
    path = Path(str(dist.locate_file(f"{_ROBOTS}/{relative}")))
    if not path.is_file():
        raise LookupError(f"example-robot-data {dist.version} has no {relative}")
    return path


def vendored_urdf(arm: str) -> Path:
    """The copy of the URDF shipped in ``mmbc_casadi/arm/data``."""
    return Path(str(resources.files("mmbc_casadi.arm.data").joinpath(sidecar(arm)["urdf"])))


def sidecar(arm: str) -> dict:
    """The arm's sidecar TOML (``mmbc_casadi/arm/data/<arm>.toml``), read directly, not through the toolkit."""
    return tomllib.loads(resources.files("mmbc_casadi.arm.data").joinpath(f"{arm}.toml").read_text("utf-8"))


def _parent_joint(frame) -> int:
    return frame.parentJoint if hasattr(frame, "parentJoint") else frame.parent  # Pinocchio 3+ / 2


def chain_urdf(xml_text: str, tip: str) -> str:
    """The URDF without the subtree strictly below ``tip``: links whose path from the root passes through it."""
    root = ET.fromstring(xml_text)
    children: dict[str, list[tuple[ET.Element, str]]] = {}
    for joint in root.findall("joint"):
        children.setdefault(joint.find("parent").get("link"), []).append((joint, joint.find("child").get("link")))
    drop_links, drop_joints, todo = set(), [], [tip]
    while todo:
        for joint, child in children.get(todo.pop(), []):
            drop_joints.append(joint)
            drop_links.add(child)
            todo.append(child)
    for joint in drop_joints:
        root.remove(joint)
    for link in root.findall("link"):
        if link.get("name") in drop_links:
            root.remove(link)
    for elem in list(root):  # <transmission>, <gazebo reference=...> naming what was removed
        if elem.tag == "gazebo" and elem.get("reference") in drop_links:
            root.remove(elem)
    return ET.tostring(root, encoding="unicode")


def with_payload_link(xml_text: str, tip: str, mass: float, offset) -> str:
    """The URDF plus a zero-inertia link of ``mass`` kg fixed at ``offset`` in the tip frame (to check the payload)."""
    root = ET.fromstring(xml_text)
    x, y, z = (repr(float(v)) for v in offset)
    ET.SubElement(root, "link", name="oracle_payload").append(ET.fromstring(
        f'<inertial><origin xyz="{x} {y} {z}" rpy="0 0 0"/><mass value="{float(mass)!r}"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>'))
    joint = ET.SubElement(root, "joint", name="oracle_payload_joint", type="fixed")
    ET.SubElement(joint, "parent", link=tip)
    ET.SubElement(joint, "child", link="oracle_payload")
    ET.SubElement(joint, "origin", xyz="0 0 0", rpy="0 0 0")
    return ET.tostring(root, encoding="unicode")


def add_point_mass(model: pin.Model, frame_name: str, mass: float, offset=(0.0, 0.0, 0.0)) -> None:
    """Append a point mass at ``offset`` in frame ``frame_name`` to the inertia of the joint carrying that frame."""
    frame = model.frames[model.getFrameId(frame_name)]
    lever = frame.placement.act(np.asarray(offset, dtype=float))  # in the parent joint's frame
    parent = _parent_joint(frame)
    model.inertias[parent] = model.inertias[parent] + pin.Inertia(float(mass), lever, np.zeros((3, 3)))


@dataclass
class PinArm:
    """A Pinocchio model with the quantities the toolkit's symbolic model is compared on."""

    model: pin.Model
    tip: str

    def __post_init__(self) -> None:
        self.data = self.model.createData()
        assert self.model.nq == self.model.nv, "a joint with nq != nv (continuous or free): not a revolute chain"

    @property
    def joint_names(self) -> list[str]:
        return list(self.model.names)[1:]

    def mass_matrix(self, q) -> np.ndarray:
        m = pin.crba(self.model, self.data, np.asarray(q, float)).copy()
        return np.triu(m) + np.triu(m, 1).T  # crba fills the upper triangle

    def gravity(self, q) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, float)).copy()

    def coriolis(self, q, qd) -> np.ndarray:
        """C(q, qd) qd: the nonlinear effects without gravity."""
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        return pin.nonLinearEffects(self.model, self.data, q, qd).copy() - self.gravity(q)

    def rnea(self, q, qd, qdd) -> np.ndarray:
        return pin.rnea(self.model, self.data, *(np.asarray(v, float) for v in (q, qd, qdd))).copy()

    def aba(self, q, qd, tau) -> np.ndarray:
        return pin.aba(self.model, self.data, *(np.asarray(v, float) for v in (q, qd, tau))).copy()

    def state_jacobian(self, q, qd, tau) -> np.ndarray:
        """F' = d[qd; qdd] / d[q; qd] at fixed tau, from ``pin.computeABADerivatives``."""
        ddq_dq, ddq_dv, _ = pin.computeABADerivatives(
            self.model, self.data, *(np.asarray(v, float) for v in (q, qd, tau)))
        n = self.model.nv
        return np.block([[np.zeros((n, n)), np.eye(n)], [np.array(ddq_dq), np.array(ddq_dv)]])

    def tip_placement(self, q) -> pin.SE3:
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, float))
        return pin.SE3(self.data.oMf[self.model.getFrameId(self.tip)])


def urdf_arm(urdf: Path, tip: str, armature: dict[str, float] | None = None, payload_kg: float = 0.0,
             payload_offset=(0.0, 0.0, 0.0), beyond_tip: str = "drop") -> PinArm:
    """The chain root -> ``tip`` of ``urdf`` in Pinocchio, with armature per joint name and a payload at the tip."""
    text = Path(urdf).read_text("utf-8")
    if beyond_tip == "drop":
        model = pin.buildModelFromXML(chain_urdf(text, tip))
    elif beyond_tip == "lock":
        full = pin.buildModelFromXML(text)
        on_chain, j = set(), _parent_joint(full.frames[full.getFrameId(tip)])
        while j > 0:
            on_chain.add(j)
            j = full.parents[j]
        lock = [j for j in range(1, full.njoints) if j not in on_chain]
        model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    else:
        raise ValueError(f"beyond_tip must be 'drop' or 'lock', got {beyond_tip!r}")
    if not model.existFrame(tip):
        raise ValueError(f"{urdf}: no link {tip!r}")
    names = list(model.names)[1:]
    tip_joint = _parent_joint(model.frames[model.getFrameId(tip)])
    ancestors, j = [], tip_joint
    while j > 0:
        ancestors.insert(0, model.names[j])
        j = model.parents[j]
    if names != ancestors:
        raise ValueError(f"{urdf}: moving joints {names} are not the chain to {tip!r}: {ancestors}")
    model.damping[:] = 0.0  # the comparison is with friction off; Pinocchio's dynamics ignore these anyway
    model.friction[:] = 0.0
    model.armature[:] = 0.0
    for name, value in (armature or {}).items():
        model.armature[model.joints[model.getJointId(name)].idx_v] = value
    if payload_kg:
        add_point_mass(model, tip, payload_kg, payload_offset)
    return PinArm(model, tip)


def shipped_arm(arm: str, payload_kg: float = 0.0, payload_offset=None, beyond_tip: str = "drop",
                urdf: Path | None = None) -> PinArm:
    """A shipped arm from example-robot-data's URDF (or ``urdf``) and its sidecar's rotor inertia and payload offset."""
    side = sidecar(arm)
    armature = {name: float(j.get("rotor_inertia_kg_m2", 0.0)) for name, j in side["joints"].items()}
    offset = side.get("payload", {}).get("offset_m", [0.0, 0.0, 0.0]) if payload_offset is None else payload_offset
    return urdf_arm(urdf or example_robot_data_urdf(arm), side.get("tip", ARMS[arm][1]), armature, payload_kg,
                    offset, beyond_tip)


# ----------------------------------------------------------------------------------------------- PUMA-560


def _dh_body(d: float, a: float, alpha: float) -> pin.SE3:
    """DH frame i in joint i's frame (joint i turns DH frame i-1 about its z): Tz(d) Tx(a) Rx(alpha)."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    rot = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    return pin.SE3(rot, np.array([a, 0.0, d]))


@dataclass
class PumaArm(PinArm):
    """The PUMA-560 in DH angles, and the map to the paper's angles of ``puma560.toml``."""

    sign: np.ndarray = None  # type: ignore[assignment]
    offset: np.ndarray = None  # type: ignore[assignment]

    def to_dh(self, q, qd=None, qdd=None):
        """(q, qd, qdd) in the paper's angles -> DH angles (Pinocchio's)."""
        out = [self.sign * np.asarray(q) + self.offset]
        out += [self.sign * np.asarray(v) for v in (qd, qdd) if v is not None]
        return out


def puma_arm(payload_kg: float = 0.0, payload_offset_z: float = 0.0, toml_path: Path | None = None) -> PumaArm:
    """The PUMA-560 links 1-3 of ``puma560.toml`` in Pinocchio (standard DH, inertias about the COM in DH frame i).

    Armature = motor inertia G^2; the payload point mass sits at ``payload.offset_m`` plus ``payload_offset_z``
    along z of DH frame ``payload.link``.  Gravity along -z of the base.
    """
    text = (Path(toml_path).read_text("utf-8") if toml_path is not None
            else resources.files("mmbc_casadi.arm.data").joinpath("puma560.toml").read_text("utf-8"))
    raw = tomllib.loads(text)
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, 0.0, -raw["gravity_m_s2"], 0.0, 0.0, 0.0]))
    parent, placement, bodies = 0, pin.SE3.Identity(), []
    for i, j in enumerate(raw["joints"]):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        body = _dh_body(j["d_m"], j["a_m"], math.radians(j["alpha_deg"]))
        xx, yy, zz, xy, yz, xz = j["inertia_kg_m2"]
        inertia = pin.Inertia(j["mass_kg"], np.array(j["com_m"], float),
                              np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
        model.appendBodyToJoint(jid, body.act(inertia), pin.SE3.Identity())
        model.armature[i] = j["motor_inertia_kg_m2"] * j["gear_ratio"] ** 2
        model.addFrame(pin.Frame(f"link{i + 1}", jid, body, pin.FrameType.OP_FRAME))  # DH frame i
        bodies.append(body)
        parent, placement = jid, body
    pay = raw["payload"]
    link = int(pay.get("link", len(raw["joints"])))
    if payload_kg:
        r = np.array(pay.get("offset_m", [0.0, 0.0, 0.0]), float) + np.array([0.0, 0.0, payload_offset_z])
        add_point_mass(model, f"link{link}", payload_kg, r)
    sign = np.array([j["paper_sign"] for j in raw["joints"]], float)
    offset = np.radians([j["paper_offset_deg"] for j in raw["joints"]])
    return PumaArm(model, f"link{len(raw['joints'])}", sign=sign, offset=offset)
