"""Files the package writes and ships: atomic writes, and the folders shipped beside the code."""

from __future__ import annotations

import os
import tempfile
from importlib import resources
from pathlib import Path

CHECKOUT_ROOT = Path(__file__).resolve().parent.parent
"""The folder above the package: a source checkout's top level (``generated/``, ``codegen/``)."""


def shipped(package: str, checkout_folder: str) -> Path:
    """Folder of data shipped as ``mmbc_casadi.<package>``: installed, or the checkout's top-level folder.

    An installed package maps ``generated/`` to ``mmbc_casadi._generated`` and ``codegen/`` to
    ``mmbc_casadi._csrc``; running from a source checkout without installing finds them beside the package.
    """
    try:
        return Path(str(resources.files(f"mmbc_casadi.{package}")))
    except ModuleNotFoundError:
        return CHECKOUT_ROOT / checkout_folder


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename: readers see the old file or the new one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
