"""For the tests that compile the generated C themselves (marked ``cold``)."""

from __future__ import annotations

import shlex
from pathlib import Path

from mmbc_casadi.arm.params import load_params
from mmbc_casadi.kernels.fingerprint import c_basename
from mmbc_casadi.runtime import compiler, loader

FAST_CFLAGS = "-O0 -fPIC -shared"
"""``MMBC_CFLAGS`` for a cold compile in a test: the same C built in about 3 s instead of 7 s
at the default -O1, giving the same numbers to the last bit (the kernels use no fast-math).
The default flags are compiled once per session, by the session's own build."""


def library_folder_name(flags: str) -> str:
    """The folder name the loader gives the built-in arm's library when ``MMBC_CFLAGS=flags``."""
    params = load_params("puma560")
    source, _ = loader._generated_files(params)
    cc = compiler.find_compiler()
    assert cc is not None, "no C compiler"
    return compiler.library_path(source, cc, tuple(shlex.split(flags)), c_basename(params), Path()).parent.name
