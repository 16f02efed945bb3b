"""``python -m mmbc_casadi.codegen [--check]``: the entry point of the generator, :mod:`.kernels.generate`.

Besides the kernels, it writes ``generated/example_params.h``, the constants of the C closed-loop
example (``codegen/closed_loop_example.c``, ``make -C codegen run``), from the shipped figure-2
scenario: so the example builds from committed files alone.

``--out`` is checked before anything is generated: a file, a device or an unwritable folder is
refused with one line and exit code 2.
"""

import argparse
import sys

from mmbc_casadi.arm.params import ArmParams
from mmbc_casadi.errors import ValidationError
from mmbc_casadi.files import check_output_folder
from mmbc_casadi.kernels.generate import main


def _extra(params: ArmParams) -> dict[str, bytes]:
    from mmbc_casadi.studies.bench import example_files

    return example_files(params)


def checked_main(argv: list[str] | None = None) -> int:
    """:func:`mmbc_casadi.kernels.generate.main`, after checking that ``--out`` can be written (unless ``--check``)."""
    args = sys.argv[1:] if argv is None else argv
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--out", default="generated")
    pre.add_argument("--check", action="store_true")
    known, _ = pre.parse_known_args(args)
    if not known.check:
        try:
            check_output_folder(known.out, "--out")
        except ValidationError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    return main(args, extra=_extra)


if __name__ == "__main__":
    sys.exit(checked_main())
