"""For the tests that build the generated C themselves (marked ``cold``).

None of them compiles that C (about 200,000 lines, seconds of CPU): a stand-in compiler
(``helpers/kernelcc.py``, see :class:`KernelCC`) puts the session's kernel library, already built
from the same C (``kernel_library``: compiled once per session, or copied from the install), in
its place.  Each test still runs its own build commands (the loader's cache, ``make -C codegen
run``, ``bench.build_c_program``): the other C files are compiled and the programs linked for
real, against that library; a build of the library itself is the library, copied to where the
build writes it.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from helpers.shared import build
from mmbc_casadi.arm.params import load_params
from mmbc_casadi.kernels.fingerprint import c_basename
from mmbc_casadi.runtime import compiler, loader

FAST_CFLAGS = "-O0 -fPIC -shared"
"""``MMBC_CFLAGS`` of a cold build in a test: -O0, the level the stand-in compiler answers (the same numbers
as any other level to the last bit: the kernels use no fast-math)."""

KERNELCC = Path(__file__).with_name("kernelcc.py")


def library_folder_name(flags: str, cc: str | None = None) -> str:
    """The folder name the loader gives the built-in arm's library when ``MMBC_CFLAGS=flags`` (and ``MMBC_CC=cc``)."""
    params = load_params("puma560")
    source, _ = loader._generated_files(params)
    cc = cc or compiler.find_compiler()
    assert cc is not None, "no C compiler"
    return compiler.library_path(source, cc, tuple(shlex.split(flags)), c_basename(params), Path()).parent.name


@dataclass(frozen=True)
class KernelCC:
    """The built-in arm's kernel library (``library``, built from the C whose SHA-256 is ``sha``) and the
    compiler ``cc``."""

    library: Path
    sha: str
    cc: str

    def command(self, log: Path | None = None, barrier: int = 0) -> str:
        """A compiler command (for ``MMBC_CC`` or make's ``CC``) that puts ``library`` in place of that C.

        ``log``: a folder where each such build is recorded (:meth:`builds` counts them); ``barrier``: each
        build waits until that many are recorded.
        """
        words = [sys.executable, str(KERNELCC), "--library", str(self.library), "--sha", self.sha, "--cc", self.cc]
        if log is not None:
            words += ["--log", str(log), "--barrier", str(barrier)]
        return shlex.join([*words, "--"])

    @staticmethod
    def builds(log: Path) -> int:
        """How many builds used the library, as recorded in ``log``."""
        return len(list(log.iterdir())) if log.is_dir() else 0


def kernel_cc(library: Path) -> KernelCC:
    """The stand-in compiler of the cold tests, answering with ``library`` (the session's build of the built-in
    arm's generated C) for that C."""
    source, _ = loader._generated_files(load_params("puma560"))  # the bytes every build of the built-in arm is given
    cc = compiler.find_compiler()
    assert cc is not None, "no C compiler"
    return KernelCC(library, hashlib.sha256(source).hexdigest(), cc)


RENDER_SCRIPT = Path(__file__).with_name("render.py")
"""The rendering's script (``helpers/render.py``)."""


def rendering(path: Path) -> Callable[[], Path]:
    """A call that pickles ``generate.render`` of the built-in arm at ``path``, once per run (in a subprocess:
    a rendering holds the interpreter for seconds, so one in a background thread would stall the tests).
    The environment is read here, in the calling thread."""
    env, cwd = dict(os.environ), tempfile.gettempdir()  # not the checkout: the installed package

    def render_to(tmp: Path) -> None:
        proc = subprocess.run([sys.executable, str(RENDER_SCRIPT), str(tmp)], capture_output=True, text=True,
                              cwd=cwd, env=env)
        assert proc.returncode == 0, proc.stderr[-2000:]

    return lambda: build(path, render_to)
