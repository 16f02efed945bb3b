"""Compile generated C into a shared library, cached by content hash.

The cache folder is ``$MMBC_CACHE_DIR`` or ``~/.cache/mmbc_casadi``.  A library's file
name carries the hash of its C source, compiler and flags, so a rebuilt library is never
confused with an old one already loaded in this process.  Libraries are written to a
temporary file and renamed into place, so processes compiling at once never see half a file.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

DEFAULT_FLAGS = ("-O1", "-fPIC", "-shared")
"""-O1: the fastest to compile for kernels about as fast as -O3 (`mmbc bench startup` measures both)."""


def cache_dir() -> Path:
    return Path(os.environ.get("MMBC_CACHE_DIR") or Path.home() / ".cache" / "mmbc_casadi")


def find_compiler() -> str | None:
    """The C compiler to use: ``$MMBC_CC`` (an empty value means none), else cc, gcc, clang."""
    if "MMBC_CC" in os.environ:
        cc = os.environ["MMBC_CC"].strip()
        return (shutil.which(shlex.split(cc)[0]) and cc) if cc else None
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return name
    return None


def compiler_flags() -> tuple[str, ...]:
    extra = os.environ.get("MMBC_CFLAGS")
    return tuple(shlex.split(extra)) if extra else DEFAULT_FLAGS


def library_path(source: bytes, cc: str, flags: tuple[str, ...], stem: str, folder: Path) -> Path:
    """Where the library of ``source`` lives: ``folder/<stem>-<hash>/<stem>.so``."""
    h = hashlib.sha256(source + b"\0" + cc.encode() + b"\0" + " ".join(flags).encode()).hexdigest()[:16]
    return folder / f"{stem}-{h}" / f"{stem}.so"


class CompileError(RuntimeError):
    pass


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def is_intact(library: Path) -> bool:
    """True when ``library`` exists and matches the checksum written beside it at build time.

    Checked before ``dlopen``: a truncated shared object can crash the process when mapped.
    """
    stamp = library.with_suffix(".sha256")
    try:
        return library.is_file() and stamp.read_text().strip() == _digest(library)
    except OSError:
        return False


def discard(library: Path) -> None:
    shutil.rmtree(library.parent, ignore_errors=True)


def compile_library(source: bytes, stem: str, cc: str, folder: Path) -> Path:
    """Return the cached library for ``source``, compiling it if it is not there yet.

    The library and its checksum are built in a temporary folder that is renamed into
    place in one step; a process that loses the race uses the winner's library.
    """
    flags = compiler_flags()
    target = library_path(source, cc, flags, stem, folder)
    if is_intact(target):
        return target
    folder.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder, prefix=".build-"))
    try:
        src = tmp / f"{stem}.c"
        src.write_bytes(source)
        out = tmp / target.name
        cmd = [*shlex.split(cc), *flags, str(src), "-o", str(out), "-lm"]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as exc:
            raise CompileError(f"{cc} could not run: {exc}") from None
        if proc.returncode != 0 or not out.is_file():
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
            raise CompileError(f"{' '.join(cmd[:3])} ... failed: {' | '.join(tail)}")
        src.unlink()
        out.with_suffix(".sha256").write_text(_digest(out) + "\n")
        for _ in range(2):
            try:
                os.rename(tmp, target.parent)
                break
            except OSError:  # another process got there first, or a broken folder is in the way
                if is_intact(target):
                    break
                discard(target)
        else:
            raise CompileError(f"could not move the compiled library into {target.parent}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target
