"""The two 7-joint targets of issue 15, measured in one run: ``python docs/panda_targets.py [--arm panda]``.

Prints the cold compile of the arm's shipped C at the runtime's flags, in two parts at once as the loader
compiles it (``arm_scaling.compile_seconds``) and as one whole file, back to back (wall and CPU seconds, and
their ratio); and the fused MMBC step ``mmbc_step_k3`` from C, its mean over the samples of the arm's replayed
figure-2 run (``bench.c_kernel_times`` with ``step_figures``' inputs), with the unchanged ``mass_matrix`` kernel
beside it as a gauge of the shared host's speed.
"""

from __future__ import annotations

import argparse

from mmbc_casadi import load_model
from mmbc_casadi.runtime import compiler
from mmbc_casadi.studies import arm_scaling, bench


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", default="panda", help="a shipped arm (default panda)")
    args = parser.parse_args()
    parts, whole = arm_scaling.compile_seconds(args.arm), arm_scaling.compile_seconds(args.arm, parts=1)
    print(f"cold compile, {' '.join(compiler.compiler_flags())}: two parts at once {parts[0]:.1f} s wall "
          f"({parts[1]:.1f} s CPU), whole file {whole[0]:.1f} s wall ({whole[1]:.1f} s CPU): "
          f"{parts[0] / whole[0]:.2f}x")
    model = load_model(args.arm, backend="compiled")
    scenario = arm_scaling.ARMS[args.arm]
    ns = bench.c_kernel_times(arm=args.arm, inputs=bench.fused_inputs(bench.step_figures(model, (3,), scenario)))
    print(f"fused MMBC step from C (mmbc_step_k3, mean over the samples of {scenario}): "
          f"{ns['mmbc_step_k3'] / 1e3:.2f} us; mass_matrix {ns['mass_matrix']:.0f} ns")


if __name__ == "__main__":
    main()
