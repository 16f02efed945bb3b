"""Load the kernels of an arm: compiled C through ctypes, or CasADi's VM as a fallback.

Each kernel is bound once with preallocated numpy buffers: fill ``kernel.inp[port]``,
call ``kernel()``, read ``kernel.out[port]``.  A compiled call costs about a microsecond
and allocates nothing; the VM fallback has the same interface and gives the same numbers.
Matrices are column-major (Fortran order), as CasADi stores them.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mmbc_casadi.arm.params import BUILTIN_MODELS, ArmParams, builtin_source_text
from mmbc_casadi.errors import KernelError
from mmbc_casadi.files import shipped
from mmbc_casadi.kernels.declaration import (
    ANALYSIS_KERNELS,
    ANALYSIS_SUFFIX,
    KERNELS,
    KERNELS_BY_NAME,
    ON_DEMAND,
    ON_DEMAND_PREFIX,
    Kernel,
    dim,
    input_shape,
)
from mmbc_casadi.kernels.fingerprint import c_basename, inputs_hash
from mmbc_casadi.runtime import compiler
from mmbc_casadi.validate import one_of

if TYPE_CHECKING:
    from mmbc_casadi.kernels.expressions import KernelBuilder

BACKENDS = ("auto", "compiled", "vm")


class KernelBackendWarning(UserWarning):
    """The kernels run slower than they could (no compiler, a bad cache, ...)."""


Buffers = dict[str, np.ndarray]


def _buffers(kernel: Kernel, n: int, given: Buffers | None = None) -> tuple[Buffers, Buffers]:
    """Input and output arrays of ``kernel``: new zeros, or the caller's arrays in ``given``.

    Vectors are 1-D, scalars shape (1,), matrices Fortran-ordered.  A given array must
    have that shape, dtype float64 and contiguous memory; it may be a view into a larger
    array (e.g. one element of a per-filter vector), which the kernel then reads or writes
    in place.
    """
    given = given or {}
    unknown = set(given) - set(kernel.inputs) - {o[0] for o in kernel.outputs}
    if unknown:
        raise KernelError(f"{kernel.name}: no port named {', '.join(sorted(unknown))}")

    def make(port: str, rows: int, cols: int) -> np.ndarray:
        shape = (rows,) if cols == 1 else (rows, cols)
        if port in given:
            a = given[port]
            if a.shape != shape or a.dtype != np.float64 or not a.flags.f_contiguous:
                raise KernelError(f"{kernel.name}.{port}: need a contiguous float64 array of shape {shape}")
            return a
        return np.zeros(shape, order="F")

    inp = {p: make(p, *input_shape(p, n, kernel.bank_size)) for p in kernel.inputs}
    out = {o: make(o, dim(r, n, kernel.bank_size), dim(c, n, kernel.bank_size)) for o, r, c in kernel.outputs}
    return inp, out


class CompiledKernel:
    """A generated C function bound with preallocated buffers."""

    def __init__(self, lib: ctypes.CDLL, kernel: Kernel, n: int, given: Buffers | None = None,
                 prefix: str = "") -> None:
        self.name = kernel.name
        self.inp, self.out = _buffers(kernel, n, given)
        fn = getattr(lib, f"{prefix}{kernel.name}")  # exported as mmbc_<arm>_<kernel>
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        work = getattr(lib, f"{prefix}{kernel.name}_work")
        sizes = [ctypes.c_int() for _ in range(4)]
        if work(*[ctypes.byref(s) for s in sizes]) != 0:
            raise KernelError(f"{kernel.name}_work failed")
        sz_arg, sz_res, sz_iw, sz_w = (max(s.value, 1) for s in sizes)
        self.work_sizes = (sz_arg, sz_res, sz_iw, sz_w)  # what a C caller allocates (mmbc export-c)
        self._arg = (ctypes.c_void_p * sz_arg)(*[self.inp[p].ctypes.data for p in kernel.inputs])
        self._res = (ctypes.c_void_p * sz_res)(*[self.out[o[0]].ctypes.data for o in kernel.outputs])
        self._iw = (ctypes.c_int * sz_iw)()
        self._w = (ctypes.c_double * sz_w)()
        self._fn = fn
        self._ptrs = tuple(ctypes.addressof(o) for o in (self._arg, self._res, self._iw, self._w))
        self._slot = {p: (self._arg, i, self.inp) for i, p in enumerate(kernel.inputs)}
        self._slot.update({o[0]: (self._res, i, self.out) for i, o in enumerate(kernel.outputs)})

    def point(self, port: str, array: np.ndarray) -> None:
        """Read (or write) ``port`` from ``array`` from now on: a contiguous float64 array of the port's size.

        Cheap enough to call every sample, e.g. to aim an output at the next row of a log.
        """
        table, i, arrays = self._slot[port]
        table[i] = array.ctypes.data
        arrays[port] = array

    def aimer(self, port: str, log: np.ndarray) -> Any:
        """A function ``f(k)`` that points ``port`` at row ``k`` of ``log`` (a C-contiguous float64 array, each row
        the port's value): one address written per call, no array made (the per-sample pointing of a loop).

        Raises
        ------
        KernelError
            A log that is not C-contiguous float64.
        """
        if not log.flags.c_contiguous or log.dtype != np.float64:
            raise KernelError(f"{self.name}.{port}: the log must be a C-contiguous float64 array")
        table, i, arrays = self._slot[port]
        arrays[port] = log  # kept alive with the kernel
        base, stride = log.ctypes.data, log.strides[0]

        def aim(k: int) -> None:
            table[i] = base + k * stride

        return aim

    def schedule(self, logs: dict[str, np.ndarray], first: int, last: int) -> None:
        """Call the kernel for k = first..last, each port in ``logs`` aimed at row k of its log.

        The pointer tables of every sample are computed up front; a sample then costs one call, handed its
        rows of those tables (the kernel's own tables then hold the last sample's).  Logs must be C-contiguous
        float64.
        """
        rows = last - first + 1
        tables = []
        for table in (self._arg, self._res):
            t = np.array([ctypes.cast(table, ctypes.POINTER(ctypes.c_void_p))[i] or 0 for i in range(len(table))],
                         dtype=np.uint64)
            tables.append(np.tile(t, (rows, 1)))
        for port, log in logs.items():
            if not log.flags.c_contiguous or log.dtype != np.float64:
                raise KernelError(f"{self.name}.{port}: the log must be a C-contiguous float64 array")
            table, i, arrays = self._slot[port]
            arrays[port] = log
            which = 0 if table is self._arg else 1
            tables[which][:, i] = log.ctypes.data + (first + np.arange(rows, dtype=np.uint64)) * log.strides[0]
        a_base, r_base = tables[0].ctypes.data, tables[1].ctypes.data
        a_step, r_step = tables[0].strides[0], tables[1].strides[0]
        fn, iw, w = self._fn, self._ptrs[2], self._ptrs[3]
        for j in range(rows):
            if fn(a_base + j * a_step, r_base + j * r_step, iw, w, 0) != 0:
                raise KernelError(f"kernel {self.name} returned an error at sample {first + j}")
        ctypes.memmove(self._arg, a_base + (rows - 1) * a_step, ctypes.sizeof(self._arg))
        ctypes.memmove(self._res, r_base + (rows - 1) * r_step, ctypes.sizeof(self._res))

    def __call__(self) -> None:
        if self._fn(*self._ptrs, 0) != 0:
            raise KernelError(f"kernel {self.name} returned an error")


class VMKernel:
    """The same kernel evaluated by CasADi's virtual machine (slow; no compiler needed)."""

    def __init__(self, function, kernel: Kernel, n: int, given: Buffers | None = None) -> None:
        self.name = kernel.name
        self.inp, self.out = _buffers(kernel, n, given)
        self._f = function
        self._in_order = kernel.inputs
        self._out_order = [o[0] for o in kernel.outputs]

    @property
    def work_sizes(self) -> tuple[int, int, int, int]:
        """The work-buffer sizes the generated C of this kernel asks for (its ``_work``: CasADi's sz_arg, sz_res,
        sz_iw, sz_w of the same Function)."""
        f = self._f
        return max(f.sz_arg(), 1), max(f.sz_res(), 1), max(f.sz_iw(), 1), max(f.sz_w(), 1)

    def point(self, port: str, array: np.ndarray) -> None:
        """As :meth:`CompiledKernel.point`."""
        (self.inp if port in self.inp else self.out)[port] = array

    def schedule(self, logs: dict[str, np.ndarray], first: int, last: int) -> None:
        """As :meth:`CompiledKernel.schedule` (here one port at a time: the VM is slow anyway)."""
        aims = [self.aimer(port, log) for port, log in logs.items()]
        for k in range(first, last + 1):
            for aim in aims:
                aim(k)
            self()

    def aimer(self, port: str, log: np.ndarray) -> Any:
        """A function ``f(k)`` that points ``port`` at row ``k`` of ``log`` (each row a matrix, column by column)."""
        rows = log.reshape(log.shape[0], -1) if log.ndim > 1 else log.reshape(-1, 1)
        shape = (self.inp if port in self.inp else self.out)[port].shape

        def aim(k: int) -> None:  # a row's memory holds a matrix column by column
            self.point(port, rows[k].reshape(shape, order="F"))

        return aim

    def __call__(self) -> None:
        res = self._f.call([self.inp[p] for p in self._in_order])
        for name, value in zip(self._out_order, res):
            self.out[name].reshape(-1, order="F")[:] = np.asarray(value).reshape(-1, order="F")


@dataclass
class KernelSet:
    """Every kernel of one arm, bound and ready, plus where they came from."""

    params: ArmParams
    backend: str  # "compiled" or "vm"
    manifest: dict
    library: Path | None = None
    kernels: Mapping[str, CompiledKernel | VMKernel] = field(default_factory=dict)
    _lib: ctypes.CDLL | None = None

    def __getitem__(self, name: str) -> CompiledKernel | VMKernel:
        if name not in self.kernels and name in _LATER_NAMES and self.backend == "compiled":
            self.kernels[name] = self.fresh(name)  # type: ignore[index]
        return self.kernels[name]

    def symbol(self, name: str) -> tuple[Path, str]:
        """The compiled library that defines kernel ``name`` and the kernel's exported symbol there (for a C
        program that calls it): the arm's library, or its analysis library (built when first asked for)."""
        if name in _ANALYSIS_NAMES:
            path, prefix = analysis_library(self.params)[1:]
            return path, f"{prefix}{name}"
        return self.library, f"{self.manifest.get('symbol_prefix', '')}{name}"  # type: ignore[return-value]

    def fresh(self, name: str, **given: np.ndarray) -> CompiledKernel | VMKernel:
        """Another binding of one kernel: its own buffers, except the ports given as arrays.

        A kernel of :data:`~mmbc_casadi.kernels.declaration.ON_DEMAND` (compiled backend) is generated and
        compiled into the cache when first used (:func:`on_demand_library`), one of
        :data:`~mmbc_casadi.kernels.declaration.ANALYSIS_KERNELS` into the arm's analysis library
        (:func:`analysis_library`)."""
        if self.backend == "compiled":
            if name in _ON_DEMAND_NAMES:
                return CompiledKernel(on_demand_library(name), KERNELS_BY_NAME[name], self.params.dof, given,
                                      ON_DEMAND_PREFIX)
            if name in _ANALYSIS_NAMES:
                lib, _, prefix = analysis_library(self.params)
                return CompiledKernel(lib, KERNELS_BY_NAME[name], self.params.dof, given, prefix)
            if self._lib is None:
                self._lib = ctypes.CDLL(str(self.library))
            return CompiledKernel(self._lib, KERNELS_BY_NAME[name], self.params.dof, given,
                                  self.manifest.get("symbol_prefix", ""))
        return VMKernel(self[name]._f, KERNELS_BY_NAME[name], self.params.dof, given)  # type: ignore[union-attr]


@dataclass(frozen=True)
class LibraryKind:
    """One of an arm's two kernel libraries: its kernels, its files' stem and how a new build of it is probed.

    Attributes
    ----------
    name : str
        ``"main"`` (the arm's generated C, shipped for a built-in arm) or ``"analysis"`` (generated into the cache
        and built there when first used: :func:`analysis_library`).
    suffix : str
        Added to the arm's stem ``mmbc_<arm>`` for the files' stem.
    kernels : tuple of Kernel
        The kernels it defines.
    probe : tuple of str
        The kernel :func:`probe` evaluates and its output, a mass matrix (kg m^2).
    """

    name: str
    suffix: str
    kernels: tuple[Kernel, ...]
    probe: tuple[str, str]

    def stem(self, params: ArmParams) -> str:
        """The stem of the library's files for ``params``, e.g. ``mmbc_puma560_analysis``."""
        return f"{c_basename(params)}{self.suffix}"

    def render(self, params: ArmParams) -> dict[str, bytes]:
        """The library's generated files (CasADi and the symbolic model: seconds)."""
        from mmbc_casadi.kernels import generate

        return generate.render(params) if self is MAIN else generate.render_analysis(params)


MAIN = LibraryKind("main", "", KERNELS, ("mass_matrix", "M"))
"""The arm's library: the kernels of its generated C."""

ANALYSIS = LibraryKind("analysis", ANALYSIS_SUFFIX, ANALYSIS_KERNELS, ("payload_split", "M0"))
"""The arm's analysis library (:data:`~mmbc_casadi.kernels.declaration.ANALYSIS_KERNELS`)."""

LIBRARY_KINDS = {kind.name: kind for kind in (MAIN, ANALYSIS)}


def _read_generated(folder: Any, base: str, where: str) -> tuple[bytes, dict]:
    """The C source and manifest in ``folder``, both checked for shape; a KernelError naming what is wrong."""
    try:
        manifest = json.loads(folder.joinpath(f"{base}.json").read_text("utf-8"))
        source = folder.joinpath(f"{base}.c").read_bytes()
    except (OSError, ValueError) as exc:  # missing, a folder in place of a file, unreadable, not JSON
        raise KernelError(f"{where}: generated kernels missing or unreadable ({type(exc).__name__}: "
                          f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    if not isinstance(manifest, dict):
        raise KernelError(f"{where}/{base}.json: expected a JSON object, got {type(manifest).__name__}")
    files = manifest.get("files")
    if not isinstance(files, dict) or not isinstance(files.get(f"{base}.c"), str):
        raise KernelError(f"{where}/{base}.json: no 'files' table with the hash of {base}.c")
    if not isinstance(manifest.get("inputs_hash"), str):
        raise KernelError(f"{where}/{base}.json: no 'inputs_hash'")
    if hashlib.sha256(source).hexdigest() != files[f"{base}.c"]:
        raise KernelError(f"{where}/{base}.c does not match its manifest (edited by hand?)")
    return source, manifest


_GENERATED_HERE: set[str] = set()
"""SHA-256 of C sources this process generated itself (no need to check them against the model again)."""


def _is_shipped(params: ArmParams) -> bool:
    """A built-in arm with its shipped parameter file: its generated C is the package's ``generated/``."""
    return params.name in BUILTIN_MODELS and params.source_text == builtin_source_text(params.name)


def generated_folder(params: ArmParams) -> Path:
    """The folder holding ``params``' generated C, header and manifest (the package's ``generated/`` for a
    built-in arm, else the kernel cache's, generated first where missing): what ``mmbc export-c`` copies."""
    _generated_files(params)
    if _is_shipped(params):
        return shipped("_generated", "generated")
    return compiler.cache_dir() / "models" / f"{params.name}-{inputs_hash(params)[:16]}"


def _generated_files(params: ArmParams) -> tuple[bytes, dict]:
    """C source and manifest for ``params``: shipped ones for a built-in model, else generated.

    A shipped folder that is missing, malformed or stale is refused with the command that
    regenerates it; a cached folder of a user's parameter file that is malformed is generated again.
    """
    base = c_basename(params)
    want = inputs_hash(params)
    if _is_shipped(params):
        try:
            source, manifest = _read_generated(shipped("_generated", "generated"), base, "generated")
        except KernelError as exc:
            raise KernelError(f"{exc}; run 'python -m mmbc_casadi.codegen'") from None
        if manifest.get("inputs_hash") != want:
            raise KernelError(
                "generated/ is stale: it was made from another model, parameter file or CasADi version "
                "than the one installed; run 'python -m mmbc_casadi.codegen' and reinstall"
            )
        return source, manifest
    return _cached_generated(params, MAIN)


def _cached_generated(params: ArmParams, kind: LibraryKind) -> tuple[bytes, dict]:
    """C source and manifest of ``params``' library ``kind`` in the kernel cache's ``models/<arm>-<hash>``, generated
    there (the symbolic model built once) when missing or malformed: a parameter file of the user's, or an analysis
    library."""
    base, want = kind.stem(params), inputs_hash(params)
    folder = _writable(compiler.cache_dir() / "models") / f"{params.name}-{want[:16]}"
    try:
        source, manifest = _read_generated(folder, base, str(folder))
        if manifest["inputs_hash"] != want:
            raise KernelError(f"{folder}/{base}.json: made from other inputs")
        return source, manifest
    except KernelError as exc:
        if folder.joinpath(f"{base}.json").exists() or folder.joinpath(f"{base}.c").exists():
            warnings.warn(f"{exc}; generating it again", KernelBackendWarning, stacklevel=4)
            for suffix in (".c", ".h", ".json"):
                stale = folder / f"{base}{suffix}"
                shutil.rmtree(stale, ignore_errors=True) if stale.is_dir() else stale.unlink(missing_ok=True)
    files = kind.render(params)
    folder.mkdir(parents=True, exist_ok=True)
    from mmbc_casadi.kernels import generate

    generate.write(files, folder)
    _GENERATED_HERE.add(hashlib.sha256(files[f"{base}.c"]).hexdigest())
    return _read_generated(folder, base, str(folder))


def expected_symbols(prefix: str = "", kernels: tuple[Kernel, ...] = KERNELS) -> set[str]:
    """The names the loader looks up in a kernel library: each kernel's function and its ``_work`` sizes,
    exported with the manifest's ``symbol_prefix`` (``mmbc_<arm>_``); ``kernels``: the library's (default: an
    arm's)."""
    return {f"{prefix}{name}" for k in kernels for name in (k.name, f"{k.name}_work")}


_ON_DEMAND_NAMES = {k.name for k in ON_DEMAND}
_ANALYSIS_NAMES = {k.name for k in ANALYSIS_KERNELS}
_LATER_NAMES = _ON_DEMAND_NAMES | _ANALYSIS_NAMES
"""Kernels a compiled :class:`KernelSet` binds when first asked for: from the libraries built at first use."""
_ON_DEMAND_LIBS: dict[tuple[str, str, tuple[str, ...]], ctypes.CDLL] = {}
_ANALYSIS_LIBS: dict[tuple[str, str, tuple[str, ...]], tuple[ctypes.CDLL, Path, str]] = {}


def analysis_manifest(params: ArmParams) -> tuple[Path, dict]:
    """The C file of ``params``' analysis library in the kernel cache (generated there when missing: seconds) and
    its manifest (the kernels' ports and instructions), for a program or a study that reads them."""
    _cached_generated(params, ANALYSIS)
    folder = compiler.cache_dir() / "models" / f"{params.name}-{inputs_hash(params)[:16]}"
    base = ANALYSIS.stem(params)
    return folder / f"{base}.c", json.loads(folder.joinpath(f"{base}.json").read_text("utf-8"))


def analysis_library(params: ArmParams) -> tuple[ctypes.CDLL, Path, str]:
    """The loaded analysis library of ``params`` (:data:`ANALYSIS`), its file and its symbols' prefix: its C
    generated into the kernel cache when missing (:func:`_cached_generated`, the path of a user's parameter file;
    seconds), compiled into the cache's ``lib/`` on the first use anywhere (its C checked against the model and the
    build probed, as the arm's library's), found there afterwards.

    Raises
    ------
    KernelError
        No C compiler, or the compile failed.
    """
    cc = compiler.find_compiler()
    if cc is None:
        raise KernelError(f"{params.name}: no C compiler found to compile its analysis kernels (set MMBC_CC, or "
                          "install gcc, or load the model with backend='vm')")
    key = (inputs_hash(params), cc, compiler.compiler_flags())
    if key not in _ANALYSIS_LIBS:
        source, manifest = _cached_generated(params, ANALYSIS)
        prefix = manifest.get("symbol_prefix", "")
        try:
            path = _cached_library(params, source, cc, prefix, ANALYSIS)
        except compiler.CompileError as exc:
            raise KernelError(f"{params.name} analysis kernels: {exc}") from None
        problem = library_problem(path, prefix, ANALYSIS.kernels)
        if problem is not None:
            raise KernelError(f"kernel library {path} {problem}")
        _ANALYSIS_LIBS[key] = (ctypes.CDLL(str(path)), path, prefix)
    return _ANALYSIS_LIBS[key]


def on_demand_library(name: str) -> ctypes.CDLL:
    """The loaded library of one on-demand kernel (a bank update outside the shipped sizes), the same for every
    arm: its C generated in this process (CasADi, no arm: ``generate.render_on_demand``, a tenth of a second) and
    compiled into the cache's ``lib/`` on the first use anywhere (a second or two), found there afterwards.

    Raises
    ------
    KernelError
        No C compiler, or the compile failed.
    """
    cc = compiler.find_compiler()
    if cc is None:
        raise KernelError(f"{name}: no C compiler found to compile it (set MMBC_CC, or install gcc)")
    key = (name, cc, compiler.compiler_flags())
    if key not in _ON_DEMAND_LIBS:
        from mmbc_casadi.kernels import generate

        source = generate.render_on_demand(name)
        kernels = (KERNELS_BY_NAME[name],)
        folder = _writable(compiler.cache_dir() / "lib")

        def verify(lib: Path) -> str | None:
            names = compiler.elf_symbols(lib)
            missing = [] if names is None else sorted(expected_symbols(ON_DEMAND_PREFIX, kernels) - names)
            return f"{len(missing)} kernel symbols missing, e.g. {missing[0]}" if missing else None

        try:
            path = compiler.compile_library(source, f"{ON_DEMAND_PREFIX}{name}", cc, folder, verify=verify)
        except compiler.CompileError as exc:
            raise KernelError(f"{name}: {exc}") from None
        problem = library_problem(path, ON_DEMAND_PREFIX, kernels)
        if problem is not None:
            raise KernelError(f"kernel library {path} {problem}")
        _ON_DEMAND_LIBS[key] = ctypes.CDLL(str(path))
    return _ON_DEMAND_LIBS[key]


def probe(library: str, dof: int, prefix: str = "", kind: str = "main") -> str | None:
    """Load ``library``, bind every kernel of the library ``kind`` (:data:`LIBRARY_KINDS`) and evaluate its mass
    matrix (:attr:`LibraryKind.probe`): None if it answers, else the reason.

    Run in a subprocess on a newly built library (:func:`verify_library`), so a library that
    crashes when loaded cannot take the caller down.

    Parameters
    ----------
    library : str
        The shared object.
    dof : int
        The arm's joints.
    prefix : str
        The exported symbols' prefix.
    kind : str
        ``"main"`` or ``"analysis"``.

    Returns
    -------
    str or None
        What is wrong, or None.
    """
    which = LIBRARY_KINDS[kind]
    try:
        lib = ctypes.CDLL(library)
        kernels = {k.name: CompiledKernel(lib, k, dof, prefix=prefix) for k in which.kernels}
    except (OSError, AttributeError, KernelError) as exc:
        return f"{type(exc).__name__}: {exc}"
    name, output = which.probe
    k = kernels[name]
    for port, buf in k.inp.items():
        buf[...] = 1.0 if port == "payload" else 0.3
    k()
    m = k.out[output]
    if not (np.all(np.isfinite(m)) and np.allclose(m, m.T, rtol=1e-9, atol=1e-12) and np.all(np.diag(m) > 0)):
        return f"{name} gave {m.tolist()}, not a symmetric matrix with a positive diagonal"
    return None


def verify_library(library: Path, dof: int, prefix: str = "", kind: LibraryKind | None = None) -> str | None:
    """Whether a newly built ``library`` defines the kernels and answers (checked in a subprocess).

    Parameters
    ----------
    library : Path
        The shared object.
    dof : int
        The arm's joints.
    prefix : str
        The exported symbols' prefix.
    kind : LibraryKind, optional
        Which library it is (default :data:`MAIN`).

    Returns
    -------
    str or None
        What is wrong, or None when it works.
    """
    kind = kind or MAIN
    names = compiler.elf_symbols(library)
    if names is not None:
        missing = sorted(expected_symbols(prefix, kind.kernels) - names)
        if missing:
            return f"{len(missing)} kernel symbols missing, e.g. {missing[0]}"
    code = ("import sys; from mmbc_casadi.runtime.loader import probe; "
            "r = probe(sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]); print(r or ''); "
            "sys.exit(1 if r else 0)")
    try:
        res = subprocess.run([sys.executable, "-c", code, str(library), str(dof), prefix, kind.name],
                             capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"could not be checked: {exc}"
    if res.returncode != 0:
        lines = (res.stdout.strip() or res.stderr.strip() or f"exit code {res.returncode}").splitlines()
        return lines[-1]
    return None


def check_source(params: ArmParams, source: bytes, kind: LibraryKind | None = None) -> None:
    """Refuse C that is not what the installed model generates (as ``python -m mmbc_casadi.codegen --check`` does).

    Called before a library is built from ``source`` (once per source, compiler and flags), so a
    hand-edited ``.c`` with a manifest edited to match is never compiled and run.

    ``kind``: the library ``source`` is the C of (default :data:`MAIN`).

    Raises
    ------
    KernelError
        ``source`` differs from the model's generated C.
    """
    if hashlib.sha256(source).hexdigest() in _GENERATED_HERE:
        return
    kind = kind or MAIN
    base = kind.stem(params)
    if kind.render(params)[f"{base}.c"] != source:
        raise KernelError(f"{base}.c differs from what the model {params.name!r} generates, though its manifest "
                          "matches it (edited by hand?); run 'python -m mmbc_casadi.codegen'")
    _GENERATED_HERE.add(hashlib.sha256(source).hexdigest())


def _private_folder_problem(folder: Path) -> str | None:
    """Why ``folder`` may not hold this user's kernels (a symlink, not a folder, another user's, writable by
    others), or None: the checks of :func:`tempfile.mkdtemp`'s folders, for a folder at a predictable name."""
    try:
        st = folder.lstat()
    except OSError as exc:
        return f"cannot be read ({exc.strerror})"
    if stat.S_ISLNK(st.st_mode) or not stat.S_ISDIR(st.st_mode):
        return "not a folder" + (" (a symlink)" if stat.S_ISLNK(st.st_mode) else "")
    if st.st_uid != os.getuid():
        return f"owned by uid {st.st_uid}, not by you (uid {os.getuid()})"
    if st.st_mode & 0o022:
        return f"writable by others (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def _fallback_folder(name: str) -> tuple[Path, str]:
    """This user's folder ``name`` in the temporary folder, and what the warning adds about it.

    ``$TMPDIR/mmbc_casadi-<uid>`` is created with mode 0700; one already there is used only when it is this
    user's own folder that no one else can write (:func:`_private_folder_problem`), else a new private
    folder (:func:`tempfile.mkdtemp`) is used, and the warning says why.
    """
    base = Path(tempfile.gettempdir()) / f"mmbc_casadi-{os.getuid()}"
    try:
        base.mkdir(mode=0o700)
    except FileExistsError:
        pass
    except OSError as exc:
        return Path(tempfile.mkdtemp(prefix=f"{base.name}-")) / name, f" ({base}: {exc.strerror})"
    problem = _private_folder_problem(base)
    if problem is not None:
        return Path(tempfile.mkdtemp(prefix=f"{base.name}-")) / name, f" ({base} is refused: {problem})"
    return base / name, ""


def _writable(folder: Path) -> Path:
    """``folder`` if it can be written, else a private temporary folder (with a warning: :func:`_fallback_folder`)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-"):
            return folder
    except OSError as exc:
        return _fall_back(folder, f"kernel cache {folder} is not writable ({exc.strerror})") or folder


def _fall_back(folder: Path, reason: str) -> Path | None:
    """The fallback folder for the cache's ``folder`` (:func:`_fallback_folder`), made, after one warning:
    ``reason``, and where; None when ``folder`` is that folder already."""
    alt, why = _fallback_folder(folder.name)
    if alt == folder:
        return None
    warnings.warn(f"{reason}; using {alt}{why}", KernelBackendWarning, stacklevel=4)
    alt.mkdir(mode=0o700, parents=True, exist_ok=True)
    return alt


def library_problem(library: Path, prefix: str = "", kernels: tuple[Kernel, ...] = KERNELS) -> str | None:
    """Why ``library`` must not be loaded, or None: it fails its checksum (:func:`compiler.is_intact`) or does
    not define the kernels (its symbols, read without loading it: :func:`expected_symbols`).

    Checked before every ``dlopen`` of a kernel library, wherever it comes from (the install, the cache, a build).
    """
    if not compiler.is_intact(library):
        return "is corrupt (checksum mismatch)"
    names = compiler.elf_symbols(library)
    if names is not None and not expected_symbols(prefix, kernels) <= names:
        return "does not define the kernels (not built from this source)"
    return None


def _source_check(params: ArmParams, source: bytes, prefix: str, kind: LibraryKind) -> tuple[Any, Any]:
    """``(start, verify)`` for :func:`compiler.compile_library`: ``start()`` begins :func:`check_source` in a
    thread, beside the compile (the first call; later ones do nothing); ``verify(library)`` awaits it (raising its
    error) and then :func:`verify_library`.
    """
    import threading

    verdict: list[BaseException | None] = []

    def check() -> None:
        try:
            check_source(params, source, kind)
            verdict.append(None)
        except BaseException as exc:  # handed to the main thread
            verdict.append(exc)

    thread = threading.Thread(target=check, daemon=True)

    def verify(lib: Path) -> str | None:
        thread.join()
        if verdict and verdict[0] is not None:
            raise verdict[0]
        return verify_library(lib, params.dof, prefix, kind)

    def start() -> None:  # once: a build retried in another folder awaits the same check
        if thread.ident is None:
            thread.start()

    return start, verify


def _cached_library(params: ArmParams, source: bytes, cc: str, prefix: str, kind: LibraryKind | None = None) -> Path:
    """The cache's library ``kind`` (default :data:`MAIN`) of ``source``: the one there, unless it is broken, else
    built (its C checked against the model while it compiles: :func:`check_source`).

    A cache that cannot take the build (a full disk) is given up for the fallback folder, as an unwritable one
    is (:func:`_fallback_folder`, one warning).
    """
    kind = kind or MAIN
    folder = _writable(compiler.cache_dir() / "lib")
    stem = kind.stem(params)
    target = compiler.library_path(source, cc, compiler.compiler_flags(), stem, folder)
    problem = library_problem(target, prefix, kind.kernels) if target.parent.exists() else None
    if problem is not None:
        warnings.warn(f"cached kernel library {target} {problem}; rebuilding", KernelBackendWarning, stacklevel=4)
        compiler.discard(target)
    start, verify = _source_check(params, source, prefix, kind)
    try:
        return compiler.compile_library(source, stem, cc, folder, verify=verify, on_build=start)
    except compiler.CacheWriteError as exc:
        alt = _fall_back(folder, str(exc))
        if alt is None:  # the fallback folder is full too
            raise
        return compiler.compile_library(source, stem, cc, alt, verify=verify, on_build=start)


def _installed(params: ArmParams, source: bytes, prefix: str) -> Path | None:
    """The library built into the package at install time from ``source`` (:func:`compiler.installed_library`),
    if it defines the kernels; else None, with a warning when one is there but broken.

    No source check: the library was not compiled from the cache, and its stamp names this very C.
    """
    library = compiler.installed_library(source, c_basename(params))
    problem = None if library is None else library_problem(library, prefix)
    if problem is not None:
        warnings.warn(f"installed kernel library {library} {problem}; using the cache", KernelBackendWarning,
                      stacklevel=4)
        return None
    return library


def _load_compiled(params: ArmParams, source: bytes, manifest: dict, cc: str) -> KernelSet:
    prefix = manifest.get("symbol_prefix", "")
    path = _installed(params, source, prefix) or _cached_library(params, source, cc, prefix)
    problem = library_problem(path, prefix)
    if problem is not None:  # replaced since it was checked or built
        raise compiler.CompileError(f"kernel library {path} {problem}")
    lib = ctypes.CDLL(str(path))
    kernels = {k.name: CompiledKernel(lib, k, params.dof, prefix=prefix) for k in KERNELS}
    return KernelSet(params, "compiled", manifest, path, kernels)


def vm_functions_path(params: ArmParams) -> Path:
    """The folder where the kernel cache keeps ``params``' kernels as serialized CasADi Functions (the VM's cache),
    one file per kernel (``<kernel>.casadi``, with its checksum).

    Named by :func:`inputs_hash`, which covers the CasADi version, the parameters and the model's source."""
    return compiler.cache_dir() / "vm" / f"{c_basename(params)}-{inputs_hash(params)[:16]}"


class VMFunctions(Mapping):
    """Every declared kernel of one arm as a CasADi Function, by name (in the order of :data:`KERNELS`), each
    made when first asked for.

    A kernel is read from the kernel cache (:func:`vm_functions_path`; milliseconds) when an intact copy is
    there; else it is built from the symbolic model (with what it calls; tenths of a second to seconds) and
    stored there, unless the cache cannot be written.  A copy that does not match its checksum, or holds
    another Function, is built anew.

    Parameters
    ----------
    params : ArmParams
        The arm.
    builder : KernelBuilder, optional
        The :class:`~mmbc_casadi.kernels.expressions.KernelBuilder` of ``params``' symbolic model to build missing
        kernels with (one that has built some already, e.g. for ``generate.render``, shares them); default: a new
        one, made when a kernel is first missing.
    """

    def __init__(self, params: ArmParams, builder: KernelBuilder | None = None) -> None:
        self.params = params
        self.folder = vm_functions_path(params)
        self._functions: dict[str, Any] = {}
        self._builder = builder

    def __getitem__(self, name: str) -> Any:
        if name not in KERNELS_BY_NAME:
            raise KeyError(name)
        if name not in self._functions:
            function = self._read(name)
            self._functions[name] = self._build(name) if function is None else function
        return self._functions[name]

    def __iter__(self) -> Iterator[str]:
        return (k.name for k in KERNELS)

    def __len__(self) -> int:
        return len(KERNELS)

    def _path(self, name: str) -> Path:
        return self.folder / f"{name}.casadi"

    def _read(self, name: str) -> Any:
        import casadi as ca

        path = self._path(name)
        if compiler.is_intact(path):
            try:
                function = ca.Function.load(str(path))
                if function.name() == name:
                    return function
            except RuntimeError:  # written by a CasADi that reads it differently: build anew
                pass
        return None

    def _build(self, name: str) -> Any:
        if self._builder is None:
            from mmbc_casadi.arm.symbolic import build
            from mmbc_casadi.kernels.expressions import KernelBuilder

            self._builder = KernelBuilder(build(self.params))
        function = self._builder.function(name)
        path = self._path(name)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            try:
                function.save(str(tmp))
                compiler.write_checksum(tmp, path.with_suffix(".sha256"))
                os.replace(tmp, path)
            finally:
                tmp.unlink(missing_ok=True)
        except OSError:  # a read-only cache: the next process builds it again
            pass
        return function


def vm_functions(params: ArmParams, builder: KernelBuilder | None = None) -> VMFunctions:
    """``params``' kernels as CasADi Functions, each read from the kernel cache or built when first asked for
    (:class:`VMFunctions`, which takes ``builder``)."""
    return VMFunctions(params, builder)


class _VMKernels(Mapping):
    """``kernels[name]``: a :class:`VMKernel` of one arm's :class:`VMFunctions`, bound when first asked for."""

    def __init__(self, functions: VMFunctions) -> None:
        self._functions = functions
        self._bound: dict[str, VMKernel] = {}

    def __getitem__(self, name: str) -> VMKernel:
        if name not in self._bound:
            self._bound[name] = VMKernel(self._functions[name], KERNELS_BY_NAME[name], self._functions.params.dof)
        return self._bound[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._functions)

    def __len__(self) -> int:
        return len(self._functions)


def load_vm(params: ArmParams, manifest: dict | None = None) -> KernelSet:
    """Kernels evaluated by CasADi's VM (no compiler involved), each made when first used (:class:`VMFunctions`)."""
    return KernelSet(params, "vm", manifest or {}, None, _VMKernels(vm_functions(params)))


_CACHE: dict[tuple[str, str], KernelSet] = {}


def load_kernels(params: ArmParams, backend: str = "auto") -> KernelSet:
    """Bind every kernel of ``params``.

    ``backend``: ``"compiled"`` (C; error if no compiler), ``"vm"`` (CasADi VM), or
    ``"auto"`` (C, falling back to the VM with one warning when no compiler works).
    One set per (model, backend) is kept per process.
    """
    one_of("backend", backend, BACKENDS)  # the same ValidationError as load_model's
    key = (inputs_hash(params), backend)
    if key in _CACHE:
        return _CACHE[key]
    if backend == "vm":
        ks = load_vm(params)
    else:
        source, manifest = _generated_files(params)
        cc = compiler.find_compiler()  # a malformed MMBC_CC is a ValidationError
        try:
            if cc is None:
                raise compiler.CompileError("no C compiler found (set MMBC_CC, or install gcc)")
            ks = _load_compiled(params, source, manifest, cc)
        except compiler.CompileError as exc:
            if backend == "compiled":
                raise KernelError(str(exc)) from None
            warnings.warn(f"{exc}; kernels run in CasADi's VM, about 30x slower", KernelBackendWarning, stacklevel=2)
            ks = load_vm(params, manifest)
    _CACHE[key] = ks
    return ks
