"""What the distribution declares and ships: licence, typing marker, dependencies, version."""

from __future__ import annotations

import tomllib
from importlib import metadata, resources
from pathlib import Path

import mmbc_casadi

CHECKOUT = Path(__file__).resolve().parent.parent


def test_license_and_typing_marker():
    assert "MIT License" in (CHECKOUT / "LICENSE").read_text()
    assert tomllib.loads((CHECKOUT / "pyproject.toml").read_text())["project"]["license"] == "MIT"
    assert resources.files("mmbc_casadi").joinpath("py.typed").is_file()


def test_dependencies():
    """scipy only for the tests (the package never imports it); pandas an extra for Result.to_pandas."""
    project = tomllib.loads((CHECKOUT / "pyproject.toml").read_text())["project"]
    runtime = " ".join(project["dependencies"])
    assert "scipy" not in runtime and "pandas" not in runtime
    assert any(d.startswith("scipy") for d in project["optional-dependencies"]["test"])
    assert any(d.startswith("pandas") for d in project["optional-dependencies"]["pandas"])
    for path in (CHECKOUT / "mmbc_casadi").rglob("*.py"):
        text = path.read_text()
        assert "import scipy" not in text and "from scipy" not in text, path
        assert "import pandas" not in text or path.name == "results.py", path


def test_version_is_the_distributions():
    assert mmbc_casadi.__version__ == metadata.version("mmbc-casadi")
