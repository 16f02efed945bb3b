"""URDF arms: a small chain built by hand, the conventions (fixed joints merged, beyond the tip left out,
the payload at the tip), and a one-line error naming the element for each kind of bad input."""

from __future__ import annotations

import math
import warnings

import casadi as ca
import numpy as np
import pytest

from mmbc_casadi.arm.params import MAX_JOINTS, MAX_NAME_CHARS, OriginPlacement, load_params
from mmbc_casadi.arm.symbolic import build
from mmbc_casadi.arm.urdf import CONTINUOUS_LIMITS_RAD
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
    (_two_link(links=_link("base") + _link("l1", inertia='<inertia ixx="-0.01" iyy="0.02" izz="0.02" ixy="0" ixz="0" '
                                                        'iyz="0"/>')
               + _link("l2") + _link("tool", None) + _link("hand")), "tool",
     "arm.urdf: link 'l1': inertia is not positive semi-definite"),
    (_two_link(links=_link("base") + _link("l1", inertia='<inertia ixx="1" iyy="1" izz="3" ixy="0" ixz="0" iyz="0"/>')
               + _link("l2") + _link("tool", None) + _link("hand")), "tool",
     "arm.urdf: link 'l1': inertia violates the triangle inequality"),
    (_two_link(links=_link("base") + _link("l1", -1.0) + _link("l2") + _link("tool", None) + _link("hand")), "tool",
     "arm.urdf: link 'l1' <inertial><mass value>: must be >= 0, got -1"),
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
    ('tip = "tool"\n[payload]\nmax_kg = 4.0\nrated_kg = 4.5\n', "payload.rated_kg: must be in (0, 4] kg, got 4.5"),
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


# --- issue 32 item 7: the URDF door ---------------------------------------------------------------------------------

def _refused(tmp_path, text: str, tip: str | None = "tool", sidecar: str | None = None) -> str:
    """The one-line message of loading ``text`` (with ``sidecar`` beside it, if given)."""
    with pytest.raises(ValidationError) as err, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        load_params(_write(tmp_path, text, sidecar), tip=tip)
    assert "\n" not in str(err.value)
    return str(err.value)


BASE = _two_link()


@pytest.mark.parametrize(("old", "new", "message"), [
    ('xyz="0 0 0.3"', 'xyz="0 nan 0.3"', "arm.urdf: joint 'j1' <origin xyz>: must be finite, got [0.0, nan, 0.3]"),
    ('rpy="1.5707963267948966 0 0"', 'rpy="inf 0 0"', "arm.urdf: joint 'j2' <origin rpy>: must be finite"),
    ('<axis xyz="0 0 1"/>', '<axis xyz="0 0 nan"/>', "arm.urdf: joint 'j1' <axis xyz>: must be finite"),
    ('<origin xyz="0 0 0.1"', '<origin xyz="0 0 -inf"', "arm.urdf: link 'base' <inertial><origin xyz>: must be finite"),
    ('<mass value="1.0"/>', '<mass value="nan"/>', "arm.urdf: link 'base' <inertial><mass value>: must be finite"),
    ('ixx="0.02"', 'ixx="1e400"', "arm.urdf: link 'base' <inertial><inertia ixx>: must be finite, got inf"),
    ('lower="-3"', 'lower="nan"', "arm.urdf: joint 'j1' <limit lower>: must be finite, got nan"),
    ('upper="3"', 'upper="inf"', "arm.urdf: joint 'j1' <limit upper>: must be finite, got inf"),
    ('effort="50"', 'effort="inf"', "arm.urdf: joint 'j1' <limit effort>: must be finite, got inf"),
    ('velocity="2"', 'velocity="nan"', "arm.urdf: joint 'j1' <limit velocity>: must be finite"),
    ('damping="0.1"', 'damping="nan"', "arm.urdf: joint 'j1' <dynamics damping>: must be finite"),
    ('friction="0.2"', 'friction="-inf"', "arm.urdf: joint 'j1' <dynamics friction>: must be finite"),
])
def test_non_finite_urdf_numbers_are_refused_naming_the_element(tmp_path, old, new, message):
    assert old in BASE
    assert message in _refused(tmp_path, BASE.replace(old, new, 1))


def test_codegen_refuses_a_non_finite_urdf_and_writes_nothing(tmp_path, capsys):
    from mmbc_casadi.kernels import generate

    path = _write(tmp_path, BASE.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 nan"/>', 1), SIDECAR)
    assert generate.main(["--arm", str(path), "--out", str(tmp_path / "gen")]) == 2
    assert capsys.readouterr().err == ("error: arm.urdf: joint 'j1' <axis xyz>: must be finite, got [0.0, 0.0, nan]\n")
    assert not (tmp_path / "gen").exists()


def test_urdf_values_are_checked_under_the_urdf_s_names_and_sidecar_values_under_the_sidecar_s(tmp_path):
    assert _refused(tmp_path, BASE.replace('effort="50"', 'effort="-5"', 1)) == (
        "arm.urdf: joint 'j1' <limit effort>: must be > 0 N m, got -5; or give torque_limit_nm under [joints.j1] "
        "in the sidecar")
    assert _refused(tmp_path, BASE.replace('damping="0.1"', 'damping="-1"', 1)) == (
        "arm.urdf: joint 'j1' <dynamics damping>: must be >= 0, got -1")
    assert _refused(tmp_path, BASE.replace('friction="0.2"', 'friction="-1"', 1)) == (
        "arm.urdf: joint 'j1' <dynamics friction>: must be >= 0, got -1")
    assert _refused(tmp_path, BASE.replace('lower="-3" upper="3"', 'lower="2" upper="1"', 1)).startswith(
        "arm.urdf: joint 'j1' <limit lower upper>: lower must be below upper, got [2.0, 1.0] rad")
    sidecar = SIDECAR + "torque_limit_nm = -1.0\nviscous_nm_s_rad = -2.0\n"
    assert _refused(tmp_path, BASE, None, sidecar) == "joints.j2.torque_limit_nm: must be > 0, got -1"
    assert _refused(tmp_path, BASE, None, SIDECAR + "limits_deg = [10.0, 10.0]\n") == (
        "joints.j2.limits_deg: lower limit must be below upper, got [10.0, 10.0] deg")
    sidecar = SIDECAR.replace("[joints.j1]", "[joints.j1]\ntorque_limit_nm = 6.0").replace(
        "[joints.j2]", "[joints.j2]\ntorque_limit_nm = 8.0")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        params = load_params(_write(tmp_path, BASE.replace('effort="50"', 'effort="0"'), sidecar))
    assert [j.torque_limit_nm for j in params.joints] == [6.0, 8.0]  # the sidecar's over the URDF's effort="0"


def test_zero_limits_read_as_no_limit_and_a_zero_effort_says_what_to_write(tmp_path):
    """What URDF exporters write for "none" (example-robot-data's double pendulum: lower=0 upper=0 effort=0)."""
    text = BASE.replace('lower="-3" upper="3" effort="50"', 'lower="0" upper="0" effort="0"')
    assert _refused(tmp_path, text) == ("arm.urdf: joint 'j1' <limit effort>: must be > 0 N m, got 0; or give "
                                        "torque_limit_nm under [joints.j1] in the sidecar")
    sidecar = SIDECAR.replace("[joints.j1]", "[joints.j1]\ntorque_limit_nm = 1.0").replace(
        "[joints.j2]", "[joints.j2]\ntorque_limit_nm = 1.0")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        params = load_params(_write(tmp_path, text, sidecar))
    assert [j.limits_rad for j in params.joints] == [CONTINUOUS_LIMITS_RAD] * 2


def test_example_robot_data_s_so101_and_double_pendulum_load(tmp_path):
    pytest.importorskip("pinocchio")
    from helpers import pinocchio_arms as pa

    try:
        so101 = pa.example_robot_data_file("so_arm_description/urdf/so101.urdf")
        pendulum = pa.example_robot_data_file("double_pendulum_description/urdf/double_pendulum.urdf")
    except LookupError as exc:
        pytest.skip(str(exc))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        arm = load_params(so101, tip="moving_jaw_so101_v1_link")  # gripper_frame_link: 1e-9 kg, zero inertia
        assert arm.dof == 6 and arm.joints[-2].name == "wrist_roll"
        (tmp_path / "double_pendulum.urdf").write_bytes(pendulum.read_bytes())
        (tmp_path / "double_pendulum.toml").write_text('tip = "link2"\n[joints.joint1]\ntorque_limit_nm = 1.0\n'
                                                       '[joints.joint2]\ntorque_limit_nm = 1.0\n')
        assert load_params(tmp_path / "double_pendulum.urdf").joint_limits.tolist() == [list(CONTINUOUS_LIMITS_RAD)] * 2


def test_a_massless_frame_of_zero_inertia_is_merged(tmp_path):
    """SO-101's gripper_frame_link: a fixed frame of mass 1e-9 and zero inertia on the chain's last body."""
    zero = '<inertia ixx="0" iyy="0" izz="0" ixy="0" ixz="0" iyz="0"/>'
    links = _link("base") + _link("l1") + _link("l2") + _link("tool", 1e-9, inertia=zero) + _link("hand", 0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        params = load_params(_write(tmp_path, _two_link(links=links), SIDECAR), tip="hand")
    assert params.joints[-1].mass_kg == pytest.approx(1.5 + 1e-9, rel=1e-15)


def test_duplicate_names_and_mimic_joints_are_refused_naming_them(tmp_path):
    dup_joint = BASE.replace("</robot>", _link("l3") + _joint("j2", "l2", "l3", "fixed") + "</robot>")
    assert _refused(tmp_path, dup_joint) == "arm.urdf: joint 'j2': is defined twice; joint names must be unique"
    dup_link = BASE.replace("</robot>", _link("l2", 5.0) + "</robot>")
    assert _refused(tmp_path, dup_link) == "arm.urdf: link 'l2': is defined twice; link names must be unique"
    mimic = BASE.replace('<dynamics damping="0.1" friction="0.2"/></joint><joint name="tool_joint"',
                         '<mimic joint="j1"/><dynamics damping="0.1" friction="0.2"/></joint><joint name="tool_joint"')
    assert mimic != BASE
    assert _refused(tmp_path, mimic).startswith("arm.urdf: joint 'j2' <mimic joint='j1'>: a mimic joint is not "
                                                "supported in the chain")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert load_params(_write(tmp_path, mimic), tip="l1").dof == 1  # below the tip it is left out


def test_arm_files_are_capped_and_unreadable_ones_are_validation_errors(tmp_path):
    from mmbc_casadi.files import MAX_INPUT_BYTES

    huge = BASE.replace("<robot", f"<!-- {'x' * MAX_INPUT_BYTES} --><robot", 1)
    assert _refused(tmp_path, huge).endswith(f"bytes is larger than the {MAX_INPUT_BYTES} bytes allowed")
    message = _refused(tmp_path, BASE, None, SIDECAR + "#" * MAX_INPUT_BYTES)
    assert message.startswith(f"{tmp_path / 'arm.toml'}: ") and "larger than" in message
    (tmp_path / "arm.toml").unlink()
    (tmp_path / "arm.toml").mkdir()  # a folder where the sidecar would be
    assert _refused(tmp_path, BASE) == f"{tmp_path / 'arm.toml'}: not a regular file (a folder); give a file"


def test_a_symlink_to_an_unreadable_urdf_exits_2_naming_it(tmp_path):
    """Root reads any file: the command runs without the capabilities that let it (capsh), as a user would."""
    import os
    import shutil
    import subprocess
    import sys

    secret = _write(tmp_path, BASE)
    secret.chmod(0)
    link = tmp_path / "link.urdf"
    link.symlink_to(secret)
    command = [sys.executable, "-m", "mmbc_casadi.codegen", "--arm", str(link), "--out", str(tmp_path / "gen")]
    if os.geteuid() == 0:
        if shutil.which("capsh") is None:
            pytest.skip("root reads unreadable files and there is no capsh to drop that")
        command = ["capsh", "--drop=cap_dac_override,cap_dac_read_search", "--", "-c",
                   " ".join(f"'{c}'" for c in command)]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert (proc.returncode, proc.stderr) == (2, f"error: {link}: cannot read: Permission denied\n")
    assert not (tmp_path / "gen").exists()


def test_names_are_at_most_max_name_chars(tmp_path):
    long = BASE.replace('name="two-link"', f'name="{"r" * 300}"')
    assert _refused(tmp_path, long) == (f"arm.urdf: <robot name>: 300 characters is longer than the {MAX_NAME_CHARS} "
                                        "allowed (the name names the generated files); give a shorter one as "
                                        "name = ... in a sidecar")
    assert _refused(tmp_path, BASE, None, f'name = "{"a" * (MAX_NAME_CHARS + 1)}"\n' + SIDECAR[SIDECAR.index("tip"):]
                    ).startswith(f"name: {MAX_NAME_CHARS + 1} characters is longer than the {MAX_NAME_CHARS} allowed")
    (tmp_path / "arm.toml").unlink()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        at_limit = load_params(_write(tmp_path, BASE.replace('name="two-link"', f'name="{"r" * MAX_NAME_CHARS}"')),
                               tip="tool")
    assert at_limit.name == "r" * MAX_NAME_CHARS


def _chain(n: int) -> str:
    links = "".join(_link(f"l{i}") for i in range(n + 1))
    joints = "".join(_joint(f"j{i}", f"l{i - 1}", f"l{i}", axis=("0 0 1", "0 1 0")[i % 2]) for i in range(1, n + 1))
    return f'<robot name="chain">{links}{joints}</robot>'


def test_a_chain_longer_than_max_joints_is_refused_before_any_work(tmp_path):
    assert _refused(tmp_path, _chain(50), f"l{50}") == (
        f"tip: 50 moving joints between the root of arm.urdf and 'l50': at most {MAX_JOINTS} are supported "
        "(generating the kernels grows about as n^2.5 with the joint count n)")
    assert _refused(tmp_path, _chain(MAX_JOINTS + 1), f"l{MAX_JOINTS + 1}").startswith(f"tip: {MAX_JOINTS + 1} moving")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert load_params(_write(tmp_path, _chain(MAX_JOINTS)), tip=f"l{MAX_JOINTS}").dof == MAX_JOINTS


def test_a_joint_s_speed_limit_is_the_urdf_s_limit_velocity(tmp_path):
    """``<limit velocity>`` (rad/s) is the joint's speed limit, 0 reads as none; a negative one is refused."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert load_params(_write(tmp_path, BASE, SIDECAR)).array("velocity_limit_rad_s").tolist() == [2.0, 2.0]
        none = load_params(_write(tmp_path, BASE.replace('velocity="2"', 'velocity="0"', 1), SIDECAR))
    assert none.array("velocity_limit_rad_s").tolist() == [math.inf, 2.0]
    assert load_params("ur5").array("velocity_limit_rad_s").tolist() == [3.15] * 3 + [3.2] * 3
    assert _refused(tmp_path, BASE.replace('velocity="2"', 'velocity="-1"', 1), None, SIDECAR) == (
        "arm.urdf: joint 'j1' <limit velocity>: must be > 0 rad/s, got -1")
