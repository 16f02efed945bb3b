"""The built-in arm's rendering and the VM's cache of its kernels.

Run as a script (``python render.py OUT``), in a process of its own, from a folder outside the checkout (the
installed package is what renders): it pickles ``generate.render`` of the built-in arm at OUT, then fills the
session's VM cache with the same kernels, already built for the rendering.  ``vm_functions_folder`` then
finds them there rather than build them again.
"""

from __future__ import annotations

import pickle
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mmbc_casadi.arm.params import ArmParams
    from mmbc_casadi.kernels.expressions import KernelBuilder


def fill_vm_cache(params: ArmParams, builder: KernelBuilder | None = None) -> None:
    """Serialize every kernel of ``params`` into the VM's cache (``loader.vm_functions``); ``builder``: a
    ``KernelBuilder`` that has built them already."""
    from mmbc_casadi.runtime import loader

    functions = loader.vm_functions(params, builder)
    for name in functions:
        functions[name]


def main(out: Path) -> None:
    from mmbc_casadi.arm.params import load_params
    from mmbc_casadi.arm.symbolic import build
    from mmbc_casadi.kernels import generate
    from mmbc_casadi.kernels.expressions import KernelBuilder

    params = load_params("puma560")
    builder = KernelBuilder(build(params))
    out.write_bytes(pickle.dumps(generate.render(params, builder)))
    fill_vm_cache(params, builder)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
