"""Time this checkout against another commit in one run: ``python docs/compare_commits.py REV [--rounds N]``.

Checks REV out into a temporary git worktree, then runs ``mmbc bench steps`` and ``mmbc bench
runs`` for REV and for this checkout in alternation (N rounds, each in a fresh process with
its own kernel cache), and prints the median of each figure and the ratio this / REV.  The
machine is shared: alternating the two makes the load fall on both alike, and the ratios are
what to read.  The installed dependencies serve both (REV's code is imported from its worktree).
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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rev", help="the commit to compare against, e.g. HEAD~3")
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds (default 3)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(old), args.rev], check=True)
        try:
            runs: dict[str, list[dict]] = {"old": [], "new": []}
            for _ in range(args.rounds):
                for side, checkout in (("old", old), ("new", ROOT)):
                    runs[side].append(bench(checkout, Path(tmp) / f"cache-{side}", Path(tmp) / f"{side}.json"))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=True)
    print(f"| figure (median of {args.rounds}) | {args.rev} | this checkout | this / {args.rev} |")
    print("|---|---:|---:|---:|")
    for group, key in FIGURES:
        old_v = statistics.median(r[group][key] for r in runs["old"] if key in r.get(group, {}))
        new_v = statistics.median(r[group][key] for r in runs["new"] if key in r.get(group, {}))
        unit = group.split("_")[1]
        print(f"| {group}.{key} ({unit}) | {old_v:.2f} | {new_v:.2f} | {new_v / old_v:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
