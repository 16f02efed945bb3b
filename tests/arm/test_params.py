"""DH parameter files: the bounds shared with URDF arms (the name's length, the joint count)."""

from __future__ import annotations

import re

import pytest

from mmbc_casadi.arm.params import MAX_JOINTS, MAX_NAME_CHARS, builtin_source_text, load_params, parse_params
from mmbc_casadi.errors import ValidationError

PUMA = builtin_source_text("puma560")


def test_a_dh_arm_s_name_is_at_most_max_name_chars():
    long = "p" * (MAX_NAME_CHARS + 1)
    with pytest.raises(ValidationError) as err:
        parse_params(PUMA.replace('name = "puma560"', f'name = "{long}"', 1))
    assert str(err.value) == (f"name: {MAX_NAME_CHARS + 1} characters is longer than the {MAX_NAME_CHARS} allowed "
                              "(the name names the generated files)")
    assert parse_params(PUMA.replace('name = "puma560"', f'name = "{long[1:]}"', 1)).name == long[1:]


def test_a_dh_arm_of_more_than_max_joints_is_refused():
    first = re.search(r"\[\[joints\]\].*?(?=\[\[joints\]\])", PUMA, re.S)
    assert first is not None
    text = PUMA.replace(first.group(0), first.group(0) * (MAX_JOINTS + 1 - load_params("puma560").dof + 1), 1)
    with pytest.raises(ValidationError) as err:
        parse_params(text, "many.toml")
    assert str(err.value).startswith(f"joints: {MAX_JOINTS + 1} [[joints]] tables in many.toml: at most {MAX_JOINTS} "
                                     "are supported")


def test_an_unreadable_or_oversized_parameter_file_is_a_validation_error(tmp_path):
    from mmbc_casadi.files import MAX_INPUT_BYTES

    big = tmp_path / "big.toml"
    big.write_text(PUMA + "#" * MAX_INPUT_BYTES)
    with pytest.raises(ValidationError, match=f"big.toml: .* larger than the {MAX_INPUT_BYTES} bytes allowed"):
        load_params(big)
    dangling = tmp_path / "gone.toml"
    dangling.symlink_to(tmp_path / "nowhere.toml")
    with pytest.raises(ValidationError, match=r"gone\.toml: cannot read: No such file or directory"):
        load_params(dangling)


def test_each_arm_names_its_rated_payload():
    """The rated payload (the default bank's span): the sidecars' datasheet values, the PUMA's paper bank."""
    assert {name: load_params(name).rated_payload_kg for name in ("puma560", "ur5", "panda")} == {
        "puma560": 5.0, "ur5": 5.0, "panda": 3.0}


def test_the_rated_payload_is_at_most_the_largest_and_defaults_to_it():
    without = PUMA.replace("rated_kg = 5.0", "", 1)
    assert parse_params(without).rated_payload_kg == parse_params(without).payload_max_kg == 10.0
    with pytest.raises(ValidationError) as err:
        parse_params(PUMA.replace("rated_kg = 5.0", "rated_kg = 12.0", 1))
    assert str(err.value) == "payload.rated_kg: must be in (0, 10] kg, got 12"
