"""What identifies an arm's generated code, computed without building the symbolic model.

The generated C is a function of the CasADi version, the code-generation options, the
arm's parameter file, the parameters resolved from it (a URDF arm's tip among them) and the
Python source of two folders: ``arm/`` (the symbolic model) and ``kernels/`` (the declaration,
the expressions and the generator).  Every ``.py`` file
of those folders is hashed, found by glob, so moving code between them keeps the check whole.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from importlib import metadata
from pathlib import Path

from mmbc_casadi.arm.params import ArmParams

CODEGEN_OPTIONS = {"with_header": True, "casadi_int": "int", "casadi_real": "double"}
"""CasADi CodeGenerator options; ``casadi_int = int`` matches the ctypes loader."""

MODEL_FOLDERS = ("arm", "kernels")
"""The package folders whose Python source decides the generated code."""

_PACKAGE = Path(__file__).resolve().parent.parent


def model_sources() -> list[Path]:
    """The hashed source files, in a fixed order (folder, then file name)."""
    return [p for folder in MODEL_FOLDERS for p in sorted((_PACKAGE / folder).glob("*.py"))]


@functools.cache
def casadi_version() -> str:
    """The installed CasADi's version, read from its metadata (no import of CasADi itself), once per process."""
    return metadata.version("casadi")


def c_basename(params: ArmParams) -> str:
    """Stem of the arm's generated files, e.g. ``mmbc_puma560``."""
    return f"mmbc_{params.name}"


def manifest_name(params: ArmParams) -> str:
    """The arm's manifest in the generated folder, e.g. ``mmbc_puma560.json``."""
    return f"{c_basename(params)}.json"


def inputs_hash(params: ArmParams) -> str:
    """SHA-256 (hex) of everything that goes into the generated code (cheap: no symbolic build; the model's source
    is read again only when a file of it is added, removed or changed: :func:`sources_digest`).

    That is the CasADi version, the code-generation options, the parameter file's text (a URDF arm's sidecar and
    URDF), the parameters resolved from it (:func:`resolved_params`: a URDF arm's tip, its bodies, sidecar values)
    and the model's source.  One URDF at two tips therefore has two hashes, and two sets of kernels.
    """
    h = hashlib.sha256()
    h.update(f"casadi {casadi_version()}\n".encode())
    h.update(json.dumps(CODEGEN_OPTIONS, sort_keys=True).encode())
    h.update(params.source_text.encode())
    h.update(resolved_params(params).encode())
    h.update(sources_digest())
    return h.hexdigest()


def resolved_params(params: ArmParams) -> str:
    """Every field of ``params`` but its ``source_text``, by name: the dataclasses' ``repr`` (floats written exactly;
    a tenth of the time of a JSON dump of ``dataclasses.asdict``)."""
    return repr([(f.name, getattr(params, f.name)) for f in dataclasses.fields(params) if f.name != "source_text"])


_DIGESTS: dict[tuple, bytes] = {}


def sources_digest() -> bytes:
    """SHA-256 of :func:`model_sources` (each file's path and bytes), kept per process against each file's size and
    modification time (a stat per file where reading and hashing them all takes milliseconds: :func:`inputs_hash`
    runs at every :func:`~mmbc_casadi.model.load_model`, once per case of a sweep)."""
    sources = model_sources()
    stamp = tuple((p, st.st_mtime_ns, st.st_size) for p in sources for st in (p.stat(),))
    if stamp not in _DIGESTS:
        h = hashlib.sha256()
        for path in sources:
            h.update(path.relative_to(_PACKAGE).as_posix().encode())
            h.update(path.read_bytes())
        _DIGESTS.clear()
        _DIGESTS[stamp] = h.digest()
    return _DIGESTS[stamp]
