"""Copy the tables of ``docs/bench.md`` and the scenario reference into the README.

    mmbc bench all --json docs/bench.json > docs/bench.md && python docs/refresh_readme.py
    python docs/refresh_readme.py --reference     # the scenario reference only

Each README block between ``<!-- bench:NAME -->`` and ``<!-- /bench:NAME -->`` is replaced
by the benchmark table whose header starts as listed in HEADERS; the scenario reference (from
``[trajectory]`` to the last field of ``[comparators]``) by
:func:`mmbc_casadi.config.scenario.describe`.
"""

from __future__ import annotations

import re
from pathlib import Path

HEADERS = {"kernels": "| kernel |", "steps": "| one MMBC", "runs": "| figure-2 run", "startup": "| start |",
           "flags": "| flags", "bank": "| bank size", "substeps": "| RK4 sub-steps", "sweep": "| sweep of"}
ROOT = Path(__file__).resolve().parents[1]


def refresh_reference(readme: str) -> str:
    """``readme`` with its scenario reference replaced by ``describe()``."""
    from mmbc_casadi.config.scenario import describe

    lines = readme.split("\n")
    start = lines.index("`[trajectory]`")
    end = next(i for i in range(start, len(lines)) if lines[i].startswith("- `imm_stay_probability`"))
    lines[start:end + 1] = describe().split("\n")
    return "\n".join(lines)


def main() -> None:
    import sys

    if sys.argv[1:] == ["--reference"]:
        (ROOT / "README.md").write_text(refresh_reference((ROOT / "README.md").read_text()))
        return
    bench = (ROOT / "docs" / "bench.md").read_text()
    tables = [b.strip() for b in bench.split("\n\n") if b.strip().startswith("|")]
    readme = (ROOT / "README.md").read_text()
    for name, head in HEADERS.items():
        table = next(t for t in tables if t.startswith(head))
        pattern = re.compile(rf"(<!-- bench:{name} -->\n).*?(\n<!-- /bench:{name} -->)", re.S)
        readme, count = pattern.subn(lambda m, table=table: m.group(1) + table + m.group(2), readme)
        if count != 1:
            raise SystemExit(f"README has {count} blocks named bench:{name}")
    (ROOT / "README.md").write_text(refresh_reference(readme))


if __name__ == "__main__":
    main()
