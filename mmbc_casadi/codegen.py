"""``python -m mmbc_casadi.codegen [--check]``: the entry point of the generator, :mod:`.kernels.generate`."""

import sys

from mmbc_casadi.kernels.generate import main

if __name__ == "__main__":
    sys.exit(main())
