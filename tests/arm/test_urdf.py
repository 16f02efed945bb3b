"""URDF arms: a small chain built by hand, the conventions (fixed joints merged, beyond the tip left out,
the payload at the tip), and a one-line error naming the element for each kind of bad input."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
import pytest

from mmbc_casadi.arm.params import OriginPlacement, load_params
from mmbc_casadi.arm.symbolic import build
from mmbc_casadi.errors import ValidationError

INERTIA = '<inertia ixx="0.02" iyy="0.02" izz="0.01" ixy="0" ixz="0" iyz="0"/>'


def _link(name: str, mass: float | None = 1.0, inertia: str = INERTIA, com: str = "0 0 0.1") -> str:
    if mass is None:
        return f'<link name="{name}"/>'
    return (f'<link name="{name}"><inertial><origin xyz="{com}" rpy="0 0 0"/><mass value="{mass}"/>{inertia}'
            f"</inertial></link>")


def _joint(name: str, parent: str, child: str, kind: str = "revolute", xyz: str = "0 0 0.3", rpy: str = "0 0 0",
           axis: str = "0 1 0") -> str:
    limit = '<limit lower="-3" upper="3" effort="50" velocity="2"/>' if kind in ("revolute", "prismatic") else ""
    ax = f'<axis xyz="{axis}"/>' if kind != "fixed" else ""
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/>{ax}{limit}<dynamics damping="0.1" friction="0.2"/></joint>')


def _two_link(extra: str = "", links: str | None = None, joints: str | None = None) -> str:
    links = links if links is not None else (_link("base") + _link("l1") + _link("l2") + _link("tool", None)
                                             + _link("hand", 0.5))
    joints = joints if joints is not None else (
        _joint("j1", "base", "l1", axis="0 0 1") + _joint("j2", "l1", "l2", rpy="1.5707963267948966 0 0")
        + _joint("tool_joint", "l2", "tool", "fixed", xyz="0 0 0.2") + _joint("hand_joint", "tool", "hand", "fixed"))
    return f'<?xml version="1.0"?><robot name="two-link">{links}{joints}{extra}</robot>'


def _write(tmp_path, text: str, sidecar: str | None = None):
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    if sidecar is not None:
        (tmp_path / "arm.toml").write_text(sidecar)
    return path


SIDECAR = ('name = "two_link"\ntip = "tool"\n[payload]\nmax_kg = 4.0\n'
           '[joints.j1]\nencoder_counts_per_deg = 100.0\nrotor_inertia_kg_m2 = 0.05\n'
           '[joints.j2]\nencoder_counts_per_deg = 100.0\n')


def test_a_hand_built_chain_is_read_as_the_conventions_say(tmp_path):
    with pytest.warns(UserWarning, match=r"hand \(0.5 kg\) is below the tip 'tool' and left out"):
        params = load_params(_write(tmp_path, _two_link(), SIDECAR))
    assert params.name == "two_link" and params.dof == 2 and [j.name for j in params.joints] == ["j1", "j2"]
    j1, j2 = params.joints
    assert isinstance(j2.placement, OriginPlacement) and j2.placement.translation == (0.0, 0.0, 0.3)
    assert j2.placement.rotation == ((1.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0))  # pi/2 about x, snapped
    assert j1.mass_kg == 1.0 and j1.reflected_inertia == 0.05 and j2.reflected_inertia == 0.0
    assert j1.viscous_link == 0.1 and j1.coulomb_link == (0.2, -0.2)  # the URDF's <dynamics>
    assert j1.torque_limit_nm == 50.0 and j1.limits_rad == (-3.0, 3.0)
    assert j2.mass_kg == 1.0  # the hand beyond the tip is left out, the massless tool merged
    assert params.payload_offset_m == (0.0, 0.0, 0.2) and params.payload_max_kg == 4.0  # at the tip's origin


def test_the_chain_s_dynamics_match_a_hand_computed_case(tmp_path):
    """j1 about z at the base, j2 about y 0.3 m up, the links along z: at q = 0 the chain stands straight up, so
    gravity loads no joint and M(j1, j1) is the links' izz plus the rotor's; with j2 at 90 deg, l2's COM (0.1 m)
    and the payload a at the tip (0.2 m) hang out horizontally: g2 = (1 kg * 0.1 m + a * 0.2 m) * 9.81."""
    joints = (_joint("j1", "base", "l1", axis="0 0 1") + _joint("j2", "l1", "l2")
              + _joint("tool_joint", "l2", "tool", "fixed", xyz="0 0 0.2"))
    params = load_params(_write(tmp_path, _two_link(joints=joints), SIDECAR))
    arm = build(params)
    f = ca.Function("f", [arm.q, arm.payload, arm.payload_offset], [arm.gravity, arm.mass_matrix])
    g, m = (np.array(x) for x in f([0.0, 0.0], 2.0, 0.0))
    np.testing.assert_allclose(g.ravel(), 0.0, atol=1e-12)
    np.testing.assert_allclose(m[0, 0], 0.01 + 0.01 + 0.05, atol=1e-12)
    g2, m2 = (np.array(x) for x in f([0.0, np.pi / 2], 2.0, 0.0))
    np.testing.assert_allclose(abs(g2[1, 0]), (1.0 * 0.1 + 2.0 * 0.2) * 9.81, rtol=1e-12)
    # about j1 with l2 horizontal: l2's ixx about its COM 0.02 seen about the vertical, + m d^2 + a L^2
    np.testing.assert_allclose(m2[0, 0], 0.01 + 0.02 + 1.0 * 0.1**2 + 2.0 * 0.2**2 + 0.05, atol=1e-12)


def test_without_a_sidecar_the_encoder_default_is_named_in_one_warning_per_joint(tmp_path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        params = load_params(_write(tmp_path, _two_link()), tip="tool")
    encoders = [str(w.message) for w in caught if "encoder_counts_per_deg" in str(w.message)]
    assert params.name == "two_link" and len(encoders) == 2
    assert "no encoder_counts_per_deg for joint 'j1'" in encoders[0]


def _left_out(tmp_path, text: str, tip: str | None = None, sidecar: str = SIDECAR):
    """(params, the warnings that name what is left out below the tip)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        params = load_params(_write(tmp_path, text, sidecar), tip=tip)
    return params, [str(w.message) for w in caught if "below the tip" in str(w.message)]


FINGERS = (_link("finger_a", 0.01) + _link("finger_b", 0.02) + _joint("finger_a_joint", "hand", "finger_a", "prismatic")
           + _joint("finger_b_joint", "hand", "finger_b", "prismatic"))


def test_fixed_links_with_mass_are_merged_into_the_moving_body_before_them(tmp_path):
    """Inside the chain (a spacer fixed between j1's link and j2) and between the last joint and the tip (the
    hand behind two fixed joints): their masses are the moving body's."""
    joints = (_joint("j1", "base", "l1", axis="0 0 1") + _joint("spacer_joint", "l1", "spacer", "fixed")
              + _joint("j2", "spacer", "l2") + _joint("tool_joint", "l2", "tool", "fixed", xyz="0 0 0.2")
              + _joint("hand_joint", "tool", "hand", "fixed"))
    links = _link("base") + _link("l1") + _link("spacer", 0.25) + _link("l2") + _link("tool", None) + _link("hand", 0.5)
    params, _ = _left_out(tmp_path, _two_link(links=links, joints=joints), tip="hand")
    assert [j.mass_kg for j in params.joints] == [1.25, 1.5]
    np.testing.assert_allclose(params.joints[0].com_m, (0.0, 0.0, (1.0 * 0.1 + 0.25 * 0.4) / 1.25), atol=1e-15)


def test_what_lies_below_the_tip_is_named_in_one_warning_with_its_mass(tmp_path):
    params, left = _left_out(tmp_path, _two_link(extra=FINGERS), tip="hand")
    assert left == ["arm.urdf: finger_a, finger_b (0.03 kg) are below the tip 'hand' and left out"]
    assert params.joints[-1].mass_kg == 1.5  # the hand merged, the fingers left out
    _, left = _left_out(tmp_path, _two_link(extra=FINGERS))  # the sidecar's tip, "tool"
    assert left == ["arm.urdf: hand, finger_a, finger_b (0.53 kg) are below the tip 'tool' and left out"]
    _, left = _left_out(tmp_path, _two_link())
    assert left == ["arm.urdf: hand (0.5 kg) is below the tip 'tool' and left out"]


def test_a_massless_subtree_below_the_tip_is_left_out_without_a_word(tmp_path):
    marker = _link("marker", None) + _link("frame", 0.0) + _joint("marker_joint", "hand", "marker", "fixed") + (
        _joint("frame_joint", "marker", "frame", "fixed"))
    params, left = _left_out(tmp_path, _two_link(extra=marker), tip="hand")
    assert left == [] and params.joints[-1].mass_kg == 1.5


def test_a_sidecar_that_says_the_mass_below_its_tip_is_not_warned(tmp_path):
    _, left = _left_out(tmp_path, _two_link(), sidecar=SIDECAR.replace("[payload]", "below_tip_kg = 0.5\n[payload]"))
    assert left == []
    _, left = _left_out(tmp_path, _two_link(extra=FINGERS),
                        sidecar=SIDECAR.replace("[payload]", "below_tip_kg = 0.5\n[payload]"))
    assert left == ["arm.urdf: hand, finger_a, finger_b (0.53 kg) are below the tip 'tool' and left out "
                    "(its sidecar's below_tip_kg says 0.5 kg)"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_params("panda").dof == 7  # its hand and fingers, 0.76 kg beyond the flange: said in panda.toml


@pytest.mark.parametrize(("text", "tip", "message"), [
    (_two_link(extra=_joint("loop", "l2", "l1")), "tool", "link 'l1' is the child of two joints ('j1' and 'loop')"),
    (_two_link(), "tol", "tip: no link 'tol' in arm.urdf (did you mean 'tool'?)"),
    (_two_link(), "base", "tip: link 'base' is not downstream of a moving joint"),
    (_two_link(joints=_joint("j1", "base", "l1", "prismatic", axis="0 0 1") + _joint("j2", "l1", "l2")
               + _joint("tool_joint", "l2", "tool", "fixed")), "tool",
     "arm.urdf: joint 'j1': is prismatic; only revolute, continuous and fixed joints are supported"),
    (_two_link(links=_link("base") + _link("l1", inertia='<inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/>')
               + _link("l2") + _link("tool", None) + _link("hand")), "tool",
     "arm.urdf: link 'l1': inertia is not positive definite"),
    (_two_link(links=_link("base") + _link("l1", inertia='<inertia ixx="1" iyy="1" izz="3" ixy="0" ixz="0" iyz="0"/>')
               + _link("l2") + _link("tool", None) + _link("hand")), "tool",
     "arm.urdf: link 'l1': inertia violates the triangle inequality"),
    (_two_link(extra=_link("side") + _joint("side_joint", "l1", "side")), "tool",
     "joint 'side_joint': (revolute) branches off the chain at link 'l1'"),
    ("<robot name='x'><link name='a'>", "a", "arm.urdf: not a valid URDF"),
    (_two_link(extra=_joint("orphan", "nowhere", "hand2", "fixed")), "tool", "names a missing link 'nowhere'"),
])
def test_bad_urdfs_are_one_line_naming_the_element(tmp_path, text, tip, message):
    with pytest.raises(ValidationError) as err, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        load_params(_write(tmp_path, text), tip=tip)
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize(("sidecar", "message"), [
    ('tip = "tool"\n[joints.j3]\nencoder_counts_per_deg = 1.0\n', "joints.j3: no moving joint 'j3' between the root"),
    ('tip = "tool"\n[joints.j1]\nencoder_count_per_deg = 1.0\n', "joints.j1.encoder_count_per_deg: unknown key"),
    ('tip = "tool"\n[joints.j1]\nencoder_counts_per_deg = -1.0\n', "joints.j1.encoder_counts_per_deg: must be > 0"),
    ('tip = "tool"\nmass = 3\n', "mass: unknown key"),
    ('name = "two link"\ntip = "tool"\n', "name: must be an identifier"),
    ('tip = "tool"\n[payload]\noffset_m = [0, 0]\n', "payload.offset_m: expected 3 values, got 2"),
    ('tip = "tool"\nbelow_tip_kg = -0.5\n', "below_tip_kg: must be >= 0"),
])
def test_bad_sidecars_are_one_line(tmp_path, sidecar, message):
    with pytest.raises(ValidationError, match=message.replace("(", r"\(")), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        load_params(_write(tmp_path, _two_link(), sidecar))


def test_missing_files_and_misplaced_options_are_one_line(tmp_path):
    with pytest.raises(ValidationError, match="unknown model"):
        load_params(tmp_path / "none.urdf")
    side = tmp_path / "side.toml"
    side.write_text('urdf = "gone.urdf"\ntip = "tool"\n')
    with pytest.raises(ValidationError, match=r"urdf: no file .*gone\.urdf"):
        load_params(side)
    with pytest.raises(ValidationError, match="tip: only for a URDF arm"):
        load_params("puma560", tip="tool")
    with pytest.raises(ValidationError, match="tip: missing"):
        load_params(_write(tmp_path, _two_link()))
