"""``python -m mmbc_casadi.codegen [--check]``: the entry point of the generator, :mod:`.kernels.generate`.

Besides the kernels, it writes ``generated/example_params.h``, the constants of the C closed-loop
example (``codegen/closed_loop_example.c``, ``make -C codegen run``), from the shipped figure-2
scenario: so the example builds from committed files alone.
"""

import sys

from mmbc_casadi.arm.params import ArmParams
from mmbc_casadi.kernels.generate import main


def _extra(params: ArmParams) -> dict[str, bytes]:
    from mmbc_casadi.studies.bench import example_files

    return example_files(params)


if __name__ == "__main__":
    sys.exit(main(extra=_extra))
