"""Copy the tables of ``docs/bench.md`` and the scenario reference into the README.

    mmbc bench all --json docs/bench.json > docs/bench.md && python docs/refresh_readme.py
    mmbc bench scaling --json docs/bench-scaling.json > docs/bench-scaling.md && python docs/refresh_readme.py
    python docs/refresh_readme.py --reference     # the scenario reference only
    mmbc reproduce --out results && mmbc reproduce generalization --seed 1 --out results-train \
        && python docs/refresh_readme.py --results results results-train   # the studies' tables

Each README block between ``<!-- bench:NAME -->`` and ``<!-- /bench:NAME -->`` is replaced
by the benchmark table whose header starts as listed in HEADERS; the scenario reference (from
``[trajectory]`` to the last field of ``[comparators]``) by
:func:`mmbc_casadi.config.scenario.describe`.
"""

from __future__ import annotations

import re
from pathlib import Path

HEADERS = {"kernels": "| kernel |", "steps": "| one MMBC", "runs": "| figure-2 run", "startup": "| start |",
           "flags": "| flags", "bank": "| bank size", "substeps": "| RK4 sub-steps", "sweep": "| sweep of",
           "estimators": "| MMBC estimator variant", "arms-kernels": "| kernel size and time, by arm",
           "arms-cost": "| cost, by arm"}
ROOT = Path(__file__).resolve().parents[1]


def refresh_reference(readme: str) -> str:
    """``readme`` with its scenario reference replaced by ``describe()``."""
    from mmbc_casadi.config.scenario import describe

    lines = readme.split("\n")
    start = lines.index("`[trajectory]`")
    end = next(i for i in range(start, len(lines)) if lines[i].startswith("- `imm_stay_probability`"))
    lines[start:end + 1] = describe().split("\n")
    return "\n".join(lines)


def _tables(text: str) -> list[str]:
    """The Markdown tables of ``text``, in order."""
    return [b.strip() for b in text.split("\n\n") if b.strip().startswith("|")]


def _block(readme: str, name: str, body: str) -> str:
    pattern = re.compile(rf"(<!-- {name} -->\n).*?(<!-- /{name} -->)", re.S)
    readme, count = pattern.subn(lambda m: m.group(1) + body + "\n" + m.group(2), readme)
    if count != 1:
        raise SystemExit(f"README has {count} blocks named {name}")
    return readme


def refresh_results(readme: str, results: Path, train: Path) -> str:
    """``readme`` with the studies' blocks from ``results/*/summary.md``, and the generalization study's
    training-seed table from ``train/generalization/summary.md``."""
    from mmbc_casadi.studies.reproduce import STUDIES

    rows = ["| study | paper's claim | measured | holds |", "|---|---|---|---|"]
    for study in STUDIES:
        claims = next(t for t in _tables((results / study / "summary.md").read_text())
                      if t.startswith("| paper's claim |"))
        rows += [f"| {study} {line}" for line in claims.splitlines()[2:]]
    readme = _block(readme, "claims", "\n".join(rows))
    general = _tables((results / "generalization" / "summary.md").read_text())
    readme = _block(readme, "generalization", general[0])
    readme = _block(readme, "informed", general[-1])
    readme = _block(readme, "generalization-train", _tables((train / "generalization" / "summary.md").read_text())[0])
    readme = _block(readme, "estimators", _tables((results / "estimators" / "summary.md").read_text())[0])
    readme = _block(readme, "compare", _tables((results / "compare" / "summary.md").read_text())[0])
    readme = _block(readme, "fig3", next(t for t in _tables((results / "fig3" / "summary.md").read_text())
                                         if t.startswith("| payload (kg)")))
    readme = _block(readme, "trajectories", next(t for t in _tables((results / "trajectories" / "summary.md")
                                                                    .read_text()) if t.startswith("| move")))
    readme = _block(readme, "ur5", _tables((results / "ur5" / "summary.md").read_text())[0])
    future = _tables((results / "future" / "summary.md").read_text())
    readme = _block(readme, "future-joints", next(t for t in future if t.startswith("| joints feeding")))
    return _block(readme, "future-bank", next(t for t in future if t.startswith("| bank (kg)")))


def main() -> None:
    import sys

    if sys.argv[1:] == ["--reference"]:
        (ROOT / "README.md").write_text(refresh_reference((ROOT / "README.md").read_text()))
        return
    if sys.argv[1:2] == ["--results"]:
        (ROOT / "README.md").write_text(refresh_results((ROOT / "README.md").read_text(), Path(sys.argv[2]),
                                                        Path(sys.argv[3])))
        return
    # bench.md, then `mmbc bench scaling`'s own run (bench-scaling.md): a table in both (the arms') is the latter's
    bench = "\n\n".join(p.read_text() for p in (ROOT / "docs" / "bench.md", ROOT / "docs" / "bench-scaling.md")
                        if p.is_file())
    tables = [b.strip() for b in bench.split("\n\n") if b.strip().startswith("|")]
    readme = (ROOT / "README.md").read_text()
    for name, head in HEADERS.items():
        table = next(t for t in reversed(tables) if t.startswith(head))
        pattern = re.compile(rf"(<!-- bench:{name} -->\n).*?(\n<!-- /bench:{name} -->)", re.S)
        readme, count = pattern.subn(lambda m, table=table: m.group(1) + table + m.group(2), readme)
        if count != 1:
            raise SystemExit(f"README has {count} blocks named bench:{name}")
    (ROOT / "README.md").write_text(refresh_reference(readme))


if __name__ == "__main__":
    main()
