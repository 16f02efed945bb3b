"""The registry imports a user's estimator once the scenario's other fields pass, and reports its failures."""

from __future__ import annotations

import subprocess
import sys

import pytest

import mmbc_casadi
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.estimators.base import Estimator
from mmbc_casadi.estimators.registry import lookup, register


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


def test_a_built_in_name_is_refused_even_before_any_lookup():
    """The built-ins are registered when the registry is imported: a user's 'mmbc' cannot replace them."""
    code = ("from mmbc_casadi.estimators import Estimator, register\n"
            "try:\n    register('mmbc')(type('Mine', (Estimator,), {}))\n"
            "except Exception as exc:\n    print(type(exc).__name__, exc)\n"
            "from mmbc_casadi.estimators.delta_mmae import DeltaMMAE\n"
            "from mmbc_casadi.estimators import lookup\nprint(lookup('mmbc') is DeltaMMAE)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert out[0].startswith("ValidationError register('mmbc'): the name is taken by "
                             "mmbc_casadi.estimators.delta_mmae.DeltaMMAE; ")
    assert out[0].endswith(".Mine needs a name of its own")
    assert out[1] == "True"


def test_a_second_class_of_one_name_is_refused_naming_both():
    first = type("Twin", (Estimator,), {"__module__": "one"})
    second = type("Twin", (Estimator,), {"__module__": "two"})
    register("test-twin")(first)
    with pytest.raises(ValidationError, match=r"^register\('test-twin'\): the name is taken by one\.Twin; two\.Twin "):
        register("test-twin")(second)
    assert lookup("test-twin") is first
    register("test-twin")(first)  # the same class again: no conflict


def test_registering_a_non_estimator_is_a_validation_error():
    with pytest.raises(ValidationError, match=r"^register\('x'\): .* is not an Estimator subclass"):
        register("x")(int)
