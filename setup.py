"""Build hooks (the metadata is in pyproject.toml).

A non-editable install (``pip install .``, or a wheel) compiles the default arm's generated C
(``compiler.INSTALLED_ARMS``) once, at ``-O2``, into the package
(``mmbc_casadi/_prebuilt/``), so the first run needs no compile; the wheel is then a platform
wheel (``py3-none-<platform>``: the library is loaded by ctypes, not as a Python extension, so it
serves every Python 3).  Without a C compiler the
install goes on without it, and the package compiles into its cache at first use (or runs in
CasADi's VM).  An editable install (``pip install -e .``) builds nothing: it compiles into the
cache at first use, as before.  ``MMBC_NO_PREBUILT=1`` skips the build.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.bdist_wheel import bdist_wheel
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


class BuildWithKernels(build_py):
    """build_py, then the kernel library into the build's ``mmbc_casadi/_prebuilt``."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False) or os.environ.get("MMBC_NO_PREBUILT") == "1":
            return
        sys.path.insert(0, str(HERE))  # the compiler module needs nothing but the standard library
        try:
            from mmbc_casadi.runtime import compiler
        finally:
            sys.path.pop(0)
        folder = Path(self.build_lib) / "mmbc_casadi" / compiler.INSTALLED_FOLDER

        def build(source: Path) -> None:
            print(f"compiling {source.name} at {' '.join(compiler.INSTALLED_FLAGS)} into the package")
            try:
                compiler.build_installed_library(source, folder)
            except compiler.CompileError as exc:
                print(f"warning: {exc}; the kernels will be compiled at first use instead", file=sys.stderr)

        from concurrent.futures import ThreadPoolExecutor  # each build is a compiler process

        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            list(pool.map(build, compiler.installed_sources(HERE / "generated")))


class PlatformWheel(bdist_wheel):
    """A wheel that carries the compiled library: tagged for this platform, any Python 3."""

    def finalize_options(self) -> None:
        super().finalize_options()
        self.root_is_pure = False

    def get_tag(self) -> tuple[str, str, str]:
        _, _, plat = super().get_tag()
        return "py3", "none", plat


setup(cmdclass={"build_py": BuildWithKernels, "bdist_wheel": PlatformWheel})
