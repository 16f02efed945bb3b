"""Golden outputs of a checkout, and the differences between two sets of them.

``python docs/golden.py OUT [--rev REV]`` runs the cases below with this checkout's package (or
REV's, checked out into a temporary git worktree) and writes each case's results into OUT and
their digest to ``OUT/digest.json``.  ``python docs/golden.py --compare A B`` prints, per case,
whether the two are bit-identical and otherwise the largest difference of any metric (relative to
it) and of any time series (relative to its column's largest value); "inf" where a number is there
in one and missing (null) in the other: a threshold crossed, a lock time reached or not.  Run it
before and after a change that must not change the numbers (or that the note then names and
measures).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RUN = ("import runpy, sys; sys.meta_path = [f for f in sys.meta_path if '__editable__' not in "
       "getattr(f, '__module__', '')]; sys.argv = ['mmbc', *sys.argv[1:]]; "
       "runpy.run_module('mmbc_casadi', run_name='__main__')")
"""Run the package of PYTHONPATH's checkout (an editable install's hook would serve this one's)."""

CASES = {
    **{f"{s}-{e}": ["simulate", s, "--engine", e] for s in ("fig2", "fig4", "ur5-fig2", "ur5-fig4", "panda-fig2")
       for e in ("python", "fused")},
    "fig3": ["sweep", "fig3", "--seeds", "3", "--timeseries", "--no-progress"],
    "trajectories": ["sweep", "trajectories", "--seeds", "1", "--timeseries", "--no-progress"],
    "generalization": ["reproduce", "generalization", "--seed", "2", "--cases", "60", "--no-progress"],
}
"""Case name -> the ``mmbc`` command (``--out`` is added)."""


def run(checkout: Path, out: Path) -> dict:
    """Run every case with the package in ``checkout`` into ``out``; {case: {file: digest}}."""
    env = {**os.environ, "PYTHONPATH": str(checkout), "MMBC_CACHE_DIR": os.environ.get(
        "MMBC_CACHE_DIR", str(Path.home() / ".cache" / "mmbc_casadi"))}
    digest = {}
    for case, words in CASES.items():
        folder = out / case
        subprocess.run([sys.executable, "-c", RUN, *words, "--out", str(folder)], env=env, cwd=checkout,
                       check=True, capture_output=True)
        digest[case] = {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
                        for p in sorted(folder.rglob("*")) if p.suffix in (".json", ".csv")}
        print(f"{case}: {len(digest[case])} files", file=sys.stderr)
    (out / "digest.json").write_text(json.dumps(digest, indent=1) + "\n")
    return digest


def _columns(path: Path) -> list[list[float]]:
    """The numbers of a file as columns: a CSV's columns, or a JSON file's numbers, each its own column."""
    if path.suffix == ".csv":
        with path.open() as f:
            rows = list(csv.reader(f))[1:]
        return [[float(v) for v in col] for col in zip(*rows) if all(_is_number(v) for v in col)]
    out: list[list[float]] = []

    def walk(obj):
        if isinstance(obj, dict):
            for v in obj.values():
                walk(v)
        elif isinstance(obj, list):
            for v in obj:
                walk(v)
        elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
            out.append([float(obj)])
        elif obj is None:
            out.append([math.nan])

    walk(json.loads(path.read_text()))
    return out


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def _difference(x: list[list[float]], y: list[list[float]]) -> float:
    """The largest difference of two files' numbers, each relative to its column's largest magnitude (inf when
    the shapes differ, or a number is missing in one of them)."""
    if len(x) != len(y) or any(len(u) != len(v) for u, v in zip(x, y)):
        return math.inf
    worst = 0.0
    for u, v in zip(x, y):
        if any(math.isnan(a) != math.isnan(b) for a, b in zip(u, v)):
            return math.inf
        scale = max((abs(a) for a in u + v if not math.isnan(a)), default=0.0)
        if scale > 0:
            worst = max(worst, max(abs(a - b) for a, b in zip(u, v) if not math.isnan(a)) / scale)
    return worst


def compare(a: Path, b: Path) -> bool:
    """Print each case's verdict; True when every file is bit-identical."""
    da, db = (json.loads((p / "digest.json").read_text()) for p in (a, b))
    same_all = True
    for case in da:
        files = da[case]
        differ = [f for f in files if db.get(case, {}).get(f) != files[f]]
        if not differ:
            print(f"{case}: identical ({len(files)} files)")
            continue
        same_all = False
        worst = {"json": (0.0, ""), "csv": (0.0, "")}
        for f in differ:
            kind = Path(f).suffix[1:]
            d = _difference(_columns(a / case / f), _columns(b / case / f))
            if d > worst[kind][0]:
                worst[kind] = (d, f)
        print(f"{case}: {len(differ)} of {len(files)} files differ; largest relative difference "
              f"metrics {worst['json'][0]:.2e} ({worst['json'][1]}), time series {worst['csv'][0]:.2e} "
              f"({worst['csv'][1]})")
    return same_all


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", type=Path, help="folder for the results and digest.json")
    ap.add_argument("--rev", help="run this commit's package (a temporary git worktree) instead of this checkout")
    ap.add_argument("--compare", nargs=2, type=Path, metavar=("A", "B"), help="compare two golden folders")
    args = ap.parse_args()
    if args.compare:
        return 0 if compare(*args.compare) else 1
    if args.out is None:
        ap.error("give OUT, or --compare A B")
    if args.out.exists() and any(args.out.iterdir()):
        ap.error(f"{args.out} is not empty")
    if not args.rev:
        run(ROOT, args.out)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "rev"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), args.rev], check=True,
                       capture_output=True)
        try:
            run(tree, args.out)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], check=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
