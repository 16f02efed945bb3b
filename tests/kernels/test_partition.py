"""The generated C's parts (``kernels/partition.py``): each compiles alone, and together they are the whole file."""

from __future__ import annotations

import re
import shlex
import subprocess
from pathlib import Path

import pytest

from mmbc_casadi.kernels import partition
from mmbc_casadi.kernels.declaration import KERNELS
from mmbc_casadi.runtime import compiler

GENERATED = Path(__file__).resolve().parents[2] / "generated"
FUNCTION = re.compile(r"^static int (mmbc_\w+?_f\d+)\([^;]*\)\s*\{", re.M)
"""A definition of one of CasADi's functions (``casadi_f<N>``, prefixed by the preprocessor), in preprocessed C."""
EXPORTED = re.compile(r"^\s*(?:const )?\w+\*? (mmbc_\w+)\([^;]*\)\s*\{", re.M)
"""A definition of an exported function (the prefixed names), in preprocessed C."""


def preprocessed(source: Path, part: int | None) -> str:
    """``cc -E`` of ``source``, with ``-DMMBC_PART=part`` unless None."""
    cc = compiler.find_compiler()
    if cc is None:
        pytest.skip("no C compiler")
    defines = [] if part is None else [f"-DMMBC_PART={part}"]
    return subprocess.run([*shlex.split(cc), "-E", "-P", *defines, str(source)], capture_output=True, text=True,
                          check=True).stdout


def test_the_parts_define_what_they_call_and_together_export_the_whole(arm="puma560"):
    """Every arm's C is partitioned by the same code; the PUMA's is the quickest to preprocess."""
    source = GENERATED / f"mmbc_{arm}.c"
    assert compiler.parts_of(source.read_bytes()) == partition.PARTS == 2
    whole = preprocessed(source, None)
    exported_whole = set(EXPORTED.findall(whole))
    assert {f"mmbc_{arm}_{k.name}" for k in KERNELS} <= exported_whole
    exported, sizes = [], []
    for part in (1, 2):
        text = preprocessed(source, part)
        defined = set(FUNCTION.findall(text))
        called = set(re.findall(rf"\b(mmbc_{arm}_f\d+)\(", text))
        assert len(defined) > 10 and called
        assert called <= defined, f"part {part} calls {sorted(called - defined)} without defining them"
        exported.append(set(EXPORTED.findall(text)))
        sizes.append(len(text))
    assert not exported[0] & exported[1] and exported[0] | exported[1] == exported_whole  # each symbol once
    # the parts share the work; since only the shipped bank sizes are generated and the analysis kernels are in a
    # library of their own, the fused steps' shared closure (transition, covariance) is a larger share: the largest
    # part is 0.71 of the PUMA's, 0.68 of the UR5's, 0.70 of the Panda's
    assert max(sizes) < 0.75 * len(whole)


def test_a_file_without_the_marker_is_one_part(tmp_path):
    assert compiler.parts_of(b"int f(void) { return 0; }\n") == 1
    assert compiler.parts_of(f"/* x */\n{partition.MARKER}\n".encode()) == partition.PARTS
