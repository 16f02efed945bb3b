"""Where the compiled kernels come from: the library ``pip install .`` builds into the package, and the cache folder."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from mmbc_casadi.arm.params import load_params
from mmbc_casadi.kernels.fingerprint import c_basename
from mmbc_casadi.runtime import compiler, loader


def test_cache_folder_honours_xdg(monkeypatch, tmp_path):
    monkeypatch.delenv("MMBC_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert compiler.cache_dir() == tmp_path / "mmbc_casadi"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")  # the XDG spec: ignore a relative one
    assert compiler.cache_dir() == Path.home() / ".cache" / "mmbc_casadi"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert compiler.cache_dir() == Path.home() / ".cache" / "mmbc_casadi"
    monkeypatch.setenv("MMBC_CACHE_DIR", str(tmp_path / "mine"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert compiler.cache_dir() == tmp_path / "mine"


def _installed_copy(kernel_library: Path, folder: Path, source: bytes) -> Path:
    """The session's library laid out as ``setup.py`` lays out the installed one."""
    folder.mkdir()
    stem = kernel_library.stem
    shutil.copy(kernel_library, folder / f"{stem}.so")
    shutil.copy(kernel_library.with_suffix(".sha256"), folder / f"{stem}.sha256")
    (folder / f"{stem}.json").write_text(json.dumps({"source_sha256": hashlib.sha256(source).hexdigest()}))
    return folder / f"{stem}.so"


def test_installed_library_is_used_only_for_its_own_source(kernel_library, tmp_path, monkeypatch):
    params = load_params("puma560")
    source, _ = loader._generated_files(params)
    stem = c_basename(params)
    lib = _installed_copy(kernel_library, tmp_path / "pre", source)
    monkeypatch.delenv("MMBC_PREBUILT", raising=False)
    monkeypatch.delenv("MMBC_CFLAGS", raising=False)
    assert compiler.installed_library(source, stem, lib.parent) == lib
    assert compiler.installed_library(source + b"\n", stem, lib.parent) is None  # a changed parameter file
    assert compiler.installed_library(source, "mmbc_other_arm", lib.parent) is None  # another arm
    monkeypatch.setenv("MMBC_CFLAGS", "-O0 -fPIC -shared")
    assert compiler.installed_library(source, stem, lib.parent) is None  # other flags asked for
    monkeypatch.delenv("MMBC_CFLAGS")
    monkeypatch.setenv("MMBC_PREBUILT", "0")
    assert compiler.installed_library(source, stem, lib.parent) is None
    monkeypatch.delenv("MMBC_PREBUILT")
    lib.write_bytes(lib.read_bytes()[:4096])
    assert compiler.installed_library(source, stem, lib.parent) is None  # fails its checksum


PROBE = ("import json, mmbc_casadi; m = mmbc_casadi.load_model('puma560', backend='compiled'); "
         "print(json.dumps(str(m.kernels.library)))")


def test_a_non_editable_install_needs_no_compile(tmp_path):
    """After ``pip install .`` (what .ci/run does), the first load uses the installed library: nothing is
    compiled into an empty cache.  Skipped in an editable install, which has no installed library."""
    import mmbc_casadi

    installed = Path(mmbc_casadi.__file__).parent / compiler.INSTALLED_FOLDER
    if not installed.is_dir():
        pytest.skip("an editable install (or one built without a compiler): no library built at install time")
    env = {k: v for k, v in os.environ.items() if k not in ("MMBC_PREBUILT", "MMBC_CFLAGS")}
    env["MMBC_CACHE_DIR"] = str(tmp_path / "cache")
    proc = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env,
                          cwd=tempfile.gettempdir(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert Path(json.loads(proc.stdout.strip().splitlines()[-1])).parent == installed
    assert "compiling kernels" not in proc.stderr
    assert not (tmp_path / "cache" / "lib").exists() or not any((tmp_path / "cache" / "lib").iterdir())
    stamp = json.loads((installed / f"{c_basename(load_params('puma560'))}.json").read_text())
    assert stamp["flags"][0] in ("-O2", "-O3")


LOAD = ("import json, sys, threading, mmbc_casadi; m = mmbc_casadi.load_model('puma560', backend='compiled'); "
        "print(json.dumps({'package': mmbc_casadi.__file__, 'library': str(m.kernels.library), "
        "'imported': sorted(n for n in ('casadi', 'mmbc_casadi.kernels.generate') if n in sys.modules), "
        "'threads': [t.name for t in threading.enumerate()]}))")


def _load_installed(site: Path, cache: Path) -> dict:
    """Load the model in a new process that imports the package from ``site``, with the empty cache ``cache``."""
    env = {k: v for k, v in os.environ.items() if k not in ("MMBC_PREBUILT", "MMBC_CFLAGS")}
    env.update(MMBC_CACHE_DIR=str(cache), PYTHONPATH=str(site))
    proc = subprocess.run([sys.executable, "-c", LOAD], capture_output=True, text=True, env=env,
                          cwd=tempfile.gettempdir(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "compiling kernels" not in proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _installed_package(kernel_library: Path, site: Path) -> Path:
    """A copy of the package laid out as ``pip install .`` lays it out in ``site``: its code, ``generated/`` as
    ``_generated``, and the session's library as the library built at install time (``_prebuilt``, with its
    checksum and stamp).  Returns the copy's ``_prebuilt``."""
    import mmbc_casadi

    package = site / "mmbc_casadi"
    shutil.copytree(Path(mmbc_casadi.__file__).parent, package,
                    ignore=shutil.ignore_patterns("__pycache__", compiler.INSTALLED_FOLDER))
    if not (package / "_generated").is_dir():  # an editable install reads the checkout's generated/
        shutil.copytree(loader.shipped("_generated", "generated"), package / "_generated",
                        ignore=shutil.ignore_patterns("__pycache__"))
    source, _ = loader._generated_files(load_params("puma560"))
    return _installed_copy(kernel_library, package / compiler.INSTALLED_FOLDER, source).parent


def test_the_installed_library_loads_without_casadi_or_a_source_check(kernel_library, tmp_path):
    """Issue 26: with the library built at install time and an empty cache, loading neither renders the model
    (in a thread) nor imports CasADi: the library was not compiled from the cache, so there is no C to check."""
    prebuilt = _installed_package(kernel_library, tmp_path / "site")
    res = _load_installed(tmp_path / "site", tmp_path / "cache")
    assert Path(res["package"]).parent == tmp_path / "site" / "mmbc_casadi"
    assert Path(res["library"]).parent == prebuilt
    assert res["imported"] == [] and res["threads"] == ["MainThread"]
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").rglob("*.so"))


def test_a_second_install_of_the_same_source_compiles_nothing(tmp_path, monkeypatch):
    """The install-time build goes through the kernel cache (keyed by the C, the compiler and the flags), so
    ``pip install ".[test]"`` after ``pip install .`` copies the first install's library instead of compiling."""
    if compiler.find_compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("MMBC_CACHE_DIR", str(tmp_path / "cache"))
    source = tmp_path / "mmbc_tiny.c"
    source.write_text("int mmbc_tiny_answer(void) { return 42; }\n")
    first = compiler.build_installed_library(source, tmp_path / "first")
    assert list((tmp_path / "cache" / "lib").glob("mmbc_tiny-*/mmbc_tiny.so"))

    def no_compile(*args, **kwargs):
        raise AssertionError("compiled again")

    monkeypatch.setattr(compiler, "build_library", no_compile)
    second = compiler.build_installed_library(source, tmp_path / "second")
    assert second.read_bytes() == first.read_bytes()
    assert compiler.is_intact(second)


def test_the_install_builds_only_the_default_arm():
    """``pip install .`` compiles the default arm's C alone (the other arms at first use): 168 s on 2 cores for
    all three at -O2 before, most of it the Panda's."""
    generated = Path(__file__).resolve().parents[2] / "generated"
    assert compiler.installed_sources(generated) == [generated / "mmbc_puma560.c"]
