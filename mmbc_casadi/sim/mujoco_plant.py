"""MuJoCo as the plant: the arm simulated by a physics engine nobody here wrote.

A URDF arm's own URDF is handed to MuJoCo's URDF compiler, edited in memory only so that
the dynamics stay the URDF's (see ``/work/shared/reference/mujoco-notes.md``):

* ``<visual>``, ``<collision>``, ``<gazebo>`` and ``<transmission>`` removed (no meshes needed,
  no geoms, so no contacts), and every link and joint below the tip pruned, as the package does;
* ``<compiler balanceinertia="false" inertiafromgeom="false" fusestatic="false">``: the URDF's
  inertias untouched, and the tip body kept so the payload can hang under it;
* per joint, from the arm's parameters (URDF and sidecar): ``armature`` = the rotor inertia,
  no joint limits, and friction as chosen (below);
* the payload a point mass (a body of zero inertia) under the tip, at the sidecar's
  ``payload.offset_m`` in the tip frame plus the scenario's centroid offset along its z axis;
  its mass written before each control period.

Friction, with ``friction`` on:

* ``"package"``: the package's law ``viscous qd + Fc tanh(qd / eps)``, the ``friction`` kernel
  itself, added through MuJoCo's passive-force callback at every evaluation (RK4's stages too);
* ``"dry"``: MuJoCo's own: ``damping`` = viscous, ``frictionloss`` = Coulomb, a constraint that
  gives up to +-Fc at any speed, zero included, so it can hold a joint still (stiction).

The encoders and actuators are the package plant's (:class:`mmbc_casadi.sim.plant.Plant`, the
``measure`` and ``actuate`` kernels); only the integration over a period is MuJoCo's
(``mj_step`` with the torque as ``qfrc_applied``).  MuJoCo is imported only here, on first use.
"""

from __future__ import annotations

import importlib.util
import re
import tomllib
import xml.etree.ElementTree as ET
from types import ModuleType
from typing import Any

import numpy as np

from mmbc_casadi.errors import ValidationError
from mmbc_casadi.model import Model
from mmbc_casadi.sim.plant import Plant

INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")
"""MuJoCo's integrators, by their MJCF names."""

FRICTIONS = ("package", "dry")
"""How the MuJoCo plant models joint friction: the package's smooth law, or MuJoCo's dry friction."""

DEFAULT_TIMESTEP_S = 1e-3
"""MuJoCo's step (s) by default; the step used divides the control period evenly (:func:`steps_per_period`)."""

PAYLOAD_BODY = "mmbc_payload"
"""The name of the payload's body under the tip."""

_URDF_MARKER = re.compile(r"\n# --- [^\n]* ---\n")  # params.urdf_source_text's separator: sidecar, then URDF


MISSING = "'mujoco' needs the mujoco package: pip install 'mmbc-casadi[mujoco]'"
"""The message (field ``simulation.plant``) when MuJoCo is not installed."""


def not_urdf(name: str) -> str:
    """The message (field ``simulation.plant``) refusing the DH arm ``name``."""
    return f"'mujoco' needs a URDF arm (ur5, panda or a .urdf), {name!r} is a DH arm; use plant = 'package'"


def installed() -> bool:
    """Whether the ``mujoco`` package can be imported (found without importing it)."""
    return importlib.util.find_spec("mujoco") is not None


def import_mujoco() -> ModuleType:
    """The ``mujoco`` module, or a ValidationError naming the extra that installs it."""
    try:
        import mujoco
    except ImportError:
        raise ValidationError("simulation.plant", MISSING) from None
    return mujoco


def check_arm(model: Model) -> None:
    """Raise a ValidationError unless ``model`` is a URDF arm in the URDF's joint coordinates."""
    p = model.params
    if p.tip is None or not _URDF_MARKER.search(p.source_text):
        raise ValidationError("simulation.plant", not_urdf(p.name))
    if np.any(p.paper_sign != 1.0) or np.any(p.paper_offset != 0.0):
        raise ValidationError("simulation.plant", f"'mujoco': {p.name!r}'s joint angles are not its URDF's")


def steps_per_period(dt: float, timestep_s: float) -> int:
    """MuJoCo steps per control period: ``dt / timestep_s`` rounded, at least 1 (each then ``dt / steps`` s)."""
    return max(1, round(dt / timestep_s))


def urdf_parts(model: Model) -> tuple[dict[str, Any], str]:
    """A URDF arm's sidecar (as parsed TOML, empty without one) and its URDF's text, from its parameters."""
    check_arm(model)
    sidecar, urdf = _URDF_MARKER.split(model.params.source_text, maxsplit=1)
    return (tomllib.loads(sidecar) if sidecar.strip() else {}), urdf


def mujoco_urdf(urdf_text: str, tip: str) -> str:
    """The URDF as MuJoCo should compile it: no visuals, collisions, Gazebo or transmissions, nothing below
    ``tip``, and the compiler options that keep its inertias and its fixed bodies.

    Parameters
    ----------
    urdf_text : str
        The URDF's XML.
    tip : str
        The chain's last link.

    Returns
    -------
    str
        The edited XML.
    """
    root = ET.fromstring(urdf_text)
    for tag in ("gazebo", "transmission", "mujoco"):
        for element in root.findall(tag):
            root.remove(element)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    below, stack = set(), [tip]
    while stack:
        parent = stack.pop()
        for joint in root.findall("joint"):
            if joint.find("parent").get("link") == parent:  # type: ignore[union-attr]
                child = joint.find("child").get("link")  # type: ignore[union-attr]
                below.add(child)
                stack.append(child)
                root.remove(joint)
    for link in root.findall("link"):
        if link.get("name") in below:
            root.remove(link)
    ET.SubElement(ET.SubElement(root, "mujoco"), "compiler", balanceinertia="false", discardvisual="true",
                  fusestatic="false", inertiafromgeom="false")
    return ET.tostring(root, encoding="unicode")


class MujocoArm:
    """A URDF arm compiled by MuJoCo, with a point-mass payload under its tip.

    Parameters
    ----------
    model : Model
        A URDF arm (:func:`mmbc_casadi.load_model`): its URDF, tip, rotor inertias, friction and gravity.
    friction : {"package", "dry"} or None
        The joints' friction (see the module docstring); None: none.
    integrator : str
        One of :data:`INTEGRATORS`.
    timestep_s : float
        MuJoCo's step (s).
    payload_offset : float
        The payload's centroid offset beyond the tip point, along the tip frame's z axis (m).

    Attributes
    ----------
    mj : mujoco.MjModel
        The compiled model.
    data : mujoco.MjData
        Its state: ``qpos`` and ``qvel`` are the model's joint coordinates (rad, rad/s).
    """

    def __init__(self, model: Model, friction: str | None = None, integrator: str = "RK4",
                 timestep_s: float = DEFAULT_TIMESTEP_S, payload_offset: float = 0.0) -> None:
        if friction is not None and friction not in FRICTIONS:
            raise ValidationError("friction", f"got {friction!r}; allowed: {', '.join(FRICTIONS)} or None")
        if integrator not in INTEGRATORS:
            raise ValidationError("integrator", f"got {integrator!r}; allowed: {', '.join(INTEGRATORS)}")
        mujoco = self._mujoco = import_mujoco()
        sidecar, urdf = urdf_parts(model)
        p = model.params
        spec = mujoco.MjSpec.from_string(mujoco_urdf(urdf, p.tip))  # type: ignore[arg-type]
        spec.option.gravity = [0.0, 0.0, -p.gravity_m_s2]
        spec.option.timestep = timestep_s
        spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
        for joint in p.joints:
            js = spec.joint(joint.name)
            js.armature = joint.reflected_inertia
            js.limited = False
            js.damping = [joint.viscous_link if friction == "dry" else 0.0, 0.0, 0.0]
            js.frictionloss = joint.coulomb_link[0] if friction == "dry" else 0.0
        offset = np.array(sidecar.get("payload", {}).get("offset_m", [0.0, 0.0, 0.0]), dtype=float)
        spec.body(p.tip).add_body(name=PAYLOAD_BODY, pos=offset + np.array([0.0, 0.0, payload_offset]),
                                  ipos=[0.0, 0.0, 0.0], mass=1.0, inertia=[1.0, 1.0, 1.0])  # ipos: else pos again
        self.mj = spec.compile()
        self._payload = self.mj.body(PAYLOAD_BODY).id
        self.mj.body_inertia[self._payload] = 0.0  # a point mass
        self.mj.body_mass[self._payload] = 0.0
        self.data = mujoco.MjData(self.mj)
        self.n = model.n
        joint_ids = [self.mj.joint(j.name).id for j in p.joints]
        if [int(self.mj.jnt_dofadr[i]) for i in joint_ids] != list(range(self.n)) or self.mj.nv != self.n:
            raise ValidationError("simulation.plant", f"'mujoco': {p.name!r}'s URDF compiles to other degrees of "
                                  "freedom than its chain's joints")
        self._friction = model.kernels.fresh("friction", friction_scale=np.ones(1)) if friction == "package" else None

    def set_payload(self, mass_kg: float) -> None:
        """Carry ``mass_kg`` (kg) from now on."""
        self.mj.body_mass[self._payload] = mass_kg

    def set_state(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Put the arm at ``q`` (rad) moving at ``qd`` (rad/s), and compute everything that depends on them."""
        self.data.qpos[:] = q
        self.data.qvel[:] = qd
        self._mujoco.mj_forward(self.mj, self.data)

    def mass_matrix(self) -> np.ndarray:
        """M(q; a) at the current state (kg m^2), the rotor inertias included."""
        out = np.zeros((self.n, self.n))
        self._mujoco.mj_fullM(self.mj, self.data, out)
        return out

    def bias(self) -> np.ndarray:
        """C(q, qd) qd + g(q) at the current state (N m): MuJoCo's ``qfrc_bias``."""
        return np.array(self.data.qfrc_bias)

    def inverse_dynamics(self, qdd: np.ndarray) -> np.ndarray:
        """M(q; a) qdd + C(q, qd) qd + g(q) at the current state (N m), friction excluded: MuJoCo's ``mj_rne``."""
        out = np.zeros(self.n)
        self.data.qacc[:] = qdd
        self._mujoco.mj_rne(self.mj, self.data, 1, out)
        return out

    def _passive(self, _model: Any, data: Any) -> None:
        """MuJoCo's passive-force callback: minus the package's friction torque at the joints' speed."""
        k = self._friction
        k.inp["qd"][:] = data.qvel  # type: ignore[union-attr]
        k()  # type: ignore[misc]
        data.qfrc_passive[:] -= k.out["f"]  # type: ignore[union-attr]

    def step(self, tau: np.ndarray, steps: int) -> None:
        """``steps`` MuJoCo steps with the joint torque ``tau`` (N m) held.

        The package's friction law, if chosen, is MuJoCo's passive-force callback only during
        these steps (the callback is process-wide): other MuJoCo models in the process are left
        as they were.
        """
        mujoco = self._mujoco
        self.data.qfrc_applied[:] = tau
        before = mujoco.get_mjcb_passive()
        if self._friction is not None:
            mujoco.set_mjcb_passive(self._passive)
        try:
            for _ in range(steps):
                mujoco.mj_step(self.mj, self.data)
        finally:
            mujoco.set_mjcb_passive(before)

    def forward_dynamics(self, tau: np.ndarray) -> np.ndarray:
        """qdd (rad/s^2) at the current state under the joint torque ``tau`` (N m), friction included."""
        mujoco = self._mujoco
        self.data.qfrc_applied[:] = tau
        before = mujoco.get_mjcb_passive()
        if self._friction is not None:
            mujoco.set_mjcb_passive(self._passive)
        try:
            mujoco.mj_forward(self.mj, self.data)
        finally:
            mujoco.set_mjcb_passive(before)
        return np.array(self.data.qacc)


class MujocoPlant(Plant):
    """The package plant's encoders and actuators around MuJoCo's arm (:class:`MujocoArm`).

    Parameters
    ----------
    model : Model
        A URDF arm and its kernels.
    q0 : ndarray, shape (n,)
        Initial position (rad), at rest.
    dt : float
        Control period (s).
    friction : bool
        Friction in the arm, of the kind ``friction_kind`` says.
    quantization : bool
        Measure whole encoder counts (else the exact position).
    noise : ndarray, shape (steps, n)
        Torque noise of each period (N m).
    payload_offset : float
        The payload's centroid offset beyond the tip point (m).
    friction_kind : {"package", "dry"}
        The package's smooth law or MuJoCo's dry friction (see the module docstring).
    integrator : str
        One of :data:`INTEGRATORS`.
    timestep_s : float
        MuJoCo's step (s), rounded so that it divides ``dt`` evenly (:func:`steps_per_period`).

    Attributes
    ----------
    arm : MujocoArm
        The MuJoCo model and data.
    """

    def __init__(self, model: Model, q0: np.ndarray, dt: float, friction: bool, quantization: bool,
                 noise: np.ndarray, payload_offset: float = 0.0, friction_kind: str = "package",
                 integrator: str = "RK4", timestep_s: float = DEFAULT_TIMESTEP_S) -> None:
        self._init_encoders_and_actuators(model, q0, quantization, noise)
        self._steps = steps_per_period(dt, timestep_s)
        self.arm = MujocoArm(model, friction_kind if friction else None, integrator, dt / self._steps,
                             payload_offset)
        self.arm.set_state(self.x[: self.n], self.x[self.n:])
        self._tau = self._actuate.out["tau_plant"]

    def integrate(self, payload: float) -> None:
        """Integrate one control period in MuJoCo with the actuated torque held.

        Parameters
        ----------
        payload : float
            The payload carried over the period (kg).
        """
        arm = self.arm
        arm.set_payload(payload)
        arm.step(self._tau, self._steps)
        self.x[: self.n] = arm.data.qpos
        self.x[self.n:] = arm.data.qvel
        self._period += 1
