"""Loading kernels: cache, VM fallback, broken environments, concurrent cold starts.

A probe process loads the model; its cache is a copy of the session's library unless a cold
build is the point of the test (then it builds with the cold tests' compiler, ``kernel_cc``).
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest
from helpers.cold import FAST_CFLAGS

from mmbc_casadi.arm.params import builtin_source_text, load_params
from mmbc_casadi.errors import KernelError
from mmbc_casadi.runtime import compiler
from mmbc_casadi.runtime import loader as runtime

PROBE = textwrap.dedent("""
    import os, warnings, json, numpy as np
    warnings.simplefilter("always")
    with warnings.catch_warnings(record=True) as w:
        import mmbc_casadi
        if os.environ.get("PROBE_RENDERED"):  # the run's rendering of the model: see run_probe
            import pickle
            from mmbc_casadi.kernels import generate
            with open(os.environ["PROBE_RENDERED"], "rb") as f:
                rendered = pickle.load(f)
            def render(params):
                assert params.name == "puma560", params.name
                return rendered
            generate.render = render
        m = mmbc_casadi.load_model("puma560")
        q = np.radians([0.0, -135.0, 135.0])
        out = m.inverse_dynamics(q, [0.1, 0.2, 0.3], [1.0, -1.0, 0.5], 2.3).tolist()
    print(json.dumps({"backend": m.backend, "tau": out, "library": str(m.kernels.library),
                      "warnings": [str(x.message) for x in w if issubclass(x.category, UserWarning)]}))
""")


def run_probe(env_extra: dict[str, str]) -> dict:
    """Load the model in a new process with ``env_extra``; its backend, torques, library and warnings.

    ``PROBE_RENDERED`` (``rendered_file``): the process's ``generate.render`` answers with the run's rendering,
    as ``render_once`` does in this one: a process that builds the library checks the C against the model's
    rendering (seconds for each new one) beside the build.
    """
    import json

    env = {**os.environ, **env_extra}
    proc = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=300,
                          cwd=tempfile.gettempdir())  # not the checkout: test the installed package
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def reference(model):
    q = np.radians([0.0, -135.0, 135.0])
    return model.inverse_dynamics(q, [0.1, 0.2, 0.3], [1.0, -1.0, 0.5], 2.3), model.kernels.library


def test_no_compiler_falls_back_to_vm_with_one_warning(reference, tmp_path, seed_vm):
    tau, _ = reference
    seed_vm(tmp_path)
    res = run_probe({"MMBC_CC": "", "MMBC_CACHE_DIR": str(tmp_path)})
    assert res["backend"] == "vm"
    assert len(res["warnings"]) == 1 and "no C compiler found" in res["warnings"][0]
    np.testing.assert_allclose(res["tau"], tau, rtol=1e-12, atol=1e-12)


def test_failing_compiler_falls_back_to_vm(reference, tmp_path, rendered_file, seed_vm):
    tau, _ = reference
    seed_vm(tmp_path)
    res = run_probe({"MMBC_CC": "false", "MMBC_CACHE_DIR": str(tmp_path), "PROBE_RENDERED": str(rendered_file)})
    assert res["backend"] == "vm" and len(res["warnings"]) == 1
    np.testing.assert_allclose(res["tau"], tau, rtol=1e-12, atol=1e-12)


def test_cached_library_is_reused(reference, tmp_path, seed_cache):
    tau, _ = reference
    cache = tmp_path / "cache"
    lib = seed_cache(cache)
    res = run_probe({"MMBC_CACHE_DIR": str(cache)})
    assert res["backend"] == "compiled" and res["library"] == str(lib) and res["warnings"] == []
    np.testing.assert_allclose(res["tau"], tau, rtol=0, atol=0)


@pytest.mark.cold
def test_corrupt_cached_library_is_rebuilt(reference, tmp_path, seed_cache, kernel_cc, rendered_file):
    """A truncated copy of the session's library, where the loader looks, is detected and built anew.

    The rebuild runs the loader's compile step at FAST_CFLAGS with the cold tests' compiler (``kernel_cc``: the
    session's library stands in for the compiled C); the copy is seeded where that build goes.
    """
    tau, _ = reference
    cache, builds = tmp_path / "cache", tmp_path / "builds"
    cc = kernel_cc.command(builds)
    lib = seed_cache(cache, FAST_CFLAGS, cc)
    lib.write_bytes(lib.read_bytes()[:4096])  # truncated
    res = run_probe({"MMBC_CACHE_DIR": str(cache), "MMBC_CFLAGS": FAST_CFLAGS, "MMBC_CC": cc,
                     "PROBE_RENDERED": str(rendered_file)})
    assert res["backend"] == "compiled"
    assert any("corrupt" in w for w in res["warnings"])
    np.testing.assert_allclose(res["tau"], tau, rtol=0, atol=0)
    assert res["library"] == str(lib) and compiler.is_intact(lib)  # rebuilt in place
    assert kernel_cc.builds(builds) == 1


def fallback_env(tmp_path, seed_cache) -> tuple[dict[str, str], Path]:
    """A private temporary folder for the loader's fallback (``$TMPDIR/mmbc_casadi-<uid>``), seeded with a copy
    of the session's library: the bypass is tested without a compile, and never touches the machine's /tmp."""
    tmpdir = tmp_path / "tmpdir"
    lib = seed_cache(tmpdir / f"mmbc_casadi-{os.getuid()}")
    return {"TMPDIR": str(tmpdir)}, lib


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file permissions")
def test_read_only_cache_is_bypassed(reference, tmp_path, seed_cache):
    cache = tmp_path / "ro"
    cache.mkdir()
    cache.chmod(0o500)
    env, lib = fallback_env(tmp_path, seed_cache)
    res = run_probe({**env, "MMBC_CACHE_DIR": str(cache)})
    assert res["backend"] == "compiled" and any("not writable" in w for w in res["warnings"])
    assert res["library"] == str(lib)


def test_cache_path_that_cannot_be_created_is_bypassed(reference, tmp_path, seed_cache):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    env, lib = fallback_env(tmp_path, seed_cache)
    res = run_probe({**env, "MMBC_CACHE_DIR": str(blocker / "cache")})
    assert res["backend"] == "compiled" and any("not writable" in w for w in res["warnings"])
    np.testing.assert_allclose(res["tau"], reference[0], rtol=0, atol=0)
    assert res["library"] == str(lib)


def _plant(folder: Path, how: str) -> None:
    """Make ``folder`` what another user on the machine could leave at the fallback's predictable name."""
    if how == "another user's":
        if os.geteuid() != 0:
            pytest.skip("giving a folder to another user needs root")
        os.chown(folder, 65534, 65534)
        folder.chmod(0o755)
    elif how == "writable by all":
        folder.chmod(0o777)
    else:  # a symlink to a folder of the user's own
        real = folder.with_name("elsewhere")
        folder.rename(real)
        folder.symlink_to(real)


PLANTED = {"another user's": "owned by uid 65534", "writable by all": "writable by others (mode 777)",
           "a symlink": "not a folder (a symlink)"}


@pytest.mark.parametrize("how", list(PLANTED))
def test_a_planted_fallback_folder_is_refused(tmp_path, monkeypatch, how):
    """Issue 32: ``$TMPDIR/mmbc_casadi-<uid>`` has a predictable name; one the user does not own alone is refused
    for a new private folder, and the warning says why."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    base = tmp_path / f"mmbc_casadi-{os.getuid()}"
    base.mkdir()
    _plant(base, how)
    alt, why = runtime._fallback_folder("lib")
    assert PLANTED[how] in why and str(base) in why
    assert alt.name == "lib" and alt.parent.parent == tmp_path and alt.parent.name.startswith(f"{base.name}-")
    assert stat.S_IMODE(alt.parent.stat().st_mode) == 0o700 and alt.parent.stat().st_uid == os.getuid()


def test_the_fallback_folder_is_created_private(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    old = os.umask(0)
    try:
        alt, why = runtime._fallback_folder("lib")
    finally:
        os.umask(old)
    assert alt == tmp_path / f"mmbc_casadi-{os.getuid()}" / "lib" and why == ""
    assert stat.S_IMODE(alt.parent.stat().st_mode) == 0o700
    assert runtime._fallback_folder("lib") == (alt, "")  # the user's own private folder: used again


@pytest.mark.cold
@pytest.mark.skipif(os.geteuid() != 0, reason="giving a folder to another user needs root")
def test_a_library_planted_in_the_fallback_folder_is_never_loaded(reference, tmp_path, seed_cache, kernel_cc,
                                                                   rendered_file):
    """Another user's fallback folder, writable by all, with an intact library where this user's build would
    be: the loader builds its own in a new private folder (with the cold tests' compiler) and never loads it."""
    builds = tmp_path / "builds"
    cc = kernel_cc.command(builds)
    env, _ = fallback_env(tmp_path, seed_cache)
    base = tmp_path / "tmpdir" / f"mmbc_casadi-{os.getuid()}"
    planted = seed_cache(base, FAST_CFLAGS, cc)
    os.chown(base, 65534, 65534)
    base.chmod(0o777)
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    res = run_probe({**env, "MMBC_CACHE_DIR": str(blocker / "cache"), "MMBC_CFLAGS": FAST_CFLAGS, "MMBC_CC": cc,
                     "PROBE_RENDERED": str(rendered_file)})
    assert res["backend"] == "compiled" and kernel_cc.builds(builds) == 1
    assert not res["library"].startswith(f"{base}/") and res["library"] != str(planted)
    assert Path(res["library"]).parent.parent.parent.name.startswith(f"{base.name}-")
    assert [w for w in res["warnings"] if "not writable" in w and "owned by uid 65534" in w]
    np.testing.assert_allclose(res["tau"], reference[0], rtol=0, atol=0)


@pytest.fixture
def full_disk(tmp_path) -> Path:
    """A folder on a 256 KiB tmpfs of its own: too small for the kernels' C (root only: it is mounted)."""
    folder = tmp_path / "small"
    folder.mkdir()
    mount = ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(folder)]
    if os.geteuid() != 0 or not shutil.which("mount") or subprocess.run(mount, capture_output=True).returncode:
        pytest.skip("mounting a small tmpfs needs root")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


def test_a_full_cache_disk_falls_back_with_one_warning(reference, tmp_path, seed_cache, full_disk):
    """Issue 32 item 11: a cache whose disk is full (the C does not fit) is given up for the fallback folder, as
    an unwritable one is, with one warning; not a bare ``OSError: No space left on device``."""
    env, lib = fallback_env(tmp_path, seed_cache)
    res = run_probe({**env, "MMBC_CACHE_DIR": str(full_disk / "cache")})
    assert res["backend"] == "compiled" and res["library"] == str(lib)
    assert len(res["warnings"]) == 1 and "No space left on device" in res["warnings"][0], res["warnings"]
    assert f"using {lib.parent.parent}" in res["warnings"][0]
    assert not [p for p in (full_disk / "cache" / "lib").iterdir()]  # no build folder left on the full disk


def test_a_killed_builds_folder_is_removed_by_the_next_build(tmp_path):
    """A build killed by SIGKILL leaves its ``.build-<pid>-...`` folder: the next build in that cache removes
    it (its process is gone), and keeps a live build's."""
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f"{compiler.BUILD_PREFIX}{dead.stdout.strip()}-abc"
    live = tmp_path / f"{compiler.BUILD_PREFIX}{os.getpid()}-def"
    for folder in (stale, live):
        folder.mkdir()
        (folder / "mmbc_puma560.part1.o").write_bytes(b"x" * 1000)
    with pytest.raises(compiler.CompileError, match="failed"):  # a compiler that fails at once: the build's start
        compiler.compile_library(b"int x;\n", "mmbc_x", shutil.which("false"), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [live.name]


@pytest.mark.cold
def test_two_cold_processes_share_one_library(reference, tmp_path, kernel_cc, rendered_file):
    """Both build into an empty cache at once; one library is renamed into place.

    Each builds at FAST_CFLAGS with the cold tests' compiler (``kernel_cc``), which holds each build until both
    are building: the two renames certainly race.
    """
    builds = tmp_path / "builds"
    env = {**os.environ, "MMBC_CACHE_DIR": str(tmp_path / "cache"), "MMBC_CFLAGS": FAST_CFLAGS,
           "MMBC_CC": kernel_cc.command(builds, barrier=2), "PROBE_RENDERED": str(rendered_file)}
    procs = [subprocess.Popen([sys.executable, "-c", PROBE], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env, cwd=tempfile.gettempdir()) for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    import json

    assert all(p.returncode == 0 for p in procs), [o[1] for o in outs]
    results = [json.loads(o[0].strip().splitlines()[-1]) for o in outs]
    assert results[0]["library"] == results[1]["library"]
    assert all(r["backend"] == "compiled" and r["warnings"] == [] for r in results), results
    assert kernel_cc.builds(builds) == 2  # both built
    lib = tmp_path / "cache" / "lib"
    libs = list(lib.glob("*/*.so"))
    assert len(libs) == 1 and not list(lib.glob(".build-*"))
    for r in results:
        np.testing.assert_allclose(r["tau"], reference[0], rtol=0, atol=0)


def test_stale_generated_folder_is_detected(monkeypatch):
    monkeypatch.setattr(runtime, "inputs_hash", lambda params: "0" * 64)
    monkeypatch.setattr(runtime, "_CACHE", {})
    with pytest.raises(KernelError, match=r"generated/ is stale.*python -m mmbc_casadi.codegen"):
        runtime.load_kernels(load_params("puma560"), "compiled")


def test_custom_parameter_file_generates_its_own_kernels(tmp_path, monkeypatch, model):
    """Another arm is a new file, not new code: a lighter link 3, generated into the cache."""
    text = load_params("puma560").source_text.replace("mass_kg = 4.8", "mass_kg = 3.0").replace(
        'name = "puma560"', 'name = "puma560_light"')
    path = tmp_path / "light.toml"
    path.write_text(text)
    monkeypatch.setenv("MMBC_CACHE_DIR", str(tmp_path / "cache"))
    import mmbc_casadi

    light = mmbc_casadi.load_model(path, backend="vm")
    q = np.radians([0.0, -135.0, 135.0])
    assert light.params.joints[2].mass_kg == 3.0
    assert abs(light.gravity(q)[1]) < abs(model.gravity(q)[1])
    # the VM builds the kernels a model runs, when it first runs them: here gravity alone
    folder = runtime.vm_functions_path(light.params)
    assert folder.is_relative_to(tmp_path / "cache")
    assert sorted(p.name for p in folder.glob("*.casadi")) == ["gravity.casadi"]


# --- the cache's and the generated files' guards (issue 13) --------------------------------------------


def test_a_malformed_mmbc_cc_is_one_line(monkeypatch, tmp_path):
    from mmbc_casadi.errors import ValidationError

    monkeypatch.setenv("MMBC_CC", '"x')
    with pytest.raises(ValidationError, match=r"^MMBC_CC: cannot split '\"x' into words"):
        compiler.find_compiler()
    monkeypatch.setenv("MMBC_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(runtime, "_CACHE", {})
    res = subprocess.run([sys.executable, "-m", "mmbc_casadi", "simulate", "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120, cwd=tempfile.gettempdir())
    assert res.returncode == 2 and res.stderr.startswith("mmbc: error: MMBC_CC: ") and res.stderr.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_a_compiler_that_writes_garbage_never_poisons_the_cache(tmp_path, monkeypatch, render_once):
    """It exits 0, but its library neither loads nor answers: refused before the checksum is written.

    (``render_once``: the loader's check of the source, beside the build, compares with the run's rendering.)"""
    fake = tmp_path / "fakecc"
    fake.write_text('#!/bin/sh\nwhile [ "$1" != "-o" ]; do shift; done\necho garbage > "$2"\n')
    fake.chmod(0o755)
    monkeypatch.setenv("MMBC_CC", str(fake))
    monkeypatch.setenv("MMBC_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(runtime, "_CACHE", {})
    with pytest.raises(KernelError, match=r"wrote a library that does not work \(\d+ kernel symbols missing"):
        runtime.load_kernels(load_params("puma560"), "compiled")
    assert not list((tmp_path / "cache").rglob("*.sha256")) and not list((tmp_path / "cache").rglob("*.so"))


def test_a_library_that_does_not_answer_is_found_by_the_probe(kernel_library, tmp_path):
    assert runtime.verify_library(kernel_library, 3, "mmbc_puma560_") is None
    assert "kernel symbols missing" in runtime.verify_library(kernel_library, 3)  # the unprefixed names are not there
    assert "kernel symbols missing" in runtime.verify_library(tmp_path / "missing.so", 3)


def _libm() -> Path:
    import ctypes.util

    name = ctypes.util.find_library("m")
    for folder in ("/lib/x86_64-linux-gnu", "/usr/lib/x86_64-linux-gnu", "/lib64", "/usr/lib64", "/lib", "/usr/lib"):
        if name and (Path(folder) / name).is_file():
            return Path(folder) / name
    pytest.skip("no libm found")


def test_a_foreign_library_with_a_matching_checksum_is_discarded_and_rebuilt(seed_cache, tmp_path, monkeypatch,
                                                                              kernel_library):
    """libm under the kernels' name, with its own correct .sha256: its symbols give it away (read without loading
    it), and it is rebuilt (here the rebuild is the session's library; test_corrupt_... compiles for real)."""
    lib = seed_cache(tmp_path)
    lib.write_bytes(_libm().read_bytes())
    lib.with_suffix(".sha256").write_text(compiler._digest(lib) + "\n")
    assert compiler.is_intact(lib) and "cos" in compiler.elf_symbols(lib)
    monkeypatch.setenv("MMBC_CACHE_DIR", str(tmp_path))
    built = []
    monkeypatch.setattr(compiler, "compile_library",
                        lambda *a, **k: built.append(lib.parent.exists()) or kernel_library)
    params = load_params("puma560")
    source, manifest = runtime._generated_files(params)
    with pytest.warns(runtime.KernelBackendWarning, match="does not define the kernels .*; rebuilding"):
        ks = runtime._load_compiled(params, source, manifest, compiler.find_compiler())
    assert built == [False] and ks.library == kernel_library  # discarded before the rebuild


@pytest.fixture
def generated_copy(tmp_path):
    """A copy of generated/ (C, header, manifest) to break."""
    folder = tmp_path / "gen"
    src = runtime.shipped("_generated", "generated")
    folder.mkdir()
    for name in ("mmbc_puma560.json", "mmbc_puma560.c", "mmbc_puma560.h"):
        (folder / name).write_bytes(src.joinpath(name).read_bytes())
    return folder


def _manifest(folder, value):
    import json

    (folder / "mmbc_puma560.json").write_text(json.dumps(value))


@pytest.mark.parametrize(("breakage", "message"), [
    (lambda f: _manifest(f, []), "mmbc_puma560.json: expected a JSON object, got list"),
    (lambda f: _manifest(f, {"inputs_hash": "x"}), "no 'files' table with the hash of mmbc_puma560.c"),
    (lambda f: _manifest(f, {"files": {"mmbc_puma560.c": 3}}), "no 'files' table"),
    (lambda f: (f / "mmbc_puma560.json").write_text("{"), "missing or unreadable (JSONDecodeError"),
    (lambda f: ((f / "mmbc_puma560.c").unlink(), (f / "mmbc_puma560.c").mkdir()), "missing or unreadable"),
    (lambda f: (f / "mmbc_puma560.c").write_bytes(b"int x;\n"), "does not match its manifest (edited by hand?)"),
])
def test_malformed_generated_files_are_refused_with_a_message(generated_copy, breakage, message):
    breakage(generated_copy)
    with pytest.raises(KernelError) as err:
        runtime._read_generated(generated_copy, "mmbc_puma560", "generated")
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_malformed_shipped_manifest_names_the_command(generated_copy, monkeypatch):
    _manifest(generated_copy, [])
    monkeypatch.setattr(runtime, "shipped", lambda *a: generated_copy)
    with pytest.raises(KernelError, match=r"expected a JSON object, got list; run 'python -m mmbc_casadi.codegen'"):
        runtime._generated_files(load_params("puma560"))


def test_an_edited_c_file_with_a_matching_manifest_is_refused(generated_copy, monkeypatch, render_once):
    """The manifest's hash of the .c is updated to match the edit: the C is compared with what the model generates
    (``render_once``: the run's rendering of the model)."""
    import hashlib
    import json

    c = generated_copy / "mmbc_puma560.c"
    c.write_bytes(c.read_bytes().replace(b"9.81", b"9.91", 1) + b"/* edited */\n")
    manifest = json.loads((generated_copy / "mmbc_puma560.json").read_text())
    manifest["files"]["mmbc_puma560.c"] = hashlib.sha256(c.read_bytes()).hexdigest()
    _manifest(generated_copy, manifest)
    monkeypatch.setattr(runtime, "shipped", lambda *a: generated_copy)
    params = load_params("puma560")
    source, _ = runtime._generated_files(params)  # the manifest matches the file
    with pytest.raises(KernelError, match=r"mmbc_puma560\.c differs from what the model 'puma560' generates, though "
                       r"its manifest matches it"):
        runtime.check_source(params, source)


def test_a_broken_model_folder_in_the_cache_is_generated_again(tmp_path, monkeypatch, generated_copy):
    import json

    from mmbc_casadi.kernels import generate

    monkeypatch.setenv("MMBC_CACHE_DIR", str(tmp_path))
    text = builtin_source_text("puma560") + "\n# my copy\n"
    (tmp_path / "mine.toml").write_text(text)
    params = load_params(tmp_path / "mine.toml")
    manifest = json.loads((generated_copy / "mmbc_puma560.json").read_text())
    manifest["inputs_hash"] = runtime.inputs_hash(params)
    files = {n: (generated_copy / n).read_bytes() for n in ("mmbc_puma560.c", "mmbc_puma560.h")}
    files["mmbc_puma560.json"] = json.dumps(manifest).encode()
    renders = []
    monkeypatch.setattr(generate, "render", lambda p: renders.append(p) or dict(files))  # no CasADi needed
    source, _ = runtime._generated_files(params)
    folder = next((tmp_path / "models").iterdir())
    _manifest(folder, [])
    with pytest.warns(runtime.KernelBackendWarning, match="expected a JSON object, got list; generating it again"):
        again, manifest = runtime._generated_files(params)
    assert again == source and isinstance(manifest["files"], dict) and len(renders) == 2


def test_the_vm_reads_its_functions_from_the_cache_and_builds_a_broken_copy_anew(tmp_path, monkeypatch, seed_vm,
                                                                                vm_model):
    """A cached kernel is read without a symbolic build and gives the session's VM numbers to the last bit; a
    truncated copy (checksum) or one that holds another Function is built anew, alone, and replaced; a cache that
    cannot be written still gives the functions."""
    from mmbc_casadi.kernels import expressions
    from mmbc_casadi.kernels.declaration import KERNELS

    params = load_params("puma560")
    monkeypatch.setenv("MMBC_CACHE_DIR", str(tmp_path / "cache"))
    folder = seed_vm(tmp_path / "cache")
    assert folder == runtime.vm_functions_path(params)
    builds = []

    class Counting(expressions.KernelBuilder):
        def function(self, name):
            builds.append(name)
            return super().function(name)

    monkeypatch.setattr(expressions, "KernelBuilder", Counting)
    read = runtime.vm_functions(params)
    assert list(read) == [k.name for k in KERNELS]
    rng = np.random.default_rng(4)
    for name in ("mass_matrix", "transition", "mmbc_step_k3"):
        f, g = read[name], vm_model.kernels[name]._f
        args = [rng.uniform(0.1, 1.0, f.size_in(i)) for i in range(f.n_in())]
        for a, b in zip(f.call(args), g.call(args)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert builds == []

    mass = folder / "mass_matrix.casadi"
    mass.write_bytes(mass.read_bytes()[:1000])  # truncated
    again = runtime.vm_functions(params)
    assert again["mass_matrix"].name() == "mass_matrix" and again["gravity"].name() == "gravity"
    assert builds == ["mass_matrix"] and compiler.is_intact(mass)  # built alone, written anew
    shutil.copy(mass, folder / "gravity.casadi")
    compiler.write_checksum(folder / "gravity.casadi", folder / "gravity.sha256")  # intact, another Function
    assert runtime.vm_functions(params)["gravity"].name() == "gravity" and builds == ["mass_matrix", "gravity"]

    monkeypatch.setenv("MMBC_CACHE_DIR", "/dev/null/cache")  # cannot be created
    assert runtime.vm_functions(params)["gravity"].name() == "gravity"
    assert builds == ["mass_matrix", "gravity", "gravity"]


def test_an_on_demand_bank_update_is_compiled_into_the_cache_and_matches_the_vm(tmp_path, monkeypatch):
    """A bank size outside the shipped ones: its C generated in the process, compiled once into the cache's lib/
    (one library for every arm), found there by the next process; it computes what CasADi's VM computes."""
    from mmbc_casadi.arm.params import load_params
    from mmbc_casadi.kernels.declaration import KERNELS_BY_NAME, ON_DEMAND_PREFIX
    from mmbc_casadi.runtime import loader

    monkeypatch.setenv("MMBC_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(loader, "_ON_DEMAND_LIBS", {})
    name = "bank_update_k4"
    k = loader.CompiledKernel(loader.on_demand_library(name), KERNELS_BY_NAME[name], 6, prefix=ON_DEMAND_PREFIX)
    built = sorted(p.relative_to(tmp_path) for p in tmp_path.glob("lib/*/*.so"))
    assert [p.name for p in built] == [f"{ON_DEMAND_PREFIX}{name}.so"]
    vm = loader.load_vm(load_params("ur5"))[name]
    for kernel in (k, vm):
        for i, a in enumerate(kernel.inp.values()):
            a[...] = np.random.default_rng(i).normal(size=a.shape)
        kernel.inp["interpolate"][:] = 2.0
        kernel.inp["bank_kg"][:] = [0.0, 1.0, 2.5, 4.0]
        kernel()
    for port in k.out:
        np.testing.assert_allclose(k.out[port], vm.out[port], rtol=1e-12, atol=1e-12, err_msg=port)
    monkeypatch.setattr(loader, "_ON_DEMAND_LIBS", {})
    loader.on_demand_library(name)
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.glob("lib/*/*.so")) == built


def test_the_analysis_kernels_are_built_on_first_use_checked_and_found_again(tmp_path, monkeypatch, model):
    """The kernels no closed loop calls (declaration.ANALYSIS_KERNELS) are not in the arm's library: the first use
    generates their C into the cache's models/ and compiles it into lib/, the next use finds it there, it computes
    what CasADi's VM computes, and a hand-edited C with a matching manifest is refused before it is compiled."""
    import hashlib
    import json

    from mmbc_casadi.kernels.declaration import ANALYSIS_KERNELS

    monkeypatch.setenv("MMBC_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(runtime, "_ANALYSIS_LIBS", {})
    params = load_params("puma560")
    arm_symbols = compiler.elf_symbols(model.kernels.library)
    assert not runtime.expected_symbols("mmbc_puma560_", ANALYSIS_KERNELS) & arm_symbols
    k, vm = model.kernels.fresh("energy"), runtime.load_vm(params)["energy"]
    built = sorted(p.relative_to(tmp_path) for p in tmp_path.glob("lib/*/*.so"))
    assert [p.name for p in built] == ["mmbc_puma560_analysis.so"]
    assert model.kernels.symbol("energy") == (tmp_path / built[0], "mmbc_puma560_analysis_energy")
    for kernel in (k, vm):
        kernel.inp["q"][:], kernel.inp["qd"][:], kernel.inp["payload"][:] = [0.1, -0.4, 0.7], [0.5, 1.0, -2.0], 2.3
        kernel()
    for port in k.out:
        np.testing.assert_allclose(k.out[port], vm.out[port], rtol=1e-12, err_msg=port)
    monkeypatch.setattr(runtime, "_ANALYSIS_LIBS", {})
    model.kernels.fresh("perturbation_jacobian")
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.glob("lib/*/*.so")) == built  # found, not rebuilt

    (c_file,) = tmp_path.glob("models/*/mmbc_puma560_analysis.c")
    c_file.write_bytes(c_file.read_bytes() + b"/* edited */\n")
    manifest_file = c_file.with_suffix(".json")
    manifest = json.loads(manifest_file.read_text())
    manifest["files"][c_file.name] = hashlib.sha256(c_file.read_bytes()).hexdigest()
    manifest_file.write_text(json.dumps(manifest))
    monkeypatch.setattr(runtime, "_ANALYSIS_LIBS", {})
    with pytest.raises(KernelError, match=r"mmbc_puma560_analysis\.c differs from what the model 'puma560' generates"):
        model.kernels.fresh("energy")


def test_a_bad_backend_is_one_validation_error_through_either_door():
    """load_kernels and load_model refuse an unknown backend with the same error type and message."""
    from mmbc_casadi.arm.params import load_params
    from mmbc_casadi.errors import ValidationError
    from mmbc_casadi.model import load_model
    from mmbc_casadi.runtime.loader import load_kernels

    messages = []
    for door in (lambda: load_kernels(load_params("puma560"), "gpu"), lambda: load_model("puma560", "gpu")):
        with pytest.raises(ValidationError, match=r"^backend: got 'gpu'") as info:
            door()
        messages.append(str(info.value))
    assert messages[0] == messages[1]


def test_a_compile_error_is_a_kernel_error():
    """Under MMBCError like every error of the package, and still a RuntimeError for old callers."""
    from mmbc_casadi.errors import KernelError, MMBCError
    from mmbc_casadi.runtime.compiler import CacheWriteError, CompileError

    assert issubclass(CacheWriteError, CompileError) and issubclass(CompileError, KernelError)
    assert issubclass(CompileError, MMBCError) and issubclass(CompileError, RuntimeError)
