"""The registry imports a user's estimator once the scenario's other fields pass, and reports its failures."""

from __future__ import annotations

import pytest

import mmbc_casadi
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.estimators.base import lookup


def test_an_exit_at_import_is_a_validation_error(tmp_path):
    """sys.exit in the user's module is bad input, named, not the process's exit."""
    (tmp_path / "quits.py").write_text("import sys\nsys.exit(5)\n")
    with pytest.raises(ValidationError, match=r"^controller\.controllers: cannot load '.*quits\.py:X': SystemExit: 5"):
        lookup(f"{tmp_path / 'quits.py'}:X")


def test_a_subclass_of_a_built_in_gets_its_own_name(tmp_path):
    (tmp_path / "sub.py").write_text("from mmbc_casadi.estimators.fixed import FixedEstimate\n\n\n"
                                     "class Sub(FixedEstimate):\n    pass\n")
    cls = lookup(f"{tmp_path / 'sub.py'}:Sub")
    assert cls.name == f"{tmp_path / 'sub.py'}:Sub" and lookup("smbc").name == "smbc"


def test_a_plugin_is_not_imported_before_the_other_fields_pass(tmp_path):
    """Validating a scenario runs a named plugin's code: only once every other field has passed."""
    marker = tmp_path / "imported"
    (tmp_path / "p.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    (tmp_path / "s.toml").write_text('[controller]\ncontrollers = ["p.py:X"]\n[payload]\nmass_kg = -1.0\n')
    with pytest.raises(ValidationError, match=r"^payload\.mass_kg"):
        mmbc_casadi.parse_scenario(tmp_path / "s.toml")
    assert not marker.exists()
