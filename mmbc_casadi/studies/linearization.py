"""The paper's open question (section 3.3, issue 16): the symbolic linearisation against general techniques.

``mmbc bench linearization`` measures ways of getting F' = d[qd; qdd] / d[q; qd] (qdd the forward dynamics
at fixed tau) on each arm of :data:`ARMS`, every one from the toolkit's own model of the arm:

``symbolic``
    The toolkit's generated ``perturbation_jacobian`` kernel (F' = [0 I; -M^-1 dID/dx at qdd = f], SX
    recursive Newton-Euler): from C (the kernel library the loader built, called by
    ``codegen/bench_linearization.c``) and from Python (the loader's preallocated buffers).
``mx-ad``
    CasADi's algorithmic differentiation on the toolkit's RNE built on MX symbols
    (``mmbc_casadi.arm.symbolic.build(params, casadi.MX)``, not expanded): F' = ``jacobian`` of
    [qd; forward_dynamics()] (AD through the linear solve); generated C, compiled.
``mx-ad-id``
    The same AD taken the symbolic kernel's way: F' = [0 I; -M^-1 dID/dx at qdd = f], dID/dx the AD
    ``jacobian`` of the MX ``inverse_dynamics()`` (an MX function of its own, no AD through the solve).
``pinocchio``
    ``pinocchio.computeABADerivatives`` (Carpentier & Mansard 2018) on a ``pin.Model`` of the same arm
    (:func:`pin_model`): from Python, and from C++ (``codegen/pin_aba_derivatives.cpp``, built against the
    ``pin`` wheel's headers and libraries, behind CasADi's calling convention).
``fd``
    Central differences of the toolkit's compiled ``forward_dynamics`` kernel (4n calls, step
    cbrt(eps) max(1, |x_j|)).

The growth with n is measured on the Panda's first k joints, k = 2..7: the toolkit's parameters of the chain
cut at ``panda_link<k>`` (:func:`truncated_params`, the toolkit's URDF reader), whose F' and forward
dynamics are generated from the toolkit's expressions (:func:`symbolic_functions`) and compiled.

Accuracy is each method against the toolkit's symbolic F', at random states, friction off
(``friction_scale = 0``; Pinocchio's ABA has no joint friction).  Every timing is a median over rounds in
which every method is timed once (the timing thread's CPU time, short runs), and ratios are taken within a
round.  Instruction counts are valgrind's (callgrind), per call.  Pinocchio is optional
(``pip install mmbc-casadi[bench]``): without it the bench says so and measures the rest.

To add an arm: a model the toolkit loads (``load_params(name)``) and one :class:`ArmSpec` line in :data:`ARMS`.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shlex
import shutil
import statistics
import subprocess
import tempfile
import time
import tomllib
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from mmbc_casadi.arm.params import ArmParams, DHPlacement, load_params
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.files import shipped, write_atomic
from mmbc_casadi.kernels.declaration import Kernel
from mmbc_casadi.kernels.fingerprint import CODEGEN_OPTIONS
from mmbc_casadi.runtime import compiler
from mmbc_casadi.runtime.loader import CompiledKernel


@dataclass(frozen=True)
class ArmSpec:
    """One arm of the study.

    Attributes
    ----------
    name : str
        The toolkit's model name (``load_params(name)``); the arm's label.
    tip : str or None
        For a URDF arm cut short (the growth sweep): the chain's last link, in place of the sidecar's tip.
    label : str or None
        The arm's label when cut short (default: ``name``).
    """

    name: str
    tip: str | None = None
    label: str | None = None

    @property
    def key(self) -> str:
        return self.label or self.name


ARMS: tuple[ArmSpec, ...] = (ArmSpec("puma560"), ArmSpec("ur5"), ArmSpec("panda"))
"""The arms, in order of n.  Adding an arm is one line here."""

PAYLOAD_KG = 2.3
"""The payload of every measurement (figure 2's), a point mass where the toolkit puts it."""

STATES = 64
"""Random states of the accuracy check, cycled through by the C timings."""

FD_STEP = 6.0554544523933395e-06
"""Central differences' relative step, cbrt(machine epsilon): truncation and round-off errors balanced."""

ROUNDS, RUN_S = 101, 0.002
"""Timing rounds, and about how long each method runs in each (s, the timing thread's CPU time: on a machine
shared with other jobs a preempted run does not count the time it waited, as a wall clock would)."""

MAX_CROSSOVER_N = 100
"""Crossovers extrapolated beyond this n are reported as none: the fits say nothing that far out."""

MIN_VALGRIND_CALLS, MAX_VALGRIND_CALLS = 200, 1200

PIN_MISSING = "Pinocchio is not installed: its rows are skipped; pip install 'mmbc-casadi[bench]' (pin)"


# ---------------------------------------------------------------------------------------------------------------
# The toolkit's parameters of an arm, and the same arm as a chain of joints for Pinocchio

def _arm_data(name: str) -> str:
    return resources.files("mmbc_casadi.arm.data").joinpath(name).read_text("utf-8")


def _path_joints(urdf_text: str, tip: str) -> list[str]:
    """The names of the URDF's joints from the root to link ``tip``."""
    child_of = {j.find("child").get("link"): j for j in ET.fromstring(urdf_text).findall("joint")}  # type: ignore
    names, link = [], tip
    while link in child_of:
        names.append(str(child_of[link].get("name")))
        link = str(child_of[link].find("parent").get("link"))  # type: ignore[union-attr]
    return names[::-1]


def truncated_params(name: str, tip: str) -> ArmParams:
    """The toolkit's parameters of shipped URDF arm ``name`` cut at link ``tip``: its URDF and sidecar, read by the
    toolkit's URDF reader (:func:`mmbc_casadi.arm.urdf.build_params`), the sidecar's joints beyond the tip left
    out with the links; the payload at the tip frame's origin (plus the sidecar's offset).

    Raises
    ------
    ValidationError
        ``name`` is not a URDF arm, or ``tip`` is not a link of its chain.

    Unlike :func:`~mmbc_casadi.arm.params.load_params` at such a tip, it does not warn of the links below the cut.
    """
    from mmbc_casadi.arm import urdf

    text = _arm_data(f"{name}.toml")
    if "urdf" not in tomllib.loads(text):
        raise ValidationError(name, "not a URDF arm: it cannot be cut at a link")
    side = urdf.parse_sidecar(text, f"{name}.toml")
    text = _arm_data(side.raw["urdf"])
    on_path = set(_path_joints(text, tip))
    raw = {**side.raw, "name": f"{name}_{tip}", "tip": tip,
           "joints": {j: v for j, v in side.raw.get("joints", {}).items() if j in on_path}}
    with warnings.catch_warnings():  # the links below the cut are left out on purpose: not worth a warning
        warnings.filterwarnings("ignore", message=r".* below the tip .* and left out")
        return urdf.build_params(text, side.raw["urdf"], tip, urdf.Sidecar(side.text, side.origin, raw))


def arm_params(spec: ArmSpec) -> ArmParams:
    """The toolkit's parameters of one arm: ``load_params(name)``, or cut at the spec's tip."""
    return load_params(spec.name) if spec.tip is None else truncated_params(spec.name, spec.tip)


@dataclass(frozen=True)
class Chain:
    """A serial chain of revolute joints, as :func:`pin_model` and the C++ wrapper build Pinocchio's model (SI units).

    Joint i's frame at q = 0 is ``(rotation[i], translation[i])`` in joint i-1's frame (the base's for i = 0);
    the joint turns about ``axis[i]`` of its frame, and carries a body of ``mass[i]``, centre of mass
    ``com[i]`` and inertia about it ``inertia[i]``, both in the joint's frame, and a rotor of reflected
    inertia ``armature[i]``.  The toolkit's joint angles map to the chain's as ``sign * q + offset`` (the
    PUMA's paper convention; identity for a URDF).  The payload is a point mass at ``payload_point`` in
    joint ``payload_joint``'s frame.

    Attributes
    ----------
    name, source : str
        The arm, and where its numbers came from.
    rotation, translation, axis, mass, com, inertia, armature : ndarray
        Shapes (n, 3, 3), (n, 3), (n, 3), (n,), (n, 3), (n, 3, 3), (n,).
    gravity : ndarray
        The acceleration of gravity in the base frame (m/s^2), shape (3,).
    sign, offset : ndarray
        Shape (n,).
    payload_joint : int
        0-based.
    payload_point : ndarray
        Shape (3,) (m).
    q_limits : ndarray
        (n, 2), the toolkit's angles (rad).
    tau_limits : ndarray
        (n,) (N m).
    """

    name: str
    source: str
    rotation: np.ndarray
    translation: np.ndarray
    axis: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    gravity: np.ndarray
    sign: np.ndarray
    offset: np.ndarray
    payload_joint: int
    payload_point: np.ndarray
    q_limits: np.ndarray
    tau_limits: np.ndarray

    @property
    def n(self) -> int:
        return len(self.mass)

    def to_model(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, ...]:
        """The toolkit's (q, qd, tau) in the chain's coordinates."""
        return self.sign * q + self.offset, self.sign * qd, self.sign * tau

    def jacobian_from_model(self, fp: np.ndarray) -> np.ndarray:
        """An F' in the chain's coordinates mapped to the toolkit's."""
        s = np.concatenate([self.sign, self.sign])
        return s[:, None] * fp * s[None, :]


def _clean(a: np.ndarray) -> np.ndarray:
    """Round-off below 1e-15 set to 0 (exact zeros for alpha = +-90 deg: sparser expressions)."""
    a = np.array(a, dtype=float)
    a[np.abs(a) < 1e-15] = 0.0
    return a


def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return _clean(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]))


def _symmetric(v: tuple[float, ...]) -> np.ndarray:
    xx, yy, zz, xy, yz, xz = v
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def chain_from_params(params: ArmParams) -> Chain:
    """The chain of a standard-DH parameter file (the PUMA's).

    Joint i's frame is DH frame i-1 turned by theta_i about its z; DH frame i is that frame moved by
    Tz(d_i) Tx(a_i) Rx(alpha_i), which is the next joint's placement and carries link i's centre of mass
    and inertia (given in frame i).
    """
    n = params.dof
    rot, trans = [np.eye(3)], [np.zeros(3)]
    com, inertia = [], []
    for j in params.joints:
        dh = j.placement
        r, p = _rot_x(dh.alpha_rad), np.array([dh.a_m, 0.0, dh.d_m])  # type: ignore[union-attr]
        com.append(r @ np.array(j.com_m) + p)
        inertia.append(r @ _symmetric(j.inertia_kg_m2) @ r.T)
        rot.append(r)
        trans.append(p)
    last = params.joints[params.payload_link - 1].placement
    r, p = _rot_x(last.alpha_rad), np.array([last.a_m, 0.0, last.d_m])  # type: ignore[union-attr]
    return Chain(
        name=params.name, source=f"DH parameter file {params.name}.toml", rotation=np.array(rot[:n]),
        translation=np.array(trans[:n]), axis=np.tile([0.0, 0.0, 1.0], (n, 1)), mass=params.array("mass_kg"),
        com=np.array(com), inertia=np.array(inertia), armature=params.array("reflected_inertia"),
        gravity=np.array([0.0, 0.0, -params.gravity_m_s2]), sign=params.paper_sign, offset=params.paper_offset,
        payload_joint=params.payload_link - 1, payload_point=r @ np.array(params.payload_offset_m) + p,
        q_limits=params.joint_limits, tau_limits=params.array("torque_limit_nm"),
    )


def pinocchio() -> Any:
    """The ``pinocchio`` module, or None when it is not installed."""
    try:
        import pinocchio as pin
    except ImportError:
        return None
    return pin


def chain_urdf(text: str, tip: str) -> str:
    """The URDF ``text`` cut at link ``tip``: the links beyond it and their joints removed, and movable joints off
    the root-to-tip path made fixed (locked at 0).

    Raises
    ------
    ValidationError
        There is no link ``tip``.
    """
    root = ET.fromstring(text)
    links = {e.get("name") for e in root.findall("link")}
    if tip not in links:
        raise ValidationError("tip", f"the URDF has no link {tip!r}")
    joints = root.findall("joint")
    beyond, frontier = set(), [tip]
    while frontier:
        link = frontier.pop()
        for j in joints:
            if j.find("parent").get("link") == link:  # type: ignore[union-attr]
                child = j.find("child").get("link")  # type: ignore[union-attr]
                beyond.add(child)
                frontier.append(child)
    path = set(_path_joints(text, tip))
    for j in joints:
        if j.find("child").get("link") in beyond:  # type: ignore[union-attr]
            root.remove(j)
        elif j.get("name") not in path and j.get("type") != "fixed":
            j.set("type", "fixed")
    for e in root.findall("link"):
        if e.get("name") in beyond:
            root.remove(e)
    return ET.tostring(root, encoding="unicode")


def chain_from_urdf(params: ArmParams, urdf_text: str, tip: str, source: str) -> Chain:
    """The chain of a URDF arm as Pinocchio reads the URDF (the toolkit's own copy, cut at ``tip``).

    The URDF's own angles (sign 1, offset 0); fixed links merged into the joint that carries them (Pinocchio's
    rule); the payload and rotor inertias where the toolkit's ``params`` put them (``payload_offset_m`` in the
    last joint's frame; ``reflected_inertia`` as Pinocchio's armature); limits the toolkit's.

    Raises
    ------
    RuntimeError
        Pinocchio is missing.
    ValidationError
        A joint of the chain that is not revolute, or a chain of another length than ``params``'.
    """
    pin = pinocchio()
    if pin is None:
        raise RuntimeError(PIN_MISSING)
    model = pin.buildModelFromXML(chain_urdf(urdf_text, tip))
    n = model.nv
    if n != params.dof:
        raise ValidationError(source, f"Pinocchio reads {n} joints to {tip!r}, the toolkit {params.dof}")
    kinds = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}
    axes = []
    for j in list(model.joints)[1:]:
        short = j.shortname()
        if short in kinds:
            axes.append(kinds[short])
        elif short == "JointModelRevoluteUnaligned":
            axes.append(tuple(np.asarray(j.axis, dtype=float)))
        else:
            raise ValidationError(source, f"joint {j.id} is a {short}: only revolute joints are supported")
    return Chain(
        name=params.name, source=source,
        rotation=np.array([_clean(model.jointPlacements[i].rotation) for i in range(1, n + 1)]),
        translation=np.array([np.asarray(model.jointPlacements[i].translation) for i in range(1, n + 1)]),
        axis=np.array(axes), mass=np.array([model.inertias[i].mass for i in range(1, n + 1)]),
        com=np.array([np.asarray(model.inertias[i].lever) for i in range(1, n + 1)]),
        inertia=np.array([np.asarray(model.inertias[i].inertia) for i in range(1, n + 1)]),
        armature=params.array("reflected_inertia"), gravity=np.array([0.0, 0.0, -params.gravity_m_s2]),
        sign=np.ones(n), offset=np.zeros(n), payload_joint=n - 1, payload_point=np.array(params.payload_offset_m),
        q_limits=params.joint_limits, tau_limits=params.array("torque_limit_nm"),
    )


def chain_of(spec: ArmSpec, params: ArmParams) -> Chain:
    """The Pinocchio chain of one arm: its DH parameter file (the PUMA), or its URDF (needs Pinocchio)."""
    if isinstance(params.joints[0].placement, DHPlacement):
        return chain_from_params(params)
    raw = tomllib.loads(_arm_data(f"{spec.name}.toml"))
    tip = spec.tip or raw["tip"]
    return chain_from_urdf(params, _arm_data(raw["urdf"]), tip, f"{raw['urdf']} (tip {tip}), read by Pinocchio")


def pin_model(chain: Chain, payload: float = PAYLOAD_KG) -> Any:
    """A ``pinocchio.Model`` of ``chain`` in the chain's coordinates, the payload a point inertia, rotors as armature.

    Raises
    ------
    RuntimeError
        Pinocchio is missing.
    """
    pin = pinocchio()
    if pin is None:
        raise RuntimeError(PIN_MISSING)
    model = pin.Model()
    model.gravity.linear = chain.gravity
    parent = 0
    for i in range(chain.n):
        joint = _pin_joint(pin, chain.axis[i])
        jid = model.addJoint(parent, joint, pin.SE3(chain.rotation[i], chain.translation[i]), f"joint{i + 1}")
        model.appendBodyToJoint(jid, pin.Inertia(chain.mass[i], chain.com[i], chain.inertia[i]), pin.SE3.Identity())
        parent = jid
    model.appendBodyToJoint(chain.payload_joint + 1, pin.Inertia(payload, chain.payload_point, np.zeros((3, 3))),
                            pin.SE3.Identity())
    model.armature = chain.armature.copy()
    return model


def _axis_name(axis: np.ndarray) -> str:
    """"X", "Y" or "Z" for a unit axis along +x, +y or +z, else "U" (unaligned)."""
    for name, e in zip("XYZ", np.eye(3)):
        if np.allclose(axis, e, atol=1e-14):
            return name
    return "U"


def _pin_joint(pin: Any, axis: np.ndarray) -> Any:
    kind = _axis_name(axis)
    return {"X": pin.JointModelRX, "Y": pin.JointModelRY, "Z": pin.JointModelRZ}[kind]() if kind != "U" else \
        pin.JointModelRevoluteUnaligned(*map(float, axis))


def model_text(chain: Chain, model: Any) -> str:
    """The Pinocchio ``model`` of ``chain`` (:func:`pin_model`) as ``codegen/pin_aba_derivatives.cpp`` reads it."""
    lines = [f"{chain.n} " + " ".join(repr(float(g)) for g in np.asarray(model.gravity.linear))]
    for i in range(chain.n):
        place, body = model.jointPlacements[i + 1], model.inertias[i + 1]
        inertia = np.asarray(body.inertia)
        sym = (inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[1, 2], inertia[0, 2])
        nums = [*chain.axis[i], *np.asarray(place.rotation).ravel(), *np.asarray(place.translation), body.mass,
                *np.asarray(body.lever), *sym, model.armature[i]]
        lines.append(_axis_name(chain.axis[i]) + " " + " ".join(repr(float(x)) for x in nums))
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------------------------
# The methods' CasADi functions, all from the toolkit's model of the arm

_KERNEL_PORTS = ("q", "qd", "tau", "payload", "friction_scale")
"""The inputs of the toolkit's ``perturbation_jacobian`` and ``forward_dynamics`` kernels, and of every CasADi
function of this study (the C driver fills them in this order)."""


def _ports(arm: Any) -> list[Any]:
    return [arm.q, arm.qd, arm.tau, arm.payload, arm.friction_scale]


def _at_file_payload(arm: Any, e: Any) -> Any:
    """``e`` with the payload at the arm file's position (payload_offset 0), as the kernels without that input."""
    return ca.substitute(e, arm.payload_offset, type(arm.payload_offset)(0.0))


def symbolic_functions(params: ArmParams, prefix: str) -> dict[str, ca.Function]:
    """The toolkit's ``perturbation_jacobian`` and ``forward_dynamics`` kernels of ``params`` as CasADi SX
    functions ``<prefix>perturbation_jacobian`` and ``<prefix>forward_dynamics``: the expressions of
    :func:`mmbc_casadi.kernels.expressions.linearization` and ``SymbolicArm.forward_dynamics``, the kernels'
    inputs (q, qd, tau, payload, friction_scale).  For arms with no shipped library (the sweep's sub-chains),
    and for the cost of generating and compiling F' alone."""
    from mmbc_casadi.arm.symbolic import build
    from mmbc_casadi.kernels.expressions import linearization

    arm = build(params)
    n = params.dof
    zeros = [ca.SX.zeros(n)] * 3 + [ca.SX(0.0)] * 2  # kp, kv, qw, dt, closed_loop: F' depends on none of them
    fp = linearization(arm, *zeros)["Fp"]
    out = {}
    for name, expr, label in (("perturbation_jacobian", fp, "Fp"), ("forward_dynamics", arm.forward_dynamics(), "qdd")):
        out[name] = ca.Function(f"{prefix}{name}", _ports(arm), [ca.densify(_at_file_payload(arm, expr))],
                                list(_KERNEL_PORTS), [label])
    return out


def mx_ad_function(params: ArmParams, prefix: str, route: str = "fd") -> ca.Function:
    """F' by CasADi's AD on the toolkit's RNE in MX symbols (``build(params, casadi.MX)``, not expanded).

    Parameters
    ----------
    params : ArmParams
        The arm.
    prefix : str
        The function's name is ``<prefix>fp_mx`` (route "fd") or ``<prefix>fp_mxid`` (route "id").
    route : {"fd", "id"}
        "fd": ``jacobian`` of [qd; forward_dynamics()], AD through the linear solve; "id": the symbolic kernel's
        route, F' = [0 I; -M^-1 dID/dx at qdd = f], dID/dx by AD of ``inverse_dynamics()`` (an MX function of its
        own).

    Returns
    -------
    casadi.Function
        The MX function, the kernels' inputs (q, qd, tau, payload, friction_scale).
    """
    from mmbc_casadi.arm.symbolic import build

    arm = build(params, ca.MX)
    n = params.dof
    f = arm.forward_dynamics()
    if route == "fd":
        fp, name = ca.jacobian(ca.vertcat(arm.qd, f), ca.vertcat(arm.q, arm.qd)), f"{prefix}fp_mx"
    else:
        ins = [arm.q, arm.qd, arm.qdd, arm.payload, arm.payload_offset, arm.friction_scale]
        inverse = ca.Function(f"{prefix}id_mx", ins, [arm.inverse_dynamics()])
        d_id = ca.Function(f"{prefix}did_mx", ins, [ca.jacobian(inverse(*ins), ca.vertcat(arm.q, arm.qd))])
        dx = d_id(arm.q, arm.qd, f, arm.payload, arm.payload_offset, arm.friction_scale)
        fp = ca.vertcat(ca.horzcat(ca.MX.zeros(n, n), ca.MX.eye(n)), -ca.solve(arm.mass_matrix, dx))
        name = f"{prefix}fp_mxid"
    return ca.Function(name, _ports(arm), [ca.densify(_at_file_payload(arm, fp))], list(_KERNEL_PORTS), ["Fp"])


# ---------------------------------------------------------------------------------------------------------------
# Building: generated C, the C driver, the Pinocchio wrapper

@dataclass
class Built:
    """A shared library of one method, and what it cost to make.

    Attributes
    ----------
    library : Path
        The shared object.
    symbol : str
        The function to call (CasADi's calling convention).
    generate_s, compile_s : float or None
        Seconds to generate the C and to compile it (None: nothing to generate).
    c_bytes, text_bytes : int or None
        Size of the C source and of the library's machine code (``.text``).
    cached : bool
        The library was reused from an earlier run (``compile_s`` is then that build's).
    casadi_instructions : int or None
        The CasADi function's instruction count (``n_instructions``; None: not a CasADi function).
    """

    library: Path
    symbol: str
    generate_s: float | None = None
    compile_s: float | None = None
    c_bytes: int | None = None
    text_bytes: int | None = None
    cached: bool = False
    casadi_instructions: int | None = None


def text_bytes(library: Path) -> int | None:
    """Bytes of machine code (the ``.text`` section) in ``library``, read by ``size -A``; None without ``size``."""
    if shutil.which("size") is None:
        return None
    out = subprocess.run(["size", "-A", "-d", str(library)], capture_output=True, text=True).stdout
    m = re.search(r"^\.text\s+(\d+)", out, re.M)
    return int(m.group(1)) if m else None


def _cc() -> str:
    cc = compiler.find_compiler()
    if cc is None:
        raise compiler.CompileError("no C compiler found (set MMBC_CC, or install gcc)")
    return cc


def generate_library(functions: list[ca.Function], stem: str, folder: Path,
                     generate_s: float = 0.0, opt: str | None = None) -> Built:
    """Generate C for ``functions`` (the project's code-generation options) and compile it at the project's flags.

    Parameters
    ----------
    functions : list of casadi.Function
        The first one is the method's entry point.
    stem : str
        The C file's and library's name.
    folder : Path
        Where both go.
    generate_s : float
        Seconds already spent building the expressions, added to the code generation's.
    opt : str, optional
        An optimisation flag (``"-O3"``) in place of the project's flags.

    Returns
    -------
    Built
        The library and its costs.
    """
    t0 = time.perf_counter()
    gen = ca.CodeGenerator(f"{stem}.c", {**CODEGEN_OPTIONS, "with_header": False})
    for f in functions:
        gen.add(f)
    gen.generate(str(folder) + os.sep)
    generate_s += time.perf_counter() - t0
    source = folder / f"{stem}.c"
    library = folder / f"lib{stem}.so"
    flags = [f for f in compiler.compiler_flags() if f not in ("-shared", "-fPIC")] if opt is None else [opt]
    t0 = time.perf_counter()
    compiler.build_library(_cc(), (*flags, "-fPIC", "-shared"), source, library)
    return Built(library, functions[0].name(), generate_s, time.perf_counter() - t0, source.stat().st_size,
                 text_bytes(library))


def build_driver(folder: Path) -> Path:
    """Compile ``codegen/bench_linearization.c`` (the C timing driver) into ``folder``."""
    src = folder / "bench_linearization.c"
    src.write_bytes(shipped("_csrc", "codegen").joinpath("bench_linearization.c").read_bytes())
    exe = folder / "bench_linearization"
    proc = subprocess.run([*shlex.split(_cc()), "-O2", str(src), "-o", str(exe), "-ldl", "-lm"], capture_output=True,
                          text=True)
    if proc.returncode != 0:
        raise compiler.CompileError(f"bench_linearization.c: {proc.stderr.strip()[-400:]}")
    return exe


PIN_CXXFLAGS = ("-O3", "-DNDEBUG", "-std=c++17", "-fPIC", "-shared", "-fvisibility=hidden",
                "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
                "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12")
"""Flags of the Pinocchio wrapper: Pinocchio's release build (-O3 -DNDEBUG, no -march: the wheel's own
code is built for generic x86-64), and the compile definitions of its CMake target."""


def pin_prefix() -> Path | None:
    """The installation prefix of the ``pin`` wheel (``cmeel.prefix``: include/, lib/), or None."""
    pin = pinocchio()
    if pin is None:
        return None
    for parent in Path(pin.__file__).resolve().parents:
        if (parent / "include" / "pinocchio").is_dir() and (parent / "lib").is_dir():
            return parent
    return None


def eigen_include(prefix: Path) -> Path | None:
    """Eigen's headers: the wheel's prefix, the system's, or the copy CasADi ships."""
    for cand in (prefix / "include" / "eigen3", Path("/usr/include/eigen3"),
                 Path(ca.__file__).resolve().parent / "include" / "eigen3"):
        if (cand / "Eigen" / "Core").is_file():
            return cand
    return None


def build_pinocchio(mode: str = "linked", log: Callable[[str], None] = print, build: bool = True) -> Built | None:
    """Build ``codegen/pin_aba_derivatives.cpp`` into the cache (``<kernel cache>/linearization``), once per source,
    compiler, flags and Pinocchio version.

    Parameters
    ----------
    mode : {"linked", "header-only"}
        "linked": the wheel's ``libpinocchio_default`` holds the algorithms (the code Python calls);
        "header-only": every template instantiated in the wrapper.
    log : callable
        Progress lines.
    build : bool
        Build it if it is not in the cache yet (else return None).

    Returns
    -------
    Built or None
        The wrapper library (symbol ``lin_pin_fp``); None when it is not built and ``build`` is false.

    Raises
    ------
    RuntimeError
        Pinocchio, its headers, Eigen or a C++ compiler is missing.
    compiler.CompileError
        The compile failed.
    """
    prefix = pin_prefix()
    if prefix is None:
        raise RuntimeError(PIN_MISSING if pinocchio() is None else "the pin wheel's headers were not found")
    eigen = eigen_include(prefix)
    cxx = os.environ.get("MMBC_CXX") or shutil.which("c++") or shutil.which("g++")
    if eigen is None or cxx is None:
        raise RuntimeError("no Eigen headers" if eigen is None else "no C++ compiler (set MMBC_CXX)")
    source = shipped("_csrc", "codegen").joinpath("pin_aba_derivatives.cpp").read_bytes()
    flags = [*PIN_CXXFLAGS, "-I", str(prefix / "include"), "-I", str(eigen)]
    libs: list[str] = []
    if mode == "linked":
        flags.append("-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION")
        libs = [f"-L{prefix / 'lib'}", f"-Wl,-rpath,{prefix / 'lib'}", "-lpinocchio_default"]
    key = hashlib.sha256(b"\0".join([source, cxx.encode(), " ".join(flags + libs).encode(),
                                     str(pinocchio().__version__).encode()])).hexdigest()[:16]
    folder = compiler.cache_dir() / "linearization" / f"pin-{mode}-{key}"
    library, stamp = folder / "libpin_aba_derivatives.so", folder / "build.json"
    if library.is_file() and stamp.is_file():
        built = json.loads(stamp.read_text())
        return Built(library, "lin_pin_fp", None, built["compile_s"], len(source), None, cached=True)
    if not build:
        return None
    folder.mkdir(parents=True, exist_ok=True)
    log(f"building the Pinocchio wrapper ({mode}; Pinocchio's templates take minutes to compile) into {folder}")
    with tempfile.TemporaryDirectory(dir=folder.parent) as tmp:
        src = Path(tmp) / "pin_aba_derivatives.cpp"
        src.write_bytes(source)
        out = Path(tmp) / library.name
        t0 = time.perf_counter()
        proc = subprocess.run([*shlex.split(cxx), *flags, str(src), "-o", str(out), *libs], capture_output=True,
                              text=True)
        compile_s = time.perf_counter() - t0
        if proc.returncode != 0:
            raise compiler.CompileError(f"pin_aba_derivatives.cpp: {proc.stderr.strip()[-600:]}")
        os.replace(out, library)
    write_atomic(stamp, (json.dumps({"compile_s": compile_s, "flags": flags + libs, "compiler": cxx}) + "\n").encode())
    return Built(library, "lin_pin_fp", None, compile_s, len(source), None)  # code: in libpinocchio (linked)


# ---------------------------------------------------------------------------------------------------------------
# The methods and their measurement

@dataclass(frozen=True)
class Method:
    """One way of getting F', called from one language.

    Attributes
    ----------
    key : str
        Its name in the tables and the JSON.
    label : str
        What it is, in words.
    family : str
        ``symbolic``, ``mx-ad``, ``mx-ad-id``, ``pinocchio`` or ``fd``.
    caller : str
        Where the call is made from: ``C``, ``C++`` or ``Python``.
    short : str
        Its name in the figure's legend.
    style : dict
        Its line in the figure (matplotlib keywords).
    """

    key: str
    label: str
    family: str
    caller: str
    short: str
    style: dict = field(default_factory=dict, compare=False)


METHODS: tuple[Method, ...] = (
    Method("symbolic-c", "symbolic F', the toolkit's generated kernel, from C", "symbolic", "C",
           "symbolic F', the toolkit's kernel", {"color": "black", "marker": "o", "linestyle": "-", "markersize": 9}),
    Method("symbolic-py", "symbolic F', the toolkit's kernel, from Python (loader)", "symbolic", "Python",
           "symbolic F', the toolkit's kernel, via the loader",
           {"color": "black", "marker": "o", "linestyle": ":", "markerfacecolor": "white", "markersize": 9}),
    Method("mx-ad-c", "CasADi AD of an MX RNE (not expanded, generated C), from C", "mx-ad", "C",
           "CasADi MX AD through the solve", {"color": "tab:green", "marker": "^", "linestyle": "-"}),
    Method("mx-ad-py", "the same, from Python (loader)", "mx-ad", "Python",
           "CasADi MX AD through the solve, via the loader",
           {"color": "tab:green", "marker": "^", "linestyle": ":", "markerfacecolor": "white"}),
    Method("mx-ad-id-c", "CasADi AD of the MX inverse dynamics, F' = [0 I; -M^-1 dID/dx] (the kernel's route), from C",
           "mx-ad-id", "C", "CasADi MX AD of the inverse dynamics",
           {"color": "tab:olive", "marker": "<", "linestyle": "-"}),
    Method("mx-ad-id-py", "the same, from Python (loader)", "mx-ad-id", "Python",
           "CasADi MX AD of the inverse dynamics, via the loader",
           {"color": "tab:olive", "marker": "<", "linestyle": ":", "markerfacecolor": "white"}),
    Method("pin-cpp", "Pinocchio computeABADerivatives, C++ (the pin wheel's headers and library)", "pinocchio", "C++",
           "Pinocchio computeABADerivatives, C++", {"color": "tab:red", "marker": "D", "linestyle": "-"}),
    Method("pin-cpp-py", "the same C++ wrapper, from Python (loader)", "pinocchio", "Python",
           "Pinocchio C++, via the loader",
           {"color": "tab:red", "marker": "s", "linestyle": "--", "markerfacecolor": "white"}),
    Method("pin-py", "Pinocchio computeABADerivatives from Python (pin bindings)", "pinocchio", "Python",
           "Pinocchio, pin's Python bindings",
           {"color": "tab:red", "marker": "D", "linestyle": ":", "markerfacecolor": "white"}),
    Method("fd-c", "central differences of the compiled forward dynamics (4n calls), from C", "fd", "C",
           "central differences of the forward dynamics", {"color": "tab:orange", "marker": "v", "linestyle": "-"}),
    Method("fd-py", "the same, from Python (loader, 4n calls)", "fd", "Python", "central differences, via the loader",
           {"color": "tab:orange", "marker": "v", "linestyle": ":", "markerfacecolor": "white"}),
)
"""Every method, in the tables' order; ``style``: its line in the figure (one per method)."""

METHODS_BY_KEY = {m.key: m for m in METHODS}

def bind(library: Path, symbol: str, n: int, inputs: tuple[str, ...] = _KERNEL_PORTS, output: str = "Fp",
         init: str | None = None) -> CompiledKernel:
    """A function of ``library`` bound by the project's loader: preallocated buffers, one ctypes call per evaluation.

    Parameters
    ----------
    library : Path
        The shared object.
    symbol : str
        The function (CasADi's calling convention, with ``<symbol>_work``).
    n : int
        Joints.
    inputs : tuple of str
        Its input ports (names of :data:`mmbc_casadi.kernels.declaration.INPUTS`).
    output : str
        Its one output: ``Fp`` (2n, 2n) or ``qdd`` (n).
    init : str, optional
        Passed to ``<symbol>_init`` first (the Pinocchio wrapper's model file).

    Returns
    -------
    CompiledKernel
        Fill ``.inp``, call, read ``.out``.
    """
    import ctypes

    lib = ctypes.CDLL(str(library))
    if init is not None:
        fn = getattr(lib, f"{symbol}_init")
        fn.argtypes = [ctypes.c_char_p]
        if fn(init.encode()) < 0:
            raise RuntimeError(f"{symbol}_init({init}) failed")
    shape = ("2n", "2n") if output == "Fp" else ("n", "1")
    return CompiledKernel(lib, Kernel(symbol, symbol, inputs, ((output, *shape),)), n)


def random_states(params: ArmParams, count: int = STATES, seed: int = 16) -> np.ndarray:
    """(count, 3, n) states (q, qd, tau), the toolkit's angles: q within the joint limits (at most +-pi),
    qd within +-1.5 rad/s, tau within +-30 % of the torque limits."""
    rng = np.random.default_rng(seed)
    limits = np.clip(params.joint_limits, -np.pi, np.pi)
    tau_max, n = params.array("torque_limit_nm"), params.dof
    return np.stack([np.stack([rng.uniform(limits[:, 0], limits[:, 1]), rng.uniform(-1.5, 1.5, n),
                               0.3 * tau_max * rng.uniform(-1.0, 1.0, n)]) for _ in range(count)])


def states_file(path: Path, states: np.ndarray, payload: float = PAYLOAD_KG) -> Path:
    """Write ``states`` in the C driver's format (friction off)."""
    lines = [f"{len(states)} {states.shape[2]} {payload!r} 0.0"]
    lines += [" ".join(repr(float(x)) for x in s.ravel()) for s in states]
    path.write_text("\n".join(lines) + "\n")
    return path


def fd_python(kernel: CompiledKernel, n: int) -> tuple[Callable[[], None], np.ndarray]:
    """Central differences of a bound forward-dynamics kernel from Python: (the call, the F' it fills)."""
    q, qd, out = kernel.inp["q"], kernel.inp["qd"], kernel.out["qdd"]
    fp = np.zeros((2 * n, 2 * n), order="F")
    fp[:n, n:] = np.eye(n)
    plus = np.zeros(n)
    cols = [(q, j) for j in range(n)] + [(qd, j) for j in range(n)]

    def call() -> None:
        for j, (buf, k) in enumerate(cols):
            xk = buf[k]
            h = FD_STEP * max(1.0, abs(xk))
            buf[k] = xk + h
            kernel()
            plus[:] = out
            buf[k] = xk - h
            kernel()
            buf[k] = xk
            col = fp[n:, j]
            np.subtract(plus, out, out=col)
            col /= 2.0 * h

    return call, fp


def interleaved(fns: dict[str, Callable[[], object]], rounds: int = ROUNDS,
                run_s: float = RUN_S) -> dict[str, list[float]]:
    """Seconds per call of each function (the thread's CPU time), once per round, every function in each round
    (the ratios' unit).

    Parameters
    ----------
    fns : dict
        Name to a function of no arguments.
    rounds : int
        Rounds.
    run_s : float
        About how long each function runs in a round.

    Returns
    -------
    dict
        Name to the per-round seconds per call.
    """
    clock = time.thread_time  # CPU time: a run preempted by another job does not count its wait
    calls = {}
    for name, fn in fns.items():
        fn()
        c = 1
        while True:
            t0 = clock()
            for _ in range(c):
                fn()
            t = clock() - t0
            if t >= run_s / 8 or c >= 1 << 22:
                break
            c *= 2
        calls[name] = max(1, int(c * run_s / max(t, 1e-9)))
    out: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            c = calls[name]
            t0 = clock()
            for _ in range(c):
                fn()
            out[name].append((clock() - t0) / c)
    return out


def c_timings(driver: Path, states: Path, specs: dict[str, str], rounds: int = ROUNDS,
              run_s: float = RUN_S) -> dict[str, list[float]]:
    """Seconds per call of each C driver ``spec`` (``KIND:LIBRARY:SYMBOL[:INIT]``), per round, all in one process."""
    names = list(specs)
    proc = subprocess.run([str(driver), str(states), str(rounds), repr(run_s), *specs.values()],
                          capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0:
        raise RuntimeError(f"bench_linearization: {proc.stderr.strip()[-400:]}")
    out: dict[str, list[float]] = {name: [] for name in names}
    for line in proc.stdout.splitlines():
        _, i, ns = line.split()
        out[names[int(i)]].append(float(ns) * 1e-9)
    return out


def c_dump(driver: Path, states: Path, spec: str, n: int) -> np.ndarray:
    """The C driver's result at every state of ``states``: (S, 2n, 2n)."""
    proc = subprocess.run([str(driver), "--dump", str(states), spec], capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"bench_linearization --dump: {proc.stderr.strip()[-400:]}")
    rows = [np.array(line.split()[1:], dtype=float) for line in proc.stdout.splitlines() if line.startswith("out")]
    return np.array([r.reshape(2 * n, 2 * n, order="F") for r in rows])


def valgrind_instructions(driver: Path, states: Path, spec: str) -> float | None:
    """Machine instructions per call of ``spec``, counted by valgrind (callgrind): the difference of two runs of
    :data:`MIN_VALGRIND_CALLS` and :data:`MAX_VALGRIND_CALLS` calls.  None without valgrind."""
    if shutil.which("valgrind") is None:
        return None
    counts = []
    for calls in (MIN_VALGRIND_CALLS, MAX_VALGRIND_CALLS):
        proc = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", str(driver),
                               "--count", str(calls), str(states), spec], capture_output=True, text=True, timeout=1800)
        m = re.search(r"Collected\s*:\s*(\d+)", proc.stderr)
        if proc.returncode != 0 or m is None:
            return None
        counts.append(int(m.group(1)))
    return (counts[1] - counts[0]) / (MAX_VALGRIND_CALLS - MIN_VALGRIND_CALLS)


def relative_errors(fps: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    """Per state max|F - F_ref| / max|F_ref|: the largest and the median over the states."""
    err = np.max(np.abs(fps - ref), axis=(1, 2)) / np.max(np.abs(ref), axis=(1, 2))
    return {"max": float(np.max(err)), "median": float(np.median(err))}


def summary(per_round: dict[str, list[float]], reference: str | None) -> dict[str, dict[str, float]]:
    """Median and interquartile range (ns) of each method, and the median over rounds of its ratio to ``reference``."""
    out = {}
    for name, runs in per_round.items():
        q = statistics.quantiles(runs, n=4) if len(runs) > 1 else [runs[0]] * 3
        row = {"ns": 1e9 * statistics.median(runs), "iqr_ns": 1e9 * (q[2] - q[0]), "q1_ns": 1e9 * q[0],
               "q3_ns": 1e9 * q[2]}
        if reference is not None and reference in per_round:
            row["ratio"] = statistics.median(a / b for a, b in zip(runs, per_round[reference]))
        out[name] = row
    return out


def _zero_friction(kernels: dict[str, CompiledKernel]) -> None:
    for k in kernels.values():
        if "payload" in k.inp:
            k.inp["payload"][:] = PAYLOAD_KG
        if "friction_scale" in k.inp:
            k.inp["friction_scale"][:] = 0.0


def _mx_libraries(params: ArmParams, prefix: str, folder: Path, opt: str | None = None) -> dict[str, Built]:
    """The two MX-AD methods of ``params``, generated and compiled: family -> library."""
    out = {}
    for family, route in (("mx-ad", "fd"), ("mx-ad-id", "id")):
        t0 = time.perf_counter()
        mx = mx_ad_function(params, prefix, route)
        out[family] = generate_library([mx], mx.name(), folder, time.perf_counter() - t0, opt)
        out[family].casadi_instructions = mx.n_instructions()
    return out


def measure_arm(spec: ArmSpec, work: Path, driver: Path, pin_built: Built | None, rounds: int = ROUNDS,
                run_s: float = RUN_S, count_instructions: bool = True,
                log: Callable[[str], None] = print, opt: str | None = None) -> dict[str, Any]:
    """Every method on one shipped arm: accuracy, time per call from C and from Python, instructions, code size,
    generation and compile time, and a whole MMBC sample's time.

    Parameters
    ----------
    spec : ArmSpec
        The arm (a model ``load_model`` loads, with its shipped kernels).
    work : Path
        A scratch folder (libraries, states).
    driver : Path
        The C timing driver (:func:`build_driver`).
    pin_built : Built or None
        The Pinocchio wrapper, or None without Pinocchio.
    rounds, run_s : int, float
        Timing rounds, and about how long each method runs in each.
    count_instructions : bool
        Count instructions with valgrind (a few seconds per method).
    log : callable
        Progress lines.
    opt : str, optional
        An optimisation flag for the methods' libraries in place of the project's (``"-O0"`` compiles
        fastest, for a check of their numbers rather than their speed).

    Returns
    -------
    dict
        ``arm``, ``n``, ``source``, ``skipped`` (method: why), ``methods`` (key: figures), ``sample`` (the MMBC
        sample's figures), ``bridge`` (symbolic from Python over from C).
    """
    from mmbc_casadi.model import load_model

    params = arm_params(spec)
    model = load_model(spec.name, backend="compiled")
    n, arm = params.dof, spec.key
    folder = work / arm
    folder.mkdir(parents=True, exist_ok=True)
    res: dict[str, Any] = {"arm": arm, "n": n, "source": params.description, "skipped": {}, "methods": {},
                           "reference": "symbolic", "fd_source": "the toolkit's forward_dynamics kernel"}
    methods: dict[str, dict[str, Any]] = res["methods"]
    states = random_states(params)
    sfile = states_file(folder / "states.txt", states)
    pin = pinocchio()
    chain = chain_of(spec, params) if pin is not None else None
    log(f"{arm} (n = {n}): generating and compiling the methods' C")

    # the libraries: the toolkit's kernels (the loader's), F' alone regenerated for its build cost, the MX AD
    prefix = f"lin_{arm}_"
    t0 = time.perf_counter()
    sym = symbolic_functions(params, prefix)
    builds = {"symbolic": generate_library([sym["perturbation_jacobian"]], f"{prefix}symbolic", folder,
                                           time.perf_counter() - t0, opt),
              "fd": generate_library([sym["forward_dynamics"]], f"{prefix}fd", folder, opt=opt)}
    builds["symbolic"].casadi_instructions = sym["perturbation_jacobian"].n_instructions()
    builds["fd"].casadi_instructions = sym["forward_dynamics"].n_instructions()
    builds.update(_mx_libraries(params, prefix, folder, opt))
    lib, sym_prefix = model.kernels.library, model.kernels.manifest.get("symbol_prefix", "")
    kern: dict[str, CompiledKernel] = {"symbolic": model.kernels.fresh("perturbation_jacobian"),
                                       "fd": model.kernels.fresh("forward_dynamics")}
    specs = {"symbolic-c": "call:{}:{}".format(*model.kernels.symbol("perturbation_jacobian"))}
    for family in ("mx-ad", "mx-ad-id"):
        kern[family] = bind(builds[family].library, builds[family].symbol, n)
        specs[f"{family}-c"] = f"call:{builds[family].library}:{builds[family].symbol}"
    specs["fd-c"] = "fd:{}:{}".format(*model.kernels.symbol("forward_dynamics"))
    sample_spec = f"fill:{lib}:{sym_prefix}sample_mmbc_k3"
    pm, pfile = None, sfile
    if chain is None:
        res["skipped"]["pinocchio"] = PIN_MISSING
    else:
        res["pin_source"] = chain.source
        pm = pin_model(chain)
        pdata = pm.createData()
        model_states = np.stack([np.stack(chain.to_model(*s)) for s in states])
        pfile = states_file(folder / "model_states.txt", model_states)
        if pin_built is not None:
            mfile = folder / "pin_model.txt"
            mfile.write_text(model_text(chain, pm))
            specs["pin-cpp"] = f"call:{pin_built.library}:lin_pin_fp:{mfile}"
            kern["pin-cpp"] = bind(pin_built.library, "lin_pin_fp", n, ("q", "qd", "tau"), init=str(mfile))
            builds["pinocchio"] = pin_built
    _zero_friction(kern)

    # accuracy at the random states, against the symbolic F'
    log(f"{arm}: accuracy at {len(states)} random states")

    def evaluate(k: CompiledKernel, pin_coordinates: bool = False) -> np.ndarray:
        out = []
        for s in (model_states if pin_coordinates else states):
            for port, value in zip(("q", "qd", "tau"), s):
                k.inp[port][:] = value
            k()
            fp = np.array(k.out["Fp"])
            out.append(chain.jacobian_from_model(fp) if pin_coordinates else fp)  # type: ignore[union-attr]
        return np.array(out)

    fps = {key: evaluate(kern[key]) for key in ("symbolic", "mx-ad", "mx-ad-id")}
    ref = fps["symbolic"]
    fd_call, fd_fp = fd_python(kern["fd"], n)
    fd_out = []
    for s in states:
        for port, value in zip(("q", "qd", "tau"), s):
            kern["fd"].inp[port][:] = value
        fd_call()
        fd_out.append(fd_fp.copy())
    fps["fd-py"] = np.array(fd_out)
    fps["fd-c"] = c_dump(driver, sfile, specs["fd-c"], n)
    if pm is not None:
        pin_out = []
        for s in model_states:
            dq, dv, _ = pin.computeABADerivatives(pm, pdata, *s)
            pin_out.append(chain.jacobian_from_model(np.block([[np.zeros((n, n)), np.eye(n)], [dq, dv]])))
        fps["pin-py"] = np.array(pin_out)
        if "pin-cpp" in kern:
            fps["pin-cpp-py"] = evaluate(kern["pin-cpp"], pin_coordinates=True)
            fps["pin-cpp"] = np.array([chain.jacobian_from_model(f) for f in
                                       c_dump(driver, pfile, specs["pin-cpp"], n)])
    accuracy = {key: relative_errors(fp, ref) for key, fp in fps.items()}
    for key in ("symbolic", "mx-ad", "mx-ad-id"):
        accuracy[f"{key}-c"] = accuracy[f"{key}-py"] = accuracy.pop(key)

    # time per call from C, all methods in each round
    log(f"{arm}: timing from C ({rounds} rounds)")
    c_sum = summary(c_timings(driver, sfile, {**specs, "sample-c": sample_spec}, rounds, run_s), "symbolic-c")

    # time per call from Python, all methods in each round, at one state
    log(f"{arm}: timing from Python ({rounds} rounds)")
    for key, k in kern.items():
        for port, value in zip(("q", "qd", "tau"), model_states[0] if key == "pin-cpp" else states[0]):
            k.inp[port][:] = value
    py: dict[str, Callable[[], object]] = {f"{key}-py": kern[key] for key in ("symbolic", "mx-ad", "mx-ad-id")}
    py["fd-py"] = fd_call
    if pm is not None:
        qm, vm, tm = (np.ascontiguousarray(x) for x in model_states[0])
        py["pin-py"] = lambda: pin.computeABADerivatives(pm, pdata, qm, vm, tm)
        if "pin-cpp" in kern:
            py["pin-cpp-py"] = kern["pin-cpp"]
    sample = model.kernels.fresh("sample_mmbc_k3")
    for buf in sample.inp.values():
        buf[...] = 0.1  # as bench_kernels.c and the C driver's "fill"
    py["sample-py"] = sample
    py_sum = summary(interleaved(py, rounds, run_s), "symbolic-py")
    res["bridge"] = py_sum["symbolic-py"]["ns"] / c_sum["symbolic-c"]["ns"]  # the Python reference over the C one

    # instructions per call, counted by valgrind
    counts: dict[str, float | None] = {}
    if count_instructions:
        log(f"{arm}: counting instructions with valgrind")
        for key, sp in specs.items():
            counts[key] = valgrind_instructions(driver, pfile if key == "pin-cpp" else sfile, sp)
    for key, row in {**c_sum, **py_sum}.items():
        if key.startswith("sample"):
            continue
        family = METHODS_BY_KEY[key].family
        built = None if key == "pin-py" else builds.get(family)  # pin-py: the wheel's own library, nothing built
        ratio_to_c = row.get("ratio", 1.0) * (res["bridge"] if key.endswith("-py") else 1.0)
        methods[key] = {**row, "ratio_to_symbolic_c": ratio_to_c, "accuracy": accuracy.get(key),
                        "valgrind_instructions": counts.get(key),
                        "casadi_instructions": built.casadi_instructions if built else None,
                        "generate_s": built.generate_s if built else None,
                        "compile_s": built.compile_s if built else None, "cached_build": bool(built and built.cached),
                        "c_bytes": built.c_bytes if built else None, "text_bytes": built.text_bytes if built else None}
    res["sample"] = {"c_ns": c_sum["sample-c"]["ns"], "py_ns": py_sum["sample-py"]["ns"],
                     "symbolic_c_ns": c_sum["symbolic-c"]["ns"]}
    return res


SWEEP_ARM, SWEEP_TIPS = "panda", ("panda_link2", "panda_link3", "panda_link4", "panda_link5", "panda_link6",
                                   "panda_link8")
"""The arm whose first k joints, k = 2..7, give every method's growth on one family of chains: the chain cut at
link k (the payload at its frame's origin), and at the flange ``panda_link8`` for k = 7 (the whole arm)."""

SWEEP_METHODS = ("symbolic-c", "mx-ad-c", "mx-ad-id-c", "pin-cpp", "fd-c")
"""The sweep's methods, all called from C."""


def sweep_specs(arm: str = SWEEP_ARM, tips: tuple[str, ...] = SWEEP_TIPS) -> list[ArmSpec]:
    """The sweep's chains: ``arm`` cut at each of ``tips``."""
    return [ArmSpec(arm, tip, f"{arm} to {tip}") for tip in tips]


def growth_sweep(specs: list[ArmSpec], work: Path, driver: Path, pin_built: Built | None, rounds: int = ROUNDS,
                 run_s: float = RUN_S, count_instructions: bool = True,
                 log: Callable[[str], None] = print) -> dict[str, Any]:
    """Time and instructions per call of :data:`SWEEP_METHODS` on each chain of ``specs`` (:func:`sweep_specs`).

    Each chain's parameters are the toolkit's (:func:`truncated_params`); its F' and forward dynamics are the
    toolkit's expressions (:func:`symbolic_functions`) generated and compiled as the kernels are, its MX AD from
    ``build(params, casadi.MX)``.  Instruction counts (valgrind) do not depend on the load of the machine: the
    exponent fitted to them is the sweep's main result; times are measured too.

    Returns
    -------
    dict
        ``arm``; ``points``: method -> {n: {"ns", "instructions"}}; ``fits``: method -> {"ns", "instructions"};
        ``verdicts``: method -> {"ns", "instructions"} against symbolic-c; ``accuracy``: method -> {n: max rel.
        error against symbolic-c}.
    """
    points: dict[str, dict[int, dict[str, float | None]]] = {m: {} for m in SWEEP_METHODS}
    accuracy: dict[str, dict[int, float]] = {m: {} for m in SWEEP_METHODS if m != "symbolic-c"}
    for spec in specs:
        params = arm_params(spec)
        k = params.dof
        folder = work / f"sweep-{spec.name}-{k}"
        folder.mkdir(parents=True, exist_ok=True)
        log(f"growth sweep, {spec.name} cut at {spec.tip} (n = {k}): generating, compiling, timing")
        prefix = f"lin_{spec.name}{k}_"
        sym = symbolic_functions(params, prefix)
        fp = generate_library([sym["perturbation_jacobian"]], f"{prefix}symbolic", folder)
        fd = generate_library([sym["forward_dynamics"]], f"{prefix}fd", folder)
        states = random_states(params)
        sfile = pfile = states_file(folder / "states.txt", states)
        specs_c = {"symbolic-c": f"call:{fp.library}:{fp.symbol}"}
        for family, built in _mx_libraries(params, prefix, folder).items():
            specs_c[f"{family}-c"] = f"call:{built.library}:{built.symbol}"
        specs_c["fd-c"] = f"fd:{fd.library}:{fd.symbol}"
        chain = chain_of(spec, params) if pin_built is not None and pinocchio() is not None else None
        if chain is not None:
            mfile = folder / "pin_model.txt"
            mfile.write_text(model_text(chain, pin_model(chain)))
            pfile = states_file(folder / "model_states.txt", np.stack([np.stack(chain.to_model(*s)) for s in states]))
            specs_c["pin-cpp"] = f"call:{pin_built.library}:lin_pin_fp:{mfile}"  # type: ignore[union-attr]
        ref = c_dump(driver, sfile, specs_c["symbolic-c"], k)
        for key, sp in specs_c.items():
            if key != "symbolic-c":
                accuracy[key][k] = relative_errors(c_dump(driver, pfile if key == "pin-cpp" else sfile, sp, k),
                                                   ref)["max"]
        times = summary(c_timings(driver, sfile, specs_c, rounds, run_s), None)
        for key, sp in specs_c.items():
            count = valgrind_instructions(driver, pfile if key == "pin-cpp" else sfile, sp) if count_instructions \
                else None
            points[key][k] = {"ns": times[key]["ns"], "instructions": count}
    fits: dict[str, Any] = {}
    for key, pts in points.items():
        fits[key] = {what: fit_growth({k: v[what] for k, v in pts.items() if v.get(what)})
                     for what in ("ns", "instructions")}
    verdicts = {}
    for key, pts in points.items():
        if key != "symbolic-c" and pts:
            verdicts[key] = {what: verdict(
                {"points": {k: v[what] for k, v in points["symbolic-c"].items() if v.get(what)},
                 "fit": fits["symbolic-c"][what]},
                {"points": {k: v[what] for k, v in pts.items() if v.get(what)}, "fit": fits[key][what]})
                for what in ("ns", "instructions")}
    return {"arm": specs[0].name if specs else SWEEP_ARM, "points": points, "fits": fits, "verdicts": verdicts,
            "accuracy": accuracy}


BUILD_ARMS = ("puma560", "panda")
"""The arms of :func:`build_comparison`."""


def build_comparison(work: Path, driver: Path, rounds: int = ROUNDS, run_s: float = RUN_S,
                     count_instructions: bool = True, log: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """How much the builds matter: the toolkit's shipped F' kernel (its library's flags), F' alone regenerated at
    the project's flags and at -O3, and Pinocchio linked to the wheel's library against header-only (when that
    build is in the cache: ``run(pin_mode="header-only")`` makes it), from C, on :data:`BUILD_ARMS`.

    Returns
    -------
    list of dict
        Per arm: ``arm``, ``n``, ``rows`` (label: ns, ratio to the first row, instructions, compile_s).
    """
    from mmbc_casadi.model import load_model

    out = []
    linked, header = build_pinocchio("linked", build=False), build_pinocchio("header-only", build=False)
    for name in BUILD_ARMS:
        spec = ArmSpec(name)
        params = arm_params(spec)
        model = load_model(name, backend="compiled")
        folder = work / f"builds-{name}"
        folder.mkdir(parents=True, exist_ok=True)
        log(f"builds, {name}: the symbolic F' at the project's flags and -O3, Pinocchio linked and header-only")
        prefix = f"lin_{name}_b_"
        specs = {"symbolic-c, the shipped library": "call:{}:{}".format(*model.kernels.symbol("perturbation_jacobian"))}
        compile_s: dict[str, tuple[float | None, bool]] = {next(iter(specs)): (None, False)}
        fp = symbolic_functions(params, prefix)["perturbation_jacobian"]
        for opt in (None, "-O3"):
            b = generate_library([fp], f"{prefix}symbolic{'_O3' if opt else ''}", folder, opt=opt)
            flags = opt or " ".join(f for f in compiler.compiler_flags() if f not in ("-shared", "-fPIC"))
            label = f"symbolic-c, F' alone {flags}"
            specs[label] = f"call:{b.library}:{b.symbol}"
            compile_s[label] = (b.compile_s, False)
        states = random_states(params)
        sfile = pfile = states_file(folder / "states.txt", states)
        if pinocchio() is not None:
            chain = chain_of(spec, params)
            mfile = folder / "pin_model.txt"
            mfile.write_text(model_text(chain, pin_model(chain)))
            pfile = states_file(folder / "model_states.txt", np.stack([np.stack(chain.to_model(*s)) for s in states]))
            for label, b in (("pin-cpp linked to libpinocchio_default", linked),
                             ("pin-cpp header-only -O3", header)):
                if b is not None:
                    specs[label] = f"call:{b.library}:lin_pin_fp:{mfile}"
                    compile_s[label] = (b.compile_s, b.cached)
        first = next(iter(specs))
        times = summary(c_timings(driver, sfile, specs, rounds, run_s), first)
        rows = {}
        for label, sp in specs.items():
            count = (valgrind_instructions(driver, pfile if label.startswith("pin") else sfile, sp)
                     if count_instructions else None)
            rows[label] = {"ns": times[label]["ns"], "ratio": times[label]["ratio"], "instructions": count,
                           "compile_s": compile_s[label][0], "cached_build": compile_s[label][1]}
        out.append({"arm": name, "n": params.dof, "rows": rows,
                    "header_only_missing": header is None and pinocchio() is not None})
    return out


def build_table(comparison: list[dict[str, Any]]) -> str:
    lines = ["| arm | build | time per call (us) | x the first row | instructions per call (valgrind) | compile (s) |",
             "|---|---|---:|---:|---:|---:|"]
    for c in comparison:
        for label, r in c["rows"].items():
            cached = " (cached build)" if r["cached_build"] else ""
            lines.append(f"| {c['arm']} (n = {c['n']}) | {label} | {_us(r['ns'])} | {r['ratio']:.2f} | "
                         f"{_fmt(r['instructions'], '.0f')} | {_fmt(r['compile_s'], '.1f')}{cached} |")
        if c["header_only_missing"]:
            lines.append(f"| {c['arm']} | pin-cpp header-only | not built: run(pin_mode='header-only') builds it "
                         "(minutes) | | | |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------------------
# Growth with n, the crossover, a sample's share

def fit_growth(points: dict[int, float]) -> dict[str, Any] | None:
    """Least-squares fit of t = c n^b in log-log over ``points`` ({n: ns}); None with fewer than two n.

    Returns
    -------
    dict or None
        ``exponent`` b, ``coefficient_ns`` c, the ``n`` fitted, and ``residual`` (the largest |log10| misfit).
    """
    if len(points) < 2:
        return None
    n = np.array(sorted(points), dtype=float)
    t = np.array([points[int(k)] for k in n])
    b, log_c = np.polyfit(np.log(n), np.log(t), 1)
    misfit = np.max(np.abs(np.log10(t) - (log_c + b * np.log(n)) / np.log(10)))
    return {"exponent": float(b), "coefficient_ns": float(np.exp(log_c)), "n": [int(k) for k in n],
            "residual": float(misfit)}


def crossover(a: dict[str, Any] | None, b: dict[str, Any] | None) -> float | None:
    """The n at which fit ``a`` overtakes fit ``b`` (where c_a n^b_a = c_b n^b_b), or None (parallel, no fits)."""
    if a is None or b is None or abs(a["exponent"] - b["exponent"]) < 1e-9:
        return None
    n = (b["coefficient_ns"] / a["coefficient_ns"]) ** (1.0 / (a["exponent"] - b["exponent"]))
    return float(n) if n > 0 else None


def verdict(ref: dict[str, Any], other: dict[str, Any]) -> str:
    """Where ``other`` (points and fit) is faster than ``ref``, in words: measured within the n measured, else
    extrapolated along both fits (the fits named by their exponents)."""
    pts_r, pts_o = ref["points"], other["points"]
    common = sorted(set(pts_r) & set(pts_o))
    if not common:
        return "n/a (no common n)"
    faster = [n for n in common if pts_o[n] < pts_r[n]]
    measured = ("faster at every n measured" if len(faster) == len(common) else
                f"faster at n = {', '.join(map(str, faster))}" if faster else "slower at every n measured")
    fr, fo = ref["fit"], other["fit"]
    if fr is None or fo is None:
        return measured + " (one n: no fit)"
    n_star = crossover(fr, fo)
    slope = f"n^{fo['exponent']:.2f} against n^{fr['exponent']:.2f}"
    if n_star is None:
        return f"{measured}; fits parallel ({slope})"
    if fo["exponent"] < fr["exponent"]:
        where = "measured" if n_star <= max(common) else "extrapolated"
        if n_star > MAX_CROSSOVER_N:
            return f"{measured}; not faster below n = {MAX_CROSSOVER_N} by the fits ({slope})"
        return f"{measured}; faster above n = {n_star:.1f} ({where}, {slope})" if n_star > 1 else \
            f"{measured}; faster at every n >= 1 by the fits ({slope})"
    return (f"{measured}; never faster above the n measured: it grows faster ({slope})" if n_star < min(common)
            else f"{measured}; faster only below n = {n_star:.1f} ({slope})")


def growth(arms: list[dict[str, Any]]) -> dict[str, Any]:
    """Every method's fit over the arms measured, and a verdict against the symbolic F' called from the same
    language."""
    fits: dict[str, Any] = {}
    for m in METHODS:
        pts = {a["n"]: a["methods"][m.key]["ns"] for a in arms if m.key in a.get("methods", {})}
        fits[m.key] = {"points": pts, "fit": fit_growth(pts)}
    symbolic = {"C": "symbolic-c", "Python": "symbolic-py"}
    for m in METHODS:
        ref = symbolic["Python" if m.caller == "Python" else "C"]
        if m.key != ref and fits[m.key]["points"]:
            fits[m.key]["against"] = ref
            fits[m.key]["crossover_n"] = crossover(fits[ref]["fit"], fits[m.key]["fit"])
            fits[m.key]["verdict"] = verdict(fits[ref], fits[m.key])
    return fits


def sample_share(arm: dict[str, Any]) -> list[dict[str, Any]]:
    """The whole MMBC sample (``sample_mmbc_k3``: measurement, the K = 3 bank, eq. 18, the plant) with each method
    supplying F', estimated by substitution: the sample's time less the symbolic F' kernel's, plus the method's.

    From C for the methods called from C or C++; for those called from Python, the sample kernel as the fused
    engine calls it from Python.  The substitution assumes that the F' inside the sample costs what the kernel
    alone does (inside, it shares M^-1 with G: its saving is if anything smaller).
    """
    s = arm.get("sample")
    if not s:
        return []
    rows = []
    for key, m in arm["methods"].items():
        caller = METHODS_BY_KEY[key].caller
        base = s["py_ns"] if caller == "Python" else s["c_ns"]
        total = base - s["symbolic_c_ns"] + m["ns"]
        rows.append({"method": key, "fp_ns": m["ns"], "sample_ns": total, "share": m["ns"] / total,
                     "sample_ratio": total / (s["py_ns"] if caller == "Python" else s["c_ns"])})
    return rows


# ---------------------------------------------------------------------------------------------------------------
# Tables, figure, the command

def _fmt(x: float | None, spec: str = ".2f", none: str = "n/a") -> str:
    return none if x is None else format(x, spec)


def _us(ns: float | None) -> str:
    if ns is None:
        return "n/a"
    us = ns / 1e3
    return f"{us:.3f}" if us < 1 else f"{us:.2f}" if us < 100 else f"{us:.0f}"


def arm_table(arm: dict[str, Any]) -> str:
    """One arm's methods as a markdown table."""
    pin_source = f"; Pinocchio's model from {arm['pin_source']}" if "pin_source" in arm else ""
    lines = [f"**{arm['arm']}** (n = {arm['n']}, {arm['source']}; accuracy and times against the toolkit's "
             f"symbolic F' (symbolic-c); F' by differences of {arm['fd_source']}{pin_source}; generate and compile: "
             "each method's F' alone)", "",
             "| method | time per call (us) | IQR (us) | x reference from C | max rel. error | instructions per call "
             "(valgrind) | CasADi instructions | C source (kB) | machine code (kB) | generate (s) | compile (s) |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for key, m in arm["methods"].items():
        casadi = _fmt(m["casadi_instructions"], "d")
        if key.startswith("mx-ad"):
            casadi += " (MX)"
        compile_s = _fmt(m["compile_s"], ".1f") + (" (cached build)" if m["cached_build"] else "")
        acc = _fmt(m["accuracy"]["max"], ".1e") if m["accuracy"] else "n/a"
        acc = "(reference)" if key.split("-")[0] == arm["reference"] else acc
        lines.append(
            f"| {key}: {METHODS_BY_KEY[key].label} | {_us(m['ns'])} | {_us(m['iqr_ns'])} | "
            f"{m['ratio_to_symbolic_c']:.2f} | {acc} | {_fmt(m['valgrind_instructions'], '.0f')} | "
            f"{casadi} | {_fmt(m['c_bytes'] and m['c_bytes'] / 1e3, '.1f')} | "
            f"{_fmt(m['text_bytes'] and m['text_bytes'] / 1e3, '.1f')} | {_fmt(m['generate_s'], '.2f')} | "
            f"{compile_s} |")
    return "\n".join(lines)


def growth_table(fits: dict[str, Any], ns: list[int]) -> str:
    """Time per call against n, each method's exponent and its verdict against the symbolic F'."""
    head = " | ".join(f"n = {n} (us)" for n in ns)
    lines = [f"| method | {head} | fitted exponent b (t ~ n^b) | against the symbolic F' from the same language |",
             "|---|" + "---:|" * (len(ns) + 1) + "---|"]
    for m in METHODS:
        f = fits[m.key]
        if not f["points"]:
            continue
        cells = " | ".join(_us(f["points"].get(n)) for n in ns)
        fit = f["fit"]
        b = f"{fit['exponent']:.2f} (n = {', '.join(map(str, fit['n']))})" if fit else "one n only"
        against = f"{f['against']}: {f['verdict']}" if "against" in f else "(reference)"
        lines.append(f"| {m.key} | {cells} | {b} | {against} |")
    return "\n".join(lines)


def sample_table(arm: dict[str, Any]) -> str:
    rows = sample_share(arm)
    lines = ["| F' supplied by | F' (us) | one MMBC sample, K = 3 (us) | F' share of the sample "
             "| sample / the toolkit's |", "|---|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['method']} | {_us(r['fp_ns'])} | {_us(r['sample_ns'])} | {100 * r['share']:.0f} % | "
                     f"{r['sample_ratio']:.2f} |")
    return "\n".join(lines)


def _log_axes(ax: Any, ns: list[int], xlabel: str, ylabel: str) -> None:
    from matplotlib.ticker import FixedLocator, NullFormatter, NullLocator, ScalarFormatter

    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.xaxis.set_major_locator(FixedLocator(ns))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, which="major", alpha=0.35)
    ax.grid(True, which="minor", alpha=0.12)


def _fit_line(ax: Any, fit: dict[str, Any], grid: np.ndarray, scale: float, style: dict[str, Any]) -> None:
    ax.plot(grid, fit["coefficient_ns"] * grid ** fit["exponent"] / scale, color=style.get("color"),
            linestyle=style.get("linestyle", "-"), linewidth=1.0, alpha=0.8)


def figure(arms: list[dict[str, Any]], fits: dict[str, Any], sweep: dict[str, Any] | None, path: Path,
           machine: str) -> Path:
    """Time per F' against n on the arms, called from C/C++ (left) and from Python (middle), log-log, one style per
    method of :data:`METHODS` (its points joined; the exponent fitted over the arms in the legend), bars from the
    first to the third quartile; right: machine instructions per F' (valgrind) on the sweep's sub-chains, thin lines
    their fits."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with_sweep = bool(sweep and "points" in sweep and any(v for v in sweep["points"].values()))
    cols = 3 if with_sweep else 2
    fig, grid_axes = plt.subplots(2, cols, figsize=(6 * cols, 7.4), squeeze=False,
                                  gridspec_kw={"height_ratios": [3.2, 1.25]})
    axes, legend_axes = grid_axes[:1], grid_axes[1]
    for la in legend_axes:
        la.axis("off")
    ns = sorted({a["n"] for a in arms})
    for ax, callers, title in ((axes[0][0], ("C", "C++"), "called from C / C++"),
                               (axes[0][1], ("Python",), "called from Python")):
        for m in METHODS:
            f = fits[m.key]
            if m.caller not in callers or not f["points"]:
                continue
            n = sorted(f["points"])
            rows = [next(a["methods"][m.key] for a in arms if a["n"] == k) for k in n]
            t = np.array([r["ns"] for r in rows]) / 1e3
            q1 = np.array([r.get("q1_ns", r["ns"]) for r in rows]) / 1e3
            q3 = np.array([r.get("q3_ns", r["ns"]) for r in rows]) / 1e3
            fit = f["fit"]
            label = f"{m.short} [{m.key}]" + (f", n^{fit['exponent']:.1f}" if fit else "")
            ax.errorbar(n, t, yerr=[t - q1, q3 - t], capsize=2, linewidth=1.2, label=label, **m.style)
        _log_axes(ax, ns, "joints n (log scale): " + ", ".join(f"{a['arm']} {a['n']}" for a in arms),
                  "time per F' (µs, log scale)")
        ax.set_title(f"the three arms, {title}\n(CPU time per call, median over rounds; bars: quartiles)", fontsize=10)
        la = legend_axes[0 if "C" in callers else 1]
        la.legend(*ax.get_legend_handles_labels(), fontsize=8, loc="upper center",
                  title="method [key], exponent b fitted over the arms (t ~ n^b)", title_fontsize=8.5)
    lo = min(a.get_ylim()[0] for a in axes[0][:2])
    hi = max(a.get_ylim()[1] for a in axes[0][:2])
    for a in axes[0][:2]:
        a.set_ylim(lo, hi)
    if with_sweep:
        ax2 = axes[0][2]
        points = {key: {int(k): v for k, v in pts.items()} for key, pts in sweep["points"].items()}  # type: ignore
        ks = sorted({k for pts in points.values() for k in pts})
        grid = np.geomspace(min(ks) * 0.92, max(ks) * 1.08, 50)
        for key, pts in points.items():
            k = [x for x in sorted(pts) if pts[x].get("instructions")]
            if not k:
                continue
            m = METHODS_BY_KEY[key]
            fit = sweep["fits"][key]["instructions"]  # type: ignore[index]
            label = f"{m.short} [{key}]" + (f", n^{fit['exponent']:.1f}" if fit else "")
            style = {k_: v for k_, v in m.style.items() if k_ != "linestyle"}
            ax2.plot(k, [pts[x]["instructions"] / 1e3 for x in k], linestyle="none", label=label, **style)
            if fit:
                _fit_line(ax2, fit, grid, 1e3, m.style)
        _log_axes(ax2, ks, f"joints n: the {sweep['arm']} cut after joint n (log scale)",  # type: ignore[index]
                  "machine instructions per F' (thousands, valgrind, log scale)")
        ax2.set_title("growth on one arm, called from C / C++\n(instructions per call; lines: fits t ~ n^b)",
                      fontsize=10)
        legend_axes[2].legend(*ax2.get_legend_handles_labels(), fontsize=8, loc="upper center",
                              title="method [key], exponent b fitted over n = 2..7", title_fontsize=8.5)
    fig.suptitle(f"Cost of one F' = d[qd; qdd]/d[q; qd] (fixed tau) against the number of joints n\n{machine}",
                 fontsize=10.5)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    write_atomic(path, buf.getvalue())
    return path


def sweep_table(sweep: dict[str, Any]) -> str:
    """The sweep: instructions and time per call against k, with both fits."""
    ks = sorted({k for pts in sweep["points"].values() for k in pts})
    head = " | ".join(f"n = {k}" for k in ks)
    lines = [f"| method | {head} | exponent (instructions) | exponent (time) |", "|---|" + "---:|" * (len(ks) + 2)]
    for key, pts in sweep["points"].items():
        if not pts:
            continue
        cells = " | ".join((f"{pts[k]['instructions'] / 1e3:.1f}k / {_us(pts[k]['ns'])} us"
                            if pts[k].get("instructions") else f"{_us(pts[k]['ns'])} us") if k in pts else "n/a"
                           for k in ks)
        fi, ft = sweep["fits"][key]["instructions"], sweep["fits"][key]["ns"]
        lines.append(f"| {key} | {cells} | {_fmt(fi and fi['exponent'])} | {_fmt(ft and ft['exponent'])} |")
    lines.append("")
    for key, v in sweep.get("verdicts", {}).items():
        lines.append(f"- {key} against symbolic-c: in instructions, {v['instructions']}; in time, {v['ns']}.")
    return "\n".join(lines)


def run(as_json: Path | None = None, figure_path: Path | None = None, rounds: int = ROUNDS, run_s: float = RUN_S,
        arms: tuple[str, ...] | None = None, count_instructions: bool = True, pin_mode: str = "linked",
        sweep: bool = True, compare_builds: bool = True) -> int:
    """``mmbc bench linearization``: measure every method on every arm, print the tables.

    Parameters
    ----------
    as_json : Path, optional
        Also write every figure here.
    figure_path : Path, optional
        Write the time-against-n figure here (PNG).
    rounds, run_s : int, float
        Timing rounds, and about how long each method runs in each.
    arms : tuple of str, optional
        Only these arms of :data:`ARMS`.
    count_instructions : bool
        Count instructions with valgrind, where it is installed.
    pin_mode : {"linked", "header-only"}
        How the Pinocchio C++ wrapper is built (:func:`build_pinocchio`).
    sweep : bool
        Also measure the growth on the first k joints of :data:`SWEEP_ARM` (:func:`growth_sweep`).
    compare_builds : bool
        Also compare flags and Pinocchio builds (:func:`build_comparison`).

    Returns
    -------
    int
        0.
    """
    from mmbc_casadi.studies.bench import machine_info

    info = machine_info()
    pin = pinocchio()
    machine = (f"{info['cpu']}, {info['cores']} cores; CasADi {info['casadi']} C: {info['compiler']} "
               f"{' '.join(f for f in info['cflags'].split() if f not in ('-fPIC', '-shared'))}; Pinocchio "
               f"{pin.__version__ if pin is not None else 'absent'} ({pin_mode}, C++ {PIN_CXXFLAGS[0]})")
    print(f"machine: {machine}", flush=True)
    if pin is None:
        print(PIN_MISSING, flush=True)
    results: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="mmbc-linearization-") as tmp:
        work = Path(tmp)
        driver = build_driver(work)
        pin_built = None
        if pin is not None:
            try:
                pin_built = build_pinocchio(pin_mode)
            except (RuntimeError, compiler.CompileError) as exc:
                print(f"Pinocchio from C++ skipped: {exc}", flush=True)
        for spec in ARMS:
            if arms is not None and spec.name not in arms:
                continue
            results.append(measure_arm(spec, work, driver, pin_built, rounds, run_s, count_instructions))
        sweep = (growth_sweep(sweep_specs(), work, driver, pin_built, rounds, run_s, count_instructions)
                 if sweep else None)
        builds = build_comparison(work, driver, rounds, run_s, count_instructions) if compare_builds else []
    measured = [a for a in results if "methods" in a]
    fits = growth(measured)
    ns = [a["n"] for a in measured]
    print()
    for a in results:
        for what, why in a["skipped"].items():
            print(f"{a['arm']}: {what} skipped: {why}")
    for a in measured:
        print("\n" + arm_table(a))
    print("\nTime per call against n, and each method's growth (fits over the arms measured):\n")
    print(growth_table(fits, ns))
    if sweep is not None:
        print(f"\nGrowth on one arm, the {sweep['arm']}'s first n joints: instructions (valgrind) / time per call from "
              "C, and the exponents fitted to each:\n")
        print(sweep_table(sweep))
    if builds:
        print("\nHow much the builds matter (from C, all in one run per arm):\n")
        print(build_table(builds))
    for a in measured:
        if a.get("sample"):
            print(f"\nOne MMBC sample on the {a['arm']} with each method supplying F' (by substitution, see "
                  "sample_share):\n")
            print(sample_table(a))
    out = {"machine": info, "pinocchio": pin.__version__ if pin is not None else None, "pin_mode": pin_mode,
           "rounds": rounds, "run_s": run_s, "payload_kg": PAYLOAD_KG, "arms": results, "growth": fits,
           "samples": {a["arm"]: sample_share(a) for a in measured if a.get("sample")}, "sweep": sweep,
           "builds": builds}
    if figure_path is not None:
        figure(measured, fits, sweep, figure_path, machine)
        print(f"\nwrote {figure_path}")
    if as_json is not None:
        write_atomic(as_json, (json.dumps(out, indent=2, default=str) + "\n").encode())
        print(f"wrote {as_json}")
    return 0
