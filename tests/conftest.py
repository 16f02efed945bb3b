"""Fixtures shared by every test folder.

The kernel library is compiled at most once per session, into the session's kernel cache:
``$MMBC_CACHE_DIR`` as given (CI gives a fresh folder, so it compiles there like a new user)
or the default ``~/.cache/mmbc_casadi``.  The variable is set for the whole session, so every
subprocess (the CLI, sweep workers, a Dask cluster) finds that one build.  A test that needs
a cache folder of its own gets a copy of the finished library (``seed_cache``).  A test that
builds the generated C itself is marked ``cold``: a cold cache or a rebuild is its point, or
(the C closed-loop example) its own program; its compiler stands the session's library in for
that C (``kernel_cc``, ``helpers/cold.py``).

Work that several tests share is done once per run, also when pytest-xdist runs the tests on
several workers (``helpers/shared.py``: the run's folder and a file lock): the session's kernel
library, the VM's serialized functions (``vm_functions_folder``), the generalization study's small
draw (``tests/studies/conftest.py``) and the built-in arm's rendering (``rendered``), which starts
in a background process when the first test starts (``prefetch``), if a selected test needs it.
"""

from __future__ import annotations

import pickle
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from helpers import shared
from helpers.cold import KernelCC, library_folder_name, rendering
from helpers.cold import kernel_cc as cold_kernel_cc
from helpers.render import fill_vm_cache

import mmbc_casadi
from mmbc_casadi.arm.params import BUILTIN_MODELS, load_params
from mmbc_casadi.kernels.fingerprint import c_basename
from mmbc_casadi.runtime import compiler, loader


@pytest.fixture(scope="session", autouse=True)
def session_cache(run_folder) -> Iterator[Path]:
    """The session's kernel cache folder, exported as ``MMBC_CACHE_DIR`` to every subprocess.

    ``MMBC_PREBUILT=0``: the tests exercise the cache, also in an install that carries a library built at
    install time (``tests/runtime/test_installed.py`` tests that one).  Such an install's libraries of the
    built-in arms are first copied into the cache where the default build would be (:func:`seed_from_install`),
    so that a fresh cache, as in CI, does not compile the arms again; a cold build is the ``cold`` tests' point.
    """
    folder = compiler.cache_dir().absolute()
    with shared.locked(run_folder / "seed-cache.lock"):
        seed_from_install(folder / "lib")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MMBC_CACHE_DIR", str(folder))
        mp.setenv("MMBC_PREBUILT", "0")
        yield folder


def seed_from_install(folder: Path) -> list[Path]:
    """Copy each built-in arm's library built at install time (``compiler.installed_library``: of today's
    generated C, intact) to where the cache's default build of that C would be, unless one is there.

    The copy is built at ``INSTALLED_FLAGS`` rather than the default ``-O1``: the same numbers to the last bit
    (no fast-math).  Returns the libraries copied; none in an editable install or with ``MMBC_PREBUILT=0``.
    """
    cc = compiler.find_compiler()
    copied = []
    for name in BUILTIN_MODELS if cc else ():
        params = load_params(name)
        source, _ = loader._generated_files(params)
        stem = c_basename(params)
        installed = compiler.installed_library(source, stem)
        target = compiler.library_path(source, cc, compiler.compiler_flags(), stem, folder)
        if installed is None or compiler.is_intact(target):
            continue
        folder.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=folder, prefix=".seed-"))
        try:
            for suffix in (".so", ".sha256"):
                shutil.copy(installed.with_suffix(suffix), tmp / target.with_suffix(suffix).name)
            compiler.move_into_place(tmp, target)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        copied.append(target)
    return copied


@pytest.fixture(scope="session")
def kernel_library(session_cache, run_folder) -> Path:
    """The built-in arm's compiled kernel library in the session cache: built here, once, if not there yet.

    Tests that run the package in a subprocess ask for it, so that the subprocess finds a warm cache.  Under
    pytest-xdist one worker builds it and the others wait (a cold cache is then compiled once, not once per
    worker; the core left free runs the background rendering of ``prefetch``).
    """
    with shared.locked(run_folder / "kernel-library.lock"):
        return loader.load_kernels(load_params("puma560"), "compiled").library


@pytest.fixture(scope="session")
def params():
    return load_params("puma560")


@pytest.fixture(scope="session")
def model(kernel_library):
    return mmbc_casadi.load_model("puma560", backend="compiled")


@pytest.fixture(scope="session")
def vm_functions_folder(session_cache, run_folder, request) -> Path:
    """The built-in arm's kernels serialized in the session cache (``loader.vm_functions``, every kernel): built
    once per run (seconds) if not there yet, by the first worker that asks.  When the run renders the arm, the
    rendering's kernels fill that cache (``helpers/render.py``): it is awaited, not done twice."""
    if _renders(request.session):
        request.getfixturevalue("rendered_file")
    params = load_params("puma560")
    with shared.locked(run_folder / "vm-functions.lock"):
        fill_vm_cache(params)
    return loader.vm_functions_path(params)


@pytest.fixture(scope="session")
def vm_model(vm_functions_folder):
    return mmbc_casadi.load_model("puma560", backend="vm")


@pytest.fixture
def seed_vm(vm_functions_folder, session_cache):
    """``seed(folder)``: a copy of the session's serialized kernels where the VM fallback looks in cache ``folder``
    (returns the copy's folder)."""

    def seed(folder: Path) -> Path:
        target = folder / vm_functions_folder.relative_to(session_cache)
        shutil.copytree(vm_functions_folder, target)
        return target

    return seed


@pytest.fixture
def seed_cache(kernel_library):
    """``seed(folder, flags=None, cc=None)``: a copy of the session's library where the loader looks in cache
    ``folder``.

    Returns the copied library's path.  ``flags``, ``cc``: the ``MMBC_CFLAGS`` and ``MMBC_CC`` the reading
    process will use, when not the configured ones (the copy then stands where that build would be).
    """

    def seed(folder: Path, flags: str | None = None, cc: str | None = None) -> Path:
        name = kernel_library.parent.name if flags is None and cc is None else library_folder_name(
            flags or " ".join(compiler.compiler_flags()), cc)
        target = folder / "lib" / name
        shutil.copytree(kernel_library.parent, target)
        return target / kernel_library.name

    return seed


@pytest.fixture(scope="session")
def run_folder(tmp_path_factory) -> Path:
    """A folder of this test run, shared by its pytest-xdist workers: work done there once serves them all."""
    return shared.run_folder(tmp_path_factory.getbasetemp())


@pytest.fixture(scope="session")
def kernel_cc(kernel_library) -> KernelCC:
    """The cold tests' stand-in compiler: the session's library in place of the generated C (``helpers/cold.py``)."""
    return cold_kernel_cc(kernel_library)


@pytest.fixture(scope="session")
def rendered_file(run_folder) -> Path:
    """``generate.render`` of the built-in arm (its generated C, header and manifest), pickled: for a subprocess
    (``tests/runtime/test_loader.py``'s probe) to read."""
    return rendering(run_folder / "rendered.pickle")()


@pytest.fixture(scope="session")
def rendered(rendered_file) -> dict[str, bytes]:
    """``generate.render`` of the built-in arm, rendered once per run."""
    return pickle.loads(rendered_file.read_bytes())


def _renders(session: pytest.Session) -> bool:
    """Whether a selected test needs the run's rendering."""
    needed = set().union(*(item.fixturenames for item in session.items))
    return bool(needed & {"rendered", "rendered_file", "render_once"})


@pytest.fixture(scope="session", autouse=True)
def prefetch(request, run_folder, session_cache) -> None:
    """Start the rendering in the background if the selected tests need it (seconds of CPU): it runs beside the
    first tests, on another core, instead of holding up the first test that needs it (in the session's cache
    environment: it fills the VM's cache too)."""
    if _renders(request.session):
        shared.prefetch(rendering(run_folder / "rendered.pickle"))


@pytest.fixture
def render_once(monkeypatch, rendered):
    """``generate.render`` of the built-in arm answered by the run's rendering instead of a new one (seconds each).

    Rendering is deterministic (``tests/kernels/test_generate.py`` tests it), so code that renders to compare or
    to write (``codegen.main``, the loader's check of the C it compiles) sees the same files.
    """
    from mmbc_casadi.kernels import generate

    def render(params):
        assert params.name == "puma560" and params.source_text == load_params("puma560").source_text
        return rendered

    monkeypatch.setattr(generate, "render", render)


LONGEST_FIRST = (
    "tests/studies/test_reproduce.py::test_reproduce_quick_writes_every_study",
    "tests/studies/test_linearization.py::test_without_pinocchio_the_bench_says_so",
    "tests/config/test_sweep.py::test_sigint_stops_a_sweep_at_once_without_worker_tracebacks_and_it_resumes",
    "tests/config/test_sweep.py::test_dask_local_cluster_equals_serial",
    "tests/test_cli.py::test_simulate_writes_metrics_and_timeseries",
    "tests/config/test_scenario.py::test_any_mapping_loads_or_raises_the_documented_error",
    "tests/config/test_sweep.py::test_a_scheduler_that_is_not_dask_gives_one_line_and_exit_2",
    "tests/test_casadi_api.py::test_the_readme_minimum_torque_example_solves",
)
"""Tests of several seconds each (``pytest --durations``), started first: pytest-xdist's workers then share out the
short tests at the end, rather than one worker running a long test alone while the other waits."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Move :data:`LONGEST_FIRST` to the front, in that order; the rest keep theirs."""
    rank = {nodeid: i for i, nodeid in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("[")[0], len(rank)))
