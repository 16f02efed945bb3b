"""Time this checkout against another commit in one run: ``python docs/compare_commits.py REV [--rounds N]``.

Checks REV out into a temporary git worktree, then runs ``mmbc bench steps`` and ``mmbc bench
runs`` for REV and for this checkout in alternation (N rounds, each in a fresh process with
its own kernel cache), and prints the median of each figure and the ratio this / REV.  The
machine is shared: alternating the two makes the load fall on both alike, and the ratios are
what to read.  The installed dependencies serve both (REV's code is imported from its worktree).

Each ``mmbc bench`` times the C kernels with its own commit's driver.  So that the C figures
are measured one way, the ``mmbc_step_k3`` and ``filter_step`` of both commits' generated
C are also timed by this checkout's ``codegen/bench_kernels.c`` (every input 0.1, the fastest of
its rounds), the two programs run in alternation: the rows ``c_same_driver``.  ``--arm panda
--opt -O2 --c-only`` times another arm's C at other flags, and only that.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FIGURES = (("step_us", "python"), ("step_us", "fused_python"), ("step_us", "fused_c"),
           ("c_same_driver", "mmbc_step_k3"), ("c_same_driver", "filter_step"),
           ("run_ms", "fig2_python_loop"), ("run_ms", "fig2_compiled"))


# Run the package of PYTHONPATH's checkout: an editable install's import hook would otherwise
# serve this checkout's mmbc_casadi._generated to the other one.
RUN = ("import runpy, sys; sys.meta_path = [f for f in sys.meta_path if '__editable__' not in "
       "getattr(f, '__module__', '')]; sys.argv = ['mmbc', *sys.argv[1:]]; "
       "runpy.run_module('mmbc_casadi', run_name='__main__')")


def bench(checkout: Path, cache: Path, out: Path) -> dict:
    """One ``mmbc bench steps`` and ``runs`` of the package in ``checkout``; their JSON figures."""
    env = {**os.environ, "PYTHONPATH": str(checkout), "MMBC_CACHE_DIR": str(cache)}
    figures: dict = {}
    for what in ("steps", "runs"):
        subprocess.run([sys.executable, "-c", RUN, "bench", what, "--json", str(out)], env=env,
                       cwd=checkout, check=True, capture_output=True)
        figures.update(json.loads(out.read_text()))
    return figures


C_KERNELS = ("mmbc_step_k3", "filter_step")


def same_driver_program(checkout: Path, folder: Path, arm: str = "puma560", opt: str = "-O1") -> Path:
    """This checkout's bench_kernels.c built with ``checkout``'s generated C of ``arm``, for :data:`C_KERNELS`."""
    from mmbc_casadi.studies.bench import build_c_program

    generated = checkout / "generated"
    header = (generated / f"mmbc_{arm}.h").read_text()
    prefix = f"mmbc_{arm}_" if f"mmbc_{arm}_mmbc_step_k3(" in header else ""  # older commits: no prefix
    folder.mkdir(parents=True)
    return build_c_program("bench_kernels.c", {"kernel_list.h": "".join(f"X({prefix}{k})\n" for k in C_KERNELS)},
                           folder, opt, arm, generated)


def same_driver_times(exe: Path) -> dict[str, float]:
    """Microseconds per call of :data:`C_KERNELS` from one run of a :func:`same_driver_program`."""
    out = subprocess.run([str(exe), "0.5"], check=True, capture_output=True, text=True).stdout
    times = dict(line.split() for line in out.splitlines())
    return {k: float(next(v for name, v in times.items() if name.endswith(k))) / 1e3 for k in C_KERNELS}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rev", help="the commit to compare against, e.g. HEAD~3")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds (default 3)")
    parser.add_argument("--arm", default="puma560", help="the shipped arm of the C rows (default puma560)")
    parser.add_argument("--opt", default="-O1", help="the C rows' optimisation flag (default -O1, the runtime's)")
    parser.add_argument("--c-only", action="store_true", help="only the C rows (no mmbc bench)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(old), args.rev], check=True)
        try:
            runs: dict[str, list[dict]] = {"old": [], "new": []}
            exes = {side: same_driver_program(checkout, Path(tmp) / f"driver-{side}", args.arm, args.opt)
                    for side, checkout in (("old", old), ("new", ROOT))}
            for _ in range(args.rounds):
                for side, checkout in (("old", old), ("new", ROOT)):
                    runs[side].append({} if args.c_only else bench(checkout, Path(tmp) / f"cache-{side}",
                                                                     Path(tmp) / f"{side}.json"))
                    runs[side][-1]["c_same_driver"] = same_driver_times(exes[side])
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=True)
    print(f"| figure (median of {args.rounds}) | {args.rev} | this checkout | this / {args.rev} |")
    print("|---|---:|---:|---:|")
    for group, key in FIGURES:
        if args.c_only and group != "c_same_driver":
            continue
        old_v = statistics.median(r[group][key] for r in runs["old"] if key in r.get(group, {}))
        new_v = statistics.median(r[group][key] for r in runs["new"] if key in r.get(group, {}))
        unit = "us" if group == "c_same_driver" else group.split("_")[1]
        label = f"{group}.{key} ({args.arm}, {args.opt})" if group == "c_same_driver" else f"{group}.{key}"
        print(f"| {label} ({unit}) | {old_v:.2f} | {new_v:.2f} | {new_v / old_v:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
