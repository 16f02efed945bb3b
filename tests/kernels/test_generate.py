"""Code generation: deterministic output, and --check catching a stale or edited folder."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from mmbc_casadi.arm.params import load_params
from mmbc_casadi.kernels import generate as codegen
from mmbc_casadi.kernels.declaration import KERNELS

REPO_GENERATED = Path(__file__).resolve().parents[2] / "generated"


@pytest.fixture(scope="module")
def rendered():
    return codegen.render(load_params("puma560"))


@pytest.fixture
def render_once(monkeypatch, rendered):
    """``codegen.main`` given the module's rendering instead of a new one per call (0.7 s each).

    Rendering is deterministic (tested below), so main's checking and writing see the same files.
    """
    def render(params):
        assert params.name == "puma560" and params.source_text == load_params("puma560").source_text
        return rendered

    monkeypatch.setattr(codegen, "render", render)


def test_render_is_deterministic(rendered):
    again = codegen.render(load_params("puma560"))
    assert again.keys() == rendered.keys()
    for name in rendered:
        assert again[name] == rendered[name], name


def test_committed_generated_folder_is_current(rendered):
    assert codegen.differences(rendered, REPO_GENERATED) == []


def test_manifest_lists_every_declared_kernel(rendered):
    manifest = json.loads(rendered["manifest.json"])
    assert [k["name"] for k in manifest["kernels"]] == [k.name for k in KERNELS]
    assert manifest["casadi_version"]
    assert len(manifest["model_hash"]) == 64
    for k, spec in zip(manifest["kernels"], KERNELS):
        assert [p[0] for p in k["inputs"]] == list(spec.inputs)


def test_check_catches_a_hand_edit(tmp_path, capsys, render_once):
    out = tmp_path / "generated"
    shutil.copytree(REPO_GENERATED, out)
    assert codegen.main(["--check", "--out", str(out)]) == 0
    c_file = out / "mmbc_puma560.c"
    c_file.write_text(c_file.read_text().replace("casadi_real", "double", 1))
    assert codegen.main(["--check", "--out", str(out)]) == 1
    assert "mmbc_puma560.c: differs" in capsys.readouterr().err
    assert codegen.main(["--out", str(out)]) == 0  # regenerate repairs it
    assert codegen.main(["--check", "--out", str(out)]) == 0


def test_check_catches_a_missing_file(tmp_path, capsys, render_once):
    out = tmp_path / "generated"
    shutil.copytree(REPO_GENERATED, out)
    (out / "manifest.json").unlink()
    assert codegen.main(["--check", "--out", str(out)]) == 1
    assert "manifest.json: missing" in capsys.readouterr().err


def test_inputs_hash_changes_with_the_parameter_file():
    p = load_params("puma560")
    edited = codegen.inputs_hash(type(p)(**{**p.__dict__, "source_text": p.source_text + "\n# edit\n"}))
    assert edited != codegen.inputs_hash(p)
