"""Loading kernels: cache, VM fallback, broken environments, concurrent cold starts.

A probe process loads the model; its cache is a copy of the session's library unless a cold
compile is the point of the test.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest
from helpers.cold import FAST_CFLAGS

from mmbc_casadi.arm.params import load_params
from mmbc_casadi.errors import KernelError
from mmbc_casadi.runtime import compiler
from mmbc_casadi.runtime import loader as runtime

PROBE = textwrap.dedent("""
    import warnings, json, numpy as np
    warnings.simplefilter("always")
    with warnings.catch_warnings(record=True) as w:
        import mmbc_casadi
        m = mmbc_casadi.load_model("puma560")
        q = np.radians([0.0, -135.0, 135.0])
        out = m.inverse_dynamics(q, [0.1, 0.2, 0.3], [1.0, -1.0, 0.5], 2.3).tolist()
    print(json.dumps({"backend": m.backend, "tau": out, "library": str(m.kernels.library),
                      "warnings": [str(x.message) for x in w if issubclass(x.category, UserWarning)]}))
""")


def run_probe(env_extra: dict[str, str]) -> dict:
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


def test_no_compiler_falls_back_to_vm_with_one_warning(reference, tmp_path):
    tau, _ = reference
    res = run_probe({"MMBC_CC": "", "MMBC_CACHE_DIR": str(tmp_path)})
    assert res["backend"] == "vm"
    assert len(res["warnings"]) == 1 and "no C compiler found" in res["warnings"][0]
    np.testing.assert_allclose(res["tau"], tau, rtol=1e-12, atol=1e-12)


def test_failing_compiler_falls_back_to_vm(reference, tmp_path):
    tau, _ = reference
    res = run_probe({"MMBC_CC": "false", "MMBC_CACHE_DIR": str(tmp_path)})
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
def test_corrupt_cached_library_is_rebuilt(reference, tmp_path, seed_cache):
    """A truncated copy of the session's library, where the loader looks, is detected and compiled anew.

    The rebuild is a real compile; at FAST_CFLAGS, so the copy is seeded where that build goes.
    """
    tau, _ = reference
    cache = tmp_path / "cache"
    lib = seed_cache(cache, FAST_CFLAGS)
    lib.write_bytes(lib.read_bytes()[:4096])  # truncated
    res = run_probe({"MMBC_CACHE_DIR": str(cache), "MMBC_CFLAGS": FAST_CFLAGS})
    assert res["backend"] == "compiled"
    assert any("corrupt" in w for w in res["warnings"])
    np.testing.assert_allclose(res["tau"], tau, rtol=0, atol=0)
    assert res["library"] == str(lib) and compiler.is_intact(lib)  # rebuilt in place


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


@pytest.mark.cold
def test_two_cold_processes_share_one_library(reference, tmp_path):
    """Both compile into an empty cache at once (at FAST_CFLAGS); one library is renamed into place."""
    env = {**os.environ, "MMBC_CACHE_DIR": str(tmp_path), "MMBC_CFLAGS": FAST_CFLAGS}
    procs = [subprocess.Popen([sys.executable, "-c", PROBE], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env, cwd=tempfile.gettempdir()) for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    import json

    results = [json.loads(o[0].strip().splitlines()[-1]) for o in outs]
    assert all(p.returncode == 0 for p in procs), [o[1] for o in outs]
    assert results[0]["library"] == results[1]["library"]
    assert all(r["backend"] == "compiled" and r["warnings"] == [] for r in results)
    libs = list((tmp_path / "lib").glob("*/*.so"))
    assert len(libs) == 1 and not list((tmp_path / "lib").glob(".build-*"))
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
