"""The symbolic model against Pinocchio: M, g, C(q, qdot) qdot, inverse and forward dynamics, and F'.

The oracle (``helpers/pinocchio_arms.py``) reads example-robot-data's URDFs with Pinocchio's own parser,
takes each shipped arm's rotor inertia from its sidecar TOML as Pinocchio's armature and adds the
payload as a point mass at the tip frame (offset in the tip frame).  The toolkit's side is
``build(load_params(arm))``; friction is switched off (``friction_scale = 0``).  Everything must agree
within 1e-9 relative at seeded random states, with and without a payload, and with a payload offset
from a copy of the sidecar.  Joint angles are the URDF's own, in chain order root -> tip (Pinocchio's).
If the symbolic arm keeps the PUMA's ``payload_offset`` symbol, it is read as a shift of the payload
along z of the tip frame and compared at random values too.

The first tests check the oracle itself (they run whenever pin and example-robot-data are installed):
its mass matrix is SPD, its algorithms agree with each other and with finite differences, the payload
point mass equals a tiny extra URDF link, the chain is the sidecar's joints, and the vendored URDFs are
example-robot-data's.  The PUMA-560 is compared too, built in Pinocchio from its DH file.
"""

from __future__ import annotations

import math
import shutil
import warnings
from importlib import resources

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")
ca = pytest.importorskip("casadi")

from helpers import pinocchio_arms as pa  # noqa: E402  (after the importorskip)

from mmbc_casadi.arm.params import load_params  # noqa: E402
from mmbc_casadi.arm.symbolic import build  # noqa: E402

ARMS = ("ur5", "panda")
RTOL = 1e-9
N_STATES = 8
PAYLOAD_OFFSET_M = (0.012, -0.023, 0.047)  # for the offset case: in the tip frame


def _close(actual, expected, what: str, rtol: float = RTOL) -> None:
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    scale = max(1.0, float(np.max(np.abs(expected))))
    err = float(np.max(np.abs(actual - expected)))
    assert err <= rtol * scale, f"{what}: max difference {err:.3e} (scale {scale:.3g}, rtol {rtol:g})"


@pytest.fixture(scope="module", params=ARMS)
def arm(request) -> str:
    try:
        pa.example_robot_data_urdf(request.param)
    except LookupError as exc:
        pytest.skip(str(exc))
    return request.param


def _states(model: pin.Model, rng: np.random.Generator, n: int = N_STATES) -> list[dict]:
    """Random (q, qd, qdd) within the URDF's position and velocity limits."""
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    vmax = np.where(model.velocityLimit > 0, model.velocityLimit, 2.0)
    return [{"q": rng.uniform(lo, hi), "qd": rng.uniform(-vmax, vmax), "qdd": rng.uniform(-5.0, 5.0, model.nv)}
            for _ in range(n)]


# --------------------------------------------------------------------------------- the oracle on its own


def test_chain_is_the_sidecars_joints(arm):
    """The moving joints root -> tip, in order, are the sidecar's [joints.*] tables, all revolute."""
    oracle = pa.shipped_arm(arm)
    assert oracle.joint_names == list(pa.sidecar(arm)["joints"])
    assert all(oracle.model.joints[j].shortname().startswith("JointModelR") for j in range(1, oracle.model.njoints))


def test_vendored_urdf_is_example_robot_datas(arm):
    """mmbc_casadi/arm/data's copy builds the same Pinocchio model as the installed example-robot-data's."""
    ours, theirs = (pin.buildModelFromUrdf(str(p)) for p in (pa.vendored_urdf(arm), pa.example_robot_data_urdf(arm)))
    assert list(ours.names) == list(theirs.names)
    for j in range(ours.njoints):
        assert ours.inertias[j].isApprox(theirs.inertias[j], 1e-14), ours.names[j]
        assert ours.jointPlacements[j].isApprox(theirs.jointPlacements[j], 1e-14), ours.names[j]
    for attr in ("lowerPositionLimit", "upperPositionLimit", "velocityLimit", "effortLimit", "damping", "friction"):
        np.testing.assert_array_equal(getattr(ours, attr), getattr(theirs, attr), err_msg=attr)


@pytest.mark.parametrize("payload_kg", [0.0, 2.5])
def test_oracle_is_self_consistent(arm, payload_kg):
    """M symmetric positive definite; rnea(q, 0, 0) = g; aba inverts rnea; F' against central differences."""
    oracle = pa.shipped_arm(arm, payload_kg)
    rng = np.random.default_rng(7)
    for s in _states(oracle.model, rng, 4):
        q, qd, qdd = s["q"], s["qd"], s["qdd"]
        m = oracle.mass_matrix(q)
        np.testing.assert_array_equal(m, m.T)
        assert np.linalg.eigvalsh(m).min() > 0
        _close(oracle.rnea(q, 0 * qd, 0 * qd), oracle.gravity(q), "rnea(q, 0, 0) vs gravity")
        tau = oracle.rnea(q, qd, qdd)
        _close(m @ qdd + oracle.coriolis(q, qd) + oracle.gravity(q), tau, "M qdd + C qd + g vs rnea")
        _close(oracle.aba(q, qd, tau), qdd, "aba(rnea)")
        f = oracle.state_jacobian(q, qd, tau)
        x, eps = np.concatenate([q, qd]), 1e-6

        def rhs(x, q=q, tau=tau):
            n = len(q)
            return np.concatenate([x[n:], oracle.aba(x[:n], x[n:], tau)])

        fd = np.column_stack([(rhs(x + eps * e) - rhs(x - eps * e)) / (2 * eps) for e in np.eye(len(x))])
        _close(f, fd, "F' vs central differences", rtol=1e-6)


def test_payload_point_mass_is_a_tiny_link(arm):
    """The payload appended to the tip joint's inertia equals a zero-inertia URDF link fixed at the offset."""
    tip = pa.sidecar(arm)["tip"]
    text = pa.chain_urdf(pa.example_robot_data_urdf(arm).read_text("utf-8"), tip)
    for mass, offset in ((3.0, (0.0, 0.0, 0.0)), (1.7, PAYLOAD_OFFSET_M)):
        ours = pa.shipped_arm(arm, mass, offset)
        link = pa.PinArm(pin.buildModelFromXML(pa.with_payload_link(text, tip, mass, offset)), tip)
        link.model.armature[:] = ours.model.armature
        for j in range(ours.model.njoints):
            assert ours.model.inertias[j].isApprox(link.model.inertias[j], 1e-12), (mass, offset, ours.model.names[j])
        q = pin.randomConfiguration(ours.model)
        _close(ours.mass_matrix(q), link.mass_matrix(q), "M with payload")
        _close(ours.gravity(q), link.gravity(q), "g with payload")


def test_bodies_beyond_the_tip_are_left_out(arm):
    """Dropping the subtree below the tip keeps the tip's kinematics and removes exactly that subtree's mass."""
    full = pin.buildModelFromUrdf(str(pa.example_robot_data_urdf(arm)))
    dropped, locked = pa.shipped_arm(arm, beyond_tip="drop"), pa.shipped_arm(arm, beyond_tip="lock")
    assert dropped.joint_names == locked.joint_names
    moving = sum(dropped.model.inertias[j].mass for j in range(1, dropped.model.njoints))
    beyond = {"ur5": 0.0, "panda": 0.73 + 2 * 0.015}[arm]  # panda_hand and the two fingers [urdf]
    assert math.isclose(sum(locked.model.inertias[j].mass for j in range(1, locked.model.njoints)), moving + beyond)
    q = pin.randomConfiguration(dropped.model)
    q_full = pin.neutral(full)
    q_full[: dropped.model.nq] = q  # the chain's joints come first in both models
    data = full.createData()
    pin.framesForwardKinematics(full, data, q_full)
    assert dropped.tip_placement(q).isApprox(data.oMf[full.getFrameId(dropped.tip)], 1e-12)


# ------------------------------------------------------------------------------------- the toolkit's model


def _toolkit_function(sym) -> ca.Function:
    """One casadi Function of the symbolic arm: M, g, C qdot, inverse dynamics, forward dynamics, F'."""
    inputs = {k: getattr(sym, k) for k in ("q", "qd", "qdd", "tau", "payload", "friction_scale")}
    if hasattr(sym, "payload_offset"):  # the PUMA's: the payload moved along z of its link's frame
        inputs["payload_offset"] = sym.payload_offset
    fd = sym.forward_dynamics()
    fprime = ca.jacobian(ca.vertcat(sym.qd, fd), ca.vertcat(sym.q, sym.qd))
    outputs = {"M": sym.mass_matrix, "g": sym.gravity, "c": sym.coriolis, "id": sym.inverse_dynamics(),
               "fd": fd, "fprime": fprime}
    return ca.Function("toolkit", list(inputs.values()), list(outputs.values()), list(inputs), list(outputs))


def _evaluate(f: ca.Function, **values) -> dict[str, np.ndarray]:
    args = {k: v for k, v in values.items() if k in f.name_in()}
    return {k: np.array(v.full()).squeeze() for k, v in f(**args).items()}


def _compare(f: ca.Function, oracle: pa.PinArm, s: dict, payload: float, payload_offset: float, what: str) -> None:
    q, qd, qdd = s["q"], s["qd"], s["qdd"]
    tau = oracle.rnea(q, qd, qdd)
    out = _evaluate(f, q=q, qd=qd, qdd=qdd, tau=tau, payload=payload, friction_scale=0.0,
                    payload_offset=payload_offset)
    _close(out["M"], oracle.mass_matrix(q), f"{what}: M")
    _close(out["g"], oracle.gravity(q), f"{what}: gravity")
    _close(out["c"], oracle.coriolis(q, qd), f"{what}: C qdot")
    _close(out["id"], tau, f"{what}: inverse dynamics")
    _close(out["fd"], oracle.aba(q, qd, tau), f"{what}: forward dynamics")
    _close(out["fprime"], oracle.state_jacobian(q, qd, tau), f"{what}: F'")


@pytest.fixture(scope="module")
def toolkit(arm) -> ca.Function:
    return _toolkit_function(build(load_params(arm)))


@pytest.mark.parametrize("case", ["no payload", "payload"])
def test_matches_pinocchio(arm, toolkit, case):
    rng = np.random.default_rng({"ur5": 11, "panda": 12}[arm])
    max_kg = float(pa.sidecar(arm)["payload"]["max_kg"])
    states = _states(pa.shipped_arm(arm).model, rng)
    offset_z = 0.0
    for i, s in enumerate(states):
        payload = 0.0 if case == "no payload" else float(rng.uniform(0.2, 1.0) * max_kg)
        if "payload_offset" in toolkit.name_in() and case == "payload":
            offset_z = float(rng.uniform(-0.05, 0.1))
        offset = np.add(pa.sidecar(arm)["payload"]["offset_m"], [0.0, 0.0, offset_z])
        oracle = pa.shipped_arm(arm, payload, offset)
        _compare(toolkit, oracle, s, payload, offset_z, f"{arm} state {i}, payload {payload:.3g} kg")


def test_matches_pinocchio_with_a_payload_offset(arm, tmp_path):
    """The sidecar's payload.offset_m, in the tip frame: a copy of the sidecar with a non-zero offset."""
    side = pa.sidecar(arm)
    text = resources.files("mmbc_casadi.arm.data").joinpath(f"{arm}.toml").read_text("utf-8")
    default = "offset_m = [0.0, 0.0, 0.0]"
    assert text.count(default) == 1
    (tmp_path / f"{arm}.toml").write_text(text.replace(default, f"offset_m = {list(PAYLOAD_OFFSET_M)}"), "utf-8")
    shutil.copy(pa.vendored_urdf(arm), tmp_path / side["urdf"])
    f = _toolkit_function(build(load_params(tmp_path / f"{arm}.toml")))
    rng = np.random.default_rng(13)
    for i, s in enumerate(_states(pa.shipped_arm(arm).model, rng, 4)):
        payload = float(rng.uniform(0.2, 1.0) * side["payload"]["max_kg"])
        _compare(f, pa.shipped_arm(arm, payload, PAYLOAD_OFFSET_M), s, payload, 0.0,
                 f"{arm} state {i}, payload {payload:.3g} kg at {PAYLOAD_OFFSET_M}")


# ---------------------------------------------------------------------- tips behind fixed links with mass

# example-robot-data's URDF, the tip, and the fixed links with mass on the way (merged into the moving body before)
MASSIVE_TIPS = [
    ("panda_description/urdf/panda.urdf", "panda_hand"),  # panda_joint8, panda_hand_joint: the hand's 0.73 kg
    ("z1_description/urdf/z1.urdf", "gripperMover"),  # gripperStator's 0.53 kg, fixed between joint6 and jointGripper
]


@pytest.mark.parametrize(("urdf", "tip"), MASSIVE_TIPS, ids=[tip for _, tip in MASSIVE_TIPS])
@pytest.mark.parametrize("payload", [0.0, 1.3])
def test_fixed_links_with_mass_are_merged_as_in_pinocchio(urdf, tip, payload):
    """A fixed link's inertial, inside the chain or between the last moving joint and the tip, is the moving body's
    before it: M, g, C qd, the dynamics and F' agree with Pinocchio on the URDF pruned below the tip."""
    try:
        path = pa.example_robot_data_file(urdf)
    except LookupError as exc:
        pytest.skip(str(exc))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no sidecar: the encoder default; the Panda's fingers below the hand
        f = _toolkit_function(build(load_params(path, tip=tip)))
    oracle = pa.urdf_arm(path, tip, payload_kg=payload)
    for i, s in enumerate(_states(oracle.model, np.random.default_rng(15), 4)):
        _compare(f, oracle, s, payload, 0.0, f"{path.name} at {tip}, state {i}, payload {payload:g} kg")


# ------------------------------------------------------------------------------------------------ PUMA-560


@pytest.fixture(scope="module")
def puma_function() -> ca.Function:
    return _toolkit_function(build(load_params("puma560")))


@pytest.mark.parametrize("case", ["no payload", "payload"])
def test_puma_matches_pinocchio(puma_function, case):
    """The PUMA-560 (paper angles) against Pinocchio built from the same DH file (DH angles)."""
    params = load_params("puma560")
    rng = np.random.default_rng(14)
    lim = params.joint_limits
    sign = pa.puma_arm().sign
    s2 = np.concatenate([sign, sign])
    for i in range(N_STATES):
        q, qd, qdd = rng.uniform(lim[:, 0], lim[:, 1]), rng.uniform(-2.5, 2.5, 3), rng.uniform(-5, 5, 3)
        payload = 0.0 if case == "no payload" else float(rng.uniform(0.5, params.payload_max_kg))
        offset_z = 0.0 if case == "no payload" else float(rng.uniform(-0.05, 0.1))
        oracle = pa.puma_arm(payload, offset_z)
        qh, qdh, qddh = oracle.to_dh(q, qd, qdd)
        tau_h = oracle.rnea(qh, qdh, qddh)
        out = _evaluate(puma_function, q=q, qd=qd, qdd=qdd, tau=sign * tau_h, payload=payload, friction_scale=0.0,
                        payload_offset=offset_z)
        what = f"puma560 state {i}, payload {payload:.3g} kg"
        _close(out["M"], sign[:, None] * oracle.mass_matrix(qh) * sign[None, :], f"{what}: M")
        _close(out["g"], sign * oracle.gravity(qh), f"{what}: gravity")
        _close(out["c"], sign * oracle.coriolis(qh, qdh), f"{what}: C qdot")
        _close(out["id"], sign * tau_h, f"{what}: inverse dynamics")
        _close(out["fd"], sign * oracle.aba(qh, qdh, tau_h), f"{what}: forward dynamics")
        _close(out["fprime"], s2[:, None] * oracle.state_jacobian(qh, qdh, tau_h) * s2[None, :], f"{what}: F'")
