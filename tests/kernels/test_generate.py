"""Code generation: deterministic output, and --check catching a stale or edited folder."""

from __future__ import annotations

import dataclasses
import json
import shutil
import warnings
from importlib import resources
from pathlib import Path

from mmbc_casadi.arm.params import load_params
from mmbc_casadi.kernels import generate as codegen
from mmbc_casadi.kernels.declaration import KERNELS

REPO_GENERATED = Path(__file__).resolve().parents[2] / "generated"


def test_committed_generated_folder_is_current_and_rendering_is_deterministic(rendered):
    """The run's rendering (``rendered``: in a subprocess, in another folder, with its own hash seed) equals the
    committed files, which ``python -m mmbc_casadi.codegen`` rendered in another process at another time: a
    rendering that depended on the process, the folder, the hash seed or the clock would differ here (and in CI's
    ``codegen --check``, a third rendering)."""
    assert codegen.differences(rendered, REPO_GENERATED) == []


def test_manifest_lists_every_declared_kernel(rendered):
    manifest = json.loads(rendered["mmbc_puma560.json"])
    assert [k["name"] for k in manifest["kernels"]] == [k.name for k in KERNELS]
    assert manifest["casadi_version"]
    assert len(manifest["model_hash"]) == 64
    for k, spec in zip(manifest["kernels"], KERNELS):
        assert [p[0] for p in k["inputs"]] == list(spec.inputs)


def test_check_catches_a_hand_edit(tmp_path, capsys, render_once):
    out = tmp_path / "generated"
    shutil.copytree(REPO_GENERATED, out)
    assert codegen.main(["--arm", "puma560", "--check", "--out", str(out)]) == 0
    c_file = out / "mmbc_puma560.c"
    c_file.write_text(c_file.read_text().replace("casadi_real", "double", 1))
    assert codegen.main(["--arm", "puma560", "--check", "--out", str(out)]) == 1
    assert "mmbc_puma560.c: differs" in capsys.readouterr().err
    assert codegen.main(["--arm", "puma560", "--out", str(out)]) == 0  # regenerate repairs it
    assert codegen.main(["--arm", "puma560", "--check", "--out", str(out)]) == 0


def test_check_catches_a_missing_file(tmp_path, capsys, render_once):
    out = tmp_path / "generated"
    shutil.copytree(REPO_GENERATED, out)
    (out / "mmbc_puma560.json").unlink()
    assert codegen.main(["--arm", "puma560", "--check", "--out", str(out)]) == 1
    assert "mmbc_puma560.json: missing" in capsys.readouterr().err


def test_inputs_hash_changes_with_the_parameter_file():
    p = load_params("puma560")
    edited = codegen.inputs_hash(type(p)(**{**p.__dict__, "source_text": p.source_text + "\n# edit\n"}))
    assert edited != codegen.inputs_hash(p)


def test_inputs_hash_changes_with_the_tip_and_the_resolved_parameters(tmp_path):
    """One URDF (same source text) at three tips: three hashes; an edit of a resolved value alone changes it too."""
    urdf = tmp_path / "panda.urdf"
    shutil.copy(resources.files("mmbc_casadi.arm.data").joinpath("panda.urdf"), urdf)  # no sidecar beside it
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the encoder default, what is below the tip
        arms = [load_params(urdf, tip=tip) for tip in ("panda_link6", "panda_link8", "panda_hand")]
    assert len({p.source_text for p in arms}) == 1
    assert len({codegen.inputs_hash(p) for p in arms}) == 3
    p = arms[1]
    assert codegen.inputs_hash(dataclasses.replace(p, gravity_m_s2=9.80665)) != codegen.inputs_hash(p)


def test_the_model_sources_are_hashed_again_when_a_file_changes(tmp_path, monkeypatch):
    """The digest of the model's source is kept per process against each file's size and time: it is read again
    after an edit, an added file or a removed one, and not otherwise."""
    import os

    from mmbc_casadi.kernels import fingerprint

    package = tmp_path / "mmbc_casadi"
    for folder in fingerprint.MODEL_FOLDERS:
        shutil.copytree(fingerprint._PACKAGE / folder, package / folder, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(fingerprint, "_PACKAGE", package)
    reads = []
    read_bytes = Path.read_bytes
    monkeypatch.setattr(Path, "read_bytes", lambda self: reads.append(self) or read_bytes(self))
    first = fingerprint.sources_digest()
    assert len(reads) == len(fingerprint.model_sources()) > 10
    reads.clear()
    assert fingerprint.sources_digest() == first and reads == []
    edited = package / "kernels" / "expressions.py"
    stat = edited.stat()
    edited.write_bytes(edited.read_bytes().replace(b"Equation numbers", b"Equation NUMBERS"))  # the same size
    os.utime(edited, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1))
    after_edit = fingerprint.sources_digest()
    (package / "arm" / "extra.py").write_text("x = 1\n")
    added = fingerprint.sources_digest()
    (package / "arm" / "extra.py").unlink()
    assert len({first, after_edit, added}) == 3 and fingerprint.sources_digest() == after_edit


def test_every_exported_symbol_is_prefixed(rendered):
    """The C exports ``mmbc_puma560_<kernel>`` and its companions, never a bare ``mass_matrix``; the header too."""
    import re

    prefix = codegen.symbol_prefix(load_params("puma560"))
    c_text, h_text = rendered["mmbc_puma560.c"].decode(), rendered["mmbc_puma560.h"].decode()
    exported = re.findall(r"^CASADI_SYMBOL_EXPORT [^(]*?\b(\w+)\(", c_text, flags=re.M)
    assert len(exported) >= 14 * len(KERNELS)  # each kernel and its _work, _n_in, _sparsity_in, ...
    assert [s for s in exported if not s.startswith(prefix)] == []
    for k in KERNELS:
        assert f"int {prefix}{k.name}(const casadi_real** arg" in h_text
    bare = "|".join(sorted((k.name for k in KERNELS), key=len, reverse=True))
    assert re.search(rf"(?<![\w\"])(?:{bare})\(", c_text + h_text) is None
    assert json.loads(rendered["mmbc_puma560.json"])["symbol_prefix"] == prefix
    assert codegen.prefix_symbols('f(x); "f"; f_work(); ff();', ["f"], "p_") == 'p_f(x); "f"; p_f_work(); ff();'


def test_unused_parameters_are_silenced_by_a_documented_pragma(rendered):
    c_text = rendered["mmbc_puma560.c"].decode()
    assert c_text.count('#pragma GCC diagnostic ignored "-Wunused-parameter"') == 1
    assert c_text.index("#pragma GCC diagnostic") < c_text.index("#include <math.h>")


def test_check_outside_a_checkout_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert codegen.main(["--check"]) == 2
    err = capsys.readouterr().err
    assert "no generated/ folder here" in err and "source checkout" in err and "stale" not in err


def test_the_c_example_constants_are_current():
    """generated/example_params.h and mmbc_config.h are what ``python -m mmbc_casadi.codegen`` writes now."""
    from mmbc_casadi.studies.bench import example_files

    assert example_files(load_params("puma560")) == {
        name: (REPO_GENERATED / name).read_bytes() for name in ("example_params.h", "mmbc_config.h")}


def test_the_bank_update_does_not_depend_on_the_arm():
    """bank_update_k<K> has no port of the arm's size, so the Function built without an arm (the on-demand
    kernels' C) is the one each arm's builder gives (the shipped sizes' C in generated/), for a 6- and a
    7-joint arm alike."""
    from mmbc_casadi.arm.symbolic import build
    from mmbc_casadi.kernels.declaration import SHIPPED_BANK_SIZES
    from mmbc_casadi.kernels.expressions import KernelBuilder, arm_free_function

    name = f"bank_update_k{SHIPPED_BANK_SIZES[1]}"
    for arm in ("puma560", "panda"):
        builder = KernelBuilder(build(load_params(arm)))
        assert builder.function(name).serialize() == arm_free_function(name).serialize()


def test_only_the_shipped_bank_sizes_are_in_the_generated_c():
    """The other bank sizes are generated on first use (declaration.ON_DEMAND), once for all arms."""
    from mmbc_casadi.kernels.declaration import BANK_SIZES, ON_DEMAND, SHIPPED_BANK_SIZES

    shipped = {k.name for k in KERNELS if k.name.startswith("bank_update_k")}
    assert shipped == {f"bank_update_k{k}" for k in SHIPPED_BANK_SIZES}
    assert {k.name for k in ON_DEMAND} == {f"bank_update_k{k}" for k in BANK_SIZES} - shipped
    c_text = codegen.render_on_demand("bank_update_k4").decode()
    assert "mmbc_common_bank_update_k4(" in c_text and "mmbc_puma560" not in c_text


def test_an_expression_of_the_wrong_shape_is_a_kernel_error():
    """The check of each output against the declaration is a real check (a KernelError), not an assert."""
    import casadi as ca
    import pytest

    from mmbc_casadi.errors import KernelError
    from mmbc_casadi.kernels.expressions import _function

    with pytest.raises(KernelError, match=r"^kernel measure: output \w+ is \(99, 1\), declared \(3, 1\)"):
        _function("measure", [], [ca.SX.sym("x", 99)] * 2, 3)
