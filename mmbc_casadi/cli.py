"""The ``mmbc`` command line (also ``python -m mmbc_casadi``).

Exit codes: 0 success, 1 a check or study failed, 2 bad input (one line on stderr, no
traceback).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import MMBCError


def _bench(args: argparse.Namespace) -> int:
    from . import bench

    return bench.run(args.what, args.json)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mmbc", description="Multiple Model-Based Control of a PUMA-560")
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("bench", help="print kernel and loop timings")
    b.add_argument("what", nargs="?", default="all", choices=["kernels", "all"])
    b.add_argument("--json", type=Path, default=None, help="also write the figures to this JSON file")
    b.set_defaults(run=_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args))
    except MMBCError as exc:
        print(f"mmbc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mmbc: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
