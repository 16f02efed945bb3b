"""Compile generated C into a shared library, cached by content hash.

The cache folder is ``$MMBC_CACHE_DIR``, else ``$XDG_CACHE_HOME/mmbc_casadi``, else
``~/.cache/mmbc_casadi``.  A library's file name carries the hash of its C source, compiler
and flags, so a rebuilt library is never confused with an old one already loaded in this
process.  Libraries are written to a temporary file and renamed into place, so processes
compiling at once never see half a file.

A non-editable install (``pip install .``) also compiles the built-in arm's library once, at
:data:`INSTALLED_FLAGS`, into the package (``mmbc_casadi/_prebuilt``, by ``setup.py``):
:func:`installed_library` returns that library, and the loader uses it with no compile and no cache,
whenever its recorded source hash is the source's and no ``MMBC_CFLAGS`` asks for other flags
(``MMBC_PREBUILT=0`` ignores it).
A new library is stamped with its checksum only after a check (``verify``) has loaded it and
called it: a compiler that exits 0 but writes garbage never poisons the cache.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shlex
import shutil
import struct
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from mmbc_casadi.errors import KernelError, ValidationError
from mmbc_casadi.files import remove_dead_writers

DEFAULT_FLAGS = ("-O1", "-fPIC", "-shared")
"""-O1: the fastest to compile for kernels about as fast as -O3 (`mmbc bench startup` measures both)."""


INSTALLED_FLAGS = ("-O2", "-fPIC", "-shared")
"""Flags of the library ``pip install .`` builds into the package (compiled once, so the faster code)."""

INSTALLED_FOLDER = "_prebuilt"
"""The package folder (``mmbc_casadi/_prebuilt``) of the library built at install time."""

INSTALLED_ARMS = ("puma560",)
"""The built-in arms whose library ``pip install .`` builds (the default arm: the other arms compile at first use,
into the cache, with the one-line message; all three at -O2 made the install 168 s on 2 cores)."""


def installed_sources(generated: Path) -> list[Path]:
    """The generated C files in ``generated`` that ``setup.py`` compiles into the package (:data:`INSTALLED_ARMS`),
    the largest first."""
    sources = [generated / f"mmbc_{arm}.c" for arm in INSTALLED_ARMS]
    return sorted((s for s in sources if s.is_file()), key=lambda p: -p.stat().st_size)


def cache_dir() -> Path:
    """The kernel cache: ``$MMBC_CACHE_DIR``, else ``$XDG_CACHE_HOME/mmbc_casadi``, else ``~/.cache/mmbc_casadi``."""
    if os.environ.get("MMBC_CACHE_DIR"):
        return Path(os.environ["MMBC_CACHE_DIR"])
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"  # XDG: relative ones are ignored
    return base / "mmbc_casadi"


def installed_library(source: bytes, stem: str, folder: Path | None = None) -> Path | None:
    """The library built into the package at install time for ``source``, or None.

    None when there is none (an editable install, a build without a compiler), when it was built
    from other C (a changed parameter file, another arm), when it fails its checksum, when
    ``MMBC_CFLAGS`` asks for other flags, or when ``MMBC_PREBUILT=0``.  ``folder``: where to look
    (default: the installed package's ``_prebuilt``).
    """
    if os.environ.get("MMBC_CFLAGS") or os.environ.get("MMBC_PREBUILT", "1") == "0":
        return None
    folder = folder or Path(__file__).resolve().parent.parent / INSTALLED_FOLDER
    library = folder / f"{stem}.so"
    try:
        stamp = json.loads(library.with_suffix(".json").read_text("utf-8"))
    except (OSError, ValueError):
        return None
    if stamp.get("source_sha256") != hashlib.sha256(source).hexdigest() or not is_intact(library):
        return None
    return library


def build_installed_library(source: Path, folder: Path) -> Path:
    """Compile ``source`` at :data:`INSTALLED_FLAGS` into ``folder`` with its checksum and stamp (``setup.py``).

    Raises
    ------
    CompileError
        No compiler, or the compile failed.
    """
    cc = find_compiler()
    if cc is None:
        raise CompileError("no C compiler found")
    folder.mkdir(parents=True, exist_ok=True)
    library = folder / f"{source.stem}.so"
    cached = _installed_build_cached(source.read_bytes(), source.stem, cc)
    if cached is not None:
        shutil.copyfile(cached, library)
    else:  # no cache to be had: built in place
        build_library(cc, INSTALLED_FLAGS, source, library)
    write_checksum(library, library.with_suffix(".sha256"))
    stamp = {"source_sha256": hashlib.sha256(source.read_bytes()).hexdigest(), "compiler": cc,
             "flags": list(INSTALLED_FLAGS)}
    library.with_suffix(".json").write_text(json.dumps(stamp, indent=2) + "\n")
    return library


def _installed_build_cached(source: bytes, stem: str, cc: str) -> Path | None:
    """The kernel cache's library of ``source`` at :data:`INSTALLED_FLAGS` (``lib/<stem>-<hash of the C, the
    compiler and the flags>``), built there when it is not yet, so that a second install of the same source (``pip
    install ".[test]"`` after ``pip install .``) compiles nothing; None when the cache cannot be written."""
    folder = cache_dir() / "lib"
    target = library_path(source, cc, INSTALLED_FLAGS, stem, folder)
    if is_intact(target):
        print(f"{stem}: the kernel cache's library of this C at {' '.join(INSTALLED_FLAGS)}: no compile",
              file=sys.stderr, flush=True)
        return target
    try:
        return _build_into(source, stem, cc, INSTALLED_FLAGS, folder, target, None, None)
    except OSError:
        return None


def parts_of(source: bytes) -> int:
    """Into how many parts ``source`` is partitioned (``kernels.partition``: its ``#define MMBC_PARTS`` line), or 1."""
    m = re.search(rb"^#define MMBC_PARTS (\d+)$", source, re.M)
    return int(m.group(1)) if m else 1


def parallel_parts(source: bytes) -> int:
    """The parts :func:`build_library` compiles ``source`` in, at once: its parts where the machine has more than
    one core, else 1 (the whole file: on one core the parts' shared functions would only be compiled twice)."""
    return parts_of(source) if (os.cpu_count() or 1) > 1 else 1


def _run(cmd: list[str]) -> subprocess.Popen:
    try:
        return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    except OSError as exc:
        raise CompileError(f"{cmd[0]} could not run: {exc}") from None


def _check(cmd: list[str], proc: subprocess.Popen, out: Path) -> None:
    stdout, stderr = proc.communicate()
    if proc.returncode != 0 or not out.is_file():
        tail = (stderr or stdout).strip().splitlines()[-3:]
        raise CompileError(f"{' '.join(cmd[:3])} ... failed: {' | '.join(tail)}")


def build_library(cc: str, flags: tuple[str, ...], source: Path, out: Path, parts: int | None = None) -> None:
    """Compile the C file ``source`` into the shared library ``out`` with ``cc`` and ``flags``.

    A partitioned file (:func:`parallel_parts` > 1) is compiled as that many objects at once (``-c
    -DMMBC_PART=p``), then linked with the same flags: the first use's compile takes about half the wall time
    on two cores.  The objects are written beside ``out`` and removed.  ``parts=1`` compiles the file whole
    (a comparison); the default is :func:`parallel_parts`.

    Raises
    ------
    CompileError
        The compiler could not run, or failed (the last lines of its message).
    """
    words = shlex.split(cc)
    parts = parallel_parts(source.read_bytes()) if parts is None else parts
    if parts == 1:
        cmd = [*words, *flags, str(source), "-o", str(out), "-lm"]
        _check(cmd, _run(cmd), out)
        return
    objects = [out.with_name(f"{out.stem}.part{p}.o") for p in range(1, parts + 1)]
    cmds = [[*words, *flags, "-c", f"-DMMBC_PART={p}", str(source), "-o", str(obj)]
            for p, obj in enumerate(objects, start=1)]
    try:
        running = [_run(cmd) for cmd in cmds]
        for cmd, proc, obj in zip(cmds, running, objects):
            _check(cmd, proc, obj)
        link = [*words, *flags, *map(str, objects), "-o", str(out), "-lm"]
        _check(link, _run(link), out)
    finally:
        for obj in objects:
            obj.unlink(missing_ok=True)


def _split(variable: str, text: str) -> list[str]:
    """``text`` split as a shell would; a malformed value (``'"x'``) is a ValidationError naming ``variable``."""
    try:
        return shlex.split(text)
    except ValueError as exc:
        raise ValidationError(variable, f"cannot split {text!r} into words ({exc}); quote it as a shell "
                              "would") from None


def find_compiler() -> str | None:
    """The C compiler to use: ``$MMBC_CC`` (an empty value means none), else cc, gcc, clang.

    Raises
    ------
    ValidationError
        ``MMBC_CC`` cannot be split into words (an unclosed quote).
    """
    if "MMBC_CC" in os.environ:
        cc = os.environ["MMBC_CC"].strip()
        words = _split("MMBC_CC", cc) if cc else []
        return (shutil.which(words[0]) and cc) if words else None
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return name
    return None


def compiler_flags() -> tuple[str, ...]:
    extra = os.environ.get("MMBC_CFLAGS")
    return tuple(_split("MMBC_CFLAGS", extra)) if extra else DEFAULT_FLAGS


def library_path(source: bytes, cc: str, flags: tuple[str, ...], stem: str, folder: Path) -> Path:
    """Where the library of ``source`` lives: ``folder/<stem>-<hash>/<stem>.so``."""
    h = hashlib.sha256(source + b"\0" + cc.encode() + b"\0" + " ".join(flags).encode()).hexdigest()[:16]
    return folder / f"{stem}-{h}" / f"{stem}.so"


class CompileError(KernelError):
    """The kernel library could not be compiled or cached (a KernelError, so an MMBCError and a RuntimeError)."""


class CacheWriteError(CompileError):
    """The cache folder could not take a new library (a full disk, a quota): another folder may."""


BUILD_PREFIX = ".build-"
"""Start of a build's temporary folder in the cache, ``.build-<pid>-...``: one whose process is gone is removed."""


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def write_checksum(built: Path, checksum: Path) -> None:
    """Write ``built``'s checksum to ``checksum``, the file :func:`is_intact` compares a file with once it stands
    at ``checksum``'s name with its own suffix."""
    checksum.write_text(_digest(built) + "\n")


def is_intact(library: Path) -> bool:
    """True when ``library`` exists and matches the checksum written beside it at build time.

    Checked before ``dlopen``: a truncated shared object can crash the process when mapped (and before the VM's
    cached Functions are read: ``loader.vm_functions``).
    """
    stamp = library.with_suffix(".sha256")
    try:
        return library.is_file() and stamp.read_text().strip() == _digest(library)
    except OSError:
        return False


def discard(library: Path) -> None:
    shutil.rmtree(library.parent, ignore_errors=True)


SHT_DYNSYM = 11


def elf_symbols(path: Path) -> set[str] | None:
    """The names a shared object defines (its dynamic symbol table), read without loading it.

    Parameters
    ----------
    path : Path
        The library.

    Returns
    -------
    set of str or None
        The defined symbols; an empty set for a file that is not a well-formed ELF object, and
        None where libraries are not ELF (not Linux), when no check is made.
    """
    try:
        data = path.read_bytes()
    except OSError:
        return set()
    if data[:4] != b"\x7fELF":
        return set() if os.uname().sysname == "Linux" else None
    try:
        wide, end = data[4] == 2, "<" if data[5] == 1 else ">"
        if wide:
            shoff = struct.unpack_from(end + "Q", data, 0x28)[0]
            shentsize, shnum = struct.unpack_from(end + "HH", data, 0x3A)
            sec_fmt, sym_fmt = end + "IIQQQQIIQQ", end + "IBBHQQ"
        else:
            shoff = struct.unpack_from(end + "I", data, 0x20)[0]
            shentsize, shnum = struct.unpack_from(end + "HH", data, 0x2E)
            sec_fmt, sym_fmt = end + "IIIIIIIIII", end + "IIIBBH"
        sections = [struct.unpack_from(sec_fmt, data, shoff + i * shentsize) for i in range(shnum)]
        names: set[str] = set()
        for sec in sections:
            if sec[1] != SHT_DYNSYM:
                continue
            offset, size, link, entsize = sec[4], sec[5], sec[6], sec[9]
            str_off = sections[link][4]
            for j in range(size // entsize):
                sym = struct.unpack_from(sym_fmt, data, offset + j * entsize)
                name_off, shndx = sym[0], sym[3] if wide else sym[5]
                if shndx != 0 and name_off:
                    stop = data.index(b"\0", str_off + name_off)
                    names.add(data[str_off + name_off:stop].decode("ascii", "replace"))
        return names
    except (struct.error, IndexError, ValueError, ZeroDivisionError):
        return set()


def compile_library(source: bytes, stem: str, cc: str, folder: Path,
                    verify: Callable[[Path], str | None] | None = None,
                    on_build: Callable[[], None] | None = None) -> Path:
    """Return the cached library for ``source``, compiling it if it is not there yet.

    The library and its checksum are built in a temporary folder that is renamed into
    place in one step; a process that loses the race uses the winner's library.

    Parameters
    ----------
    source : bytes
        The C source.
    stem : str
        The library's name without ``.so``.
    cc : str
        The compiler command.
    folder : Path
        The cache's library folder.
    verify : callable, optional
        ``verify(library)`` -> None when the newly built library loads and answers, else the
        reason; called before the checksum is written, so a failing library is never stamped.
    on_build : callable, optional
        Called once a build is decided, before the compiler starts (the loader starts its check of the
        source there, to run beside the compile); not called when the library is in the cache.

    Returns
    -------
    Path
        The library.

    Raises
    ------
    CacheWriteError
        ``folder`` could not be written (no space left on its disk, say).
    CompileError
        The compiler failed, or its output failed ``verify``.
    """
    flags = compiler_flags()
    target = library_path(source, cc, flags, stem, folder)
    if is_intact(target):
        return target
    try:
        return _build_into(source, stem, cc, flags, folder, target, verify, on_build)
    except OSError as exc:  # writing the source, the checksum, the folder: the compiler's own are CompileErrors
        raise CacheWriteError(f"kernel cache {folder} cannot be written ({exc.strerror or exc})") from exc


def _build_into(source: bytes, stem: str, cc: str, flags: tuple[str, ...], folder: Path, target: Path,
                verify: Callable[[Path], str | None] | None, on_build: Callable[[], None] | None) -> Path:
    """:func:`compile_library`'s build of ``target``, in a temporary folder of the process's beside it (the
    folders of builds whose process is gone, SIGKILLed say, are removed first)."""
    folder.mkdir(parents=True, exist_ok=True)
    remove_dead_writers(folder, BUILD_PREFIX)
    tmp = Path(tempfile.mkdtemp(dir=folder, prefix=f"{BUILD_PREFIX}{os.getpid()}-"))
    try:
        src = tmp / f"{stem}.c"
        src.write_bytes(source)
        out = tmp / target.name
        if on_build is not None:
            on_build()
        parts = parallel_parts(source)
        print(f"compiling kernels (first use)… {stem} with {cc} {' '.join(flags)}"
              f"{f', {parts} parts at once' if parts > 1 else ''}, into {folder}", file=sys.stderr, flush=True)
        build_library(cc, flags, src, out)
        src.unlink()
        problem = verify(out) if verify is not None else None
        if problem:
            raise CompileError(f"{cc} {' '.join(flags[:1])} ... wrote a library that does not work ({problem})")
        write_checksum(out, out.with_suffix(".sha256"))
        move_into_place(tmp, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return target


def move_into_place(built: Path, target: Path) -> None:
    """Rename the folder ``built`` (holding ``target``'s name and its ``.sha256``) to ``target``'s folder in one
    step; a process that got there first with an intact library wins, a broken folder in the way is replaced.

    Raises
    ------
    CompileError
        The folder could not be moved into place.
    """
    for _ in range(2):
        try:
            os.rename(built, target.parent)
            return
        except OSError:  # another process got there first, or a broken folder is in the way
            if is_intact(target):
                return
            discard(target)
    raise CompileError(f"could not move the compiled library into {target.parent}")
