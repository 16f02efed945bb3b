"""How long ``pytest`` takes, and where its time goes.

    python docs/suite_time.py [--runs N] [PYTEST ARGUMENTS ...]

Each run is ``pytest -q -p no:cacheprovider`` from the checkout, as CI runs it on a clean clone (the tests'
``__pycache__`` folders are removed first), with this file loaded as a plugin.  Per run it prints:

- the host's load before the run: seconds of ``sum(i*i for i in range(10**7))`` (0.64 s on a quiet host);
- the wall time, and the CPU time (user + system) of every process of the run;
- of that CPU time, the pytest-xdist workers' own (with ``-n 0``: the one pytest process's), the controller's,
  and the rest: the processes the tests start (the CLI, the compiler, sweep workers, the rendering, a Dask
  cluster, ...);
- the seconds from the launch to the first test, and from the end of the last test to the exit.

A summary line gives the median wall time.  Extra arguments go to pytest (``-n 0``, ``-m "not cold"``, a path).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT_ENV, T0_ENV = "SUITE_TIME_DIR", "SUITE_TIME_T0"

# --- the plugin: each pytest process (controller, workers) records its own CPU time and its tests' span ------

_span: list[float] = []


def pytest_runtest_logstart(nodeid, location):
    if not _span:
        _span.append(time.time())


def pytest_runtest_logfinish(nodeid, location):
    _span[1:] = [time.time()]


def pytest_unconfigure(config):
    out = os.environ.get(OUT_ENV)
    if not out:
        return
    me = resource.getrusage(resource.RUSAGE_SELF)
    who = os.environ.get("PYTEST_XDIST_WORKER", "controller")
    t0 = float(os.environ[T0_ENV])
    record = {"cpu_s": me.ru_utime + me.ru_stime, "first_s": _span[0] - t0 if _span else None,
              "last_s": _span[-1] - t0 if _span else None}
    Path(out, f"{who}.json").write_text(json.dumps(record))


# --- the runner ---------------------------------------------------------------------------------------------

def gauge() -> float:
    """Seconds of a fixed single-core loop: the host's load."""
    t = time.perf_counter()
    sum(i * i for i in range(10**7))
    return time.perf_counter() - t


def run_once(pytest_args: list[str]) -> dict[str, float | str | None]:
    """One pytest run; its figures (seconds)."""
    for cache in (ROOT / "tests").rglob("__pycache__"):
        shutil.rmtree(cache, ignore_errors=True)
    load = gauge()
    with tempfile.TemporaryDirectory() as records:
        env = {**os.environ, OUT_ENV: records, T0_ENV: repr(time.time()),
               "PYTHONPATH": os.pathsep.join([str(ROOT / "docs"), *filter(None, [os.environ.get("PYTHONPATH")])])}
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        # -P: the checkout is not put on sys.path, as the `pytest` command does not (an installed package runs)
        proc = subprocess.run([sys.executable, "-P", "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p",
                               "suite_time", *pytest_args], cwd=ROOT, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        procs = {p.stem: json.loads(p.read_text()) for p in Path(records).glob("*.json")}
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0:
        sys.exit(f"suite_time: pytest exited {proc.returncode}: {lines[-1] if lines else proc.stderr[-500:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    workers = [r for name, r in procs.items() if name != "controller"] or [procs["controller"]]
    controller = procs["controller"]["cpu_s"] if len(procs) > 1 else 0.0
    firsts = [r["first_s"] for r in workers if r["first_s"] is not None]
    lasts = [r["last_s"] for r in workers if r["last_s"] is not None]
    return {"load_s": load, "wall_s": wall, "cpu_s": cpu, "workers_s": sum(r["cpu_s"] for r in workers),
            "controller_s": controller, "first_test_s": min(firsts), "tail_s": wall - max(lasts),
            "summary": lines[-1] if lines else ""}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=1, help="runs, one after another (default 1)")
    args, pytest_args = parser.parse_known_args(argv)
    if args.runs < 1:
        parser.error(f"--runs must be at least 1, got {args.runs}")
    print("| run | load (s) | wall (s) | CPU (s) | workers | controller | started processes | to first test (s) "
          "| after last test (s) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    walls = []
    for i in range(args.runs):
        r = run_once(pytest_args)
        walls.append(r["wall_s"])
        rest = r["cpu_s"] - r["workers_s"] - r["controller_s"]
        print(f"| {i + 1} | {r['load_s']:.2f} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | {r['workers_s']:.1f} | "
              f"{r['controller_s']:.1f} | {rest:.1f} | {r['first_test_s']:.1f} | {r['tail_s']:.1f} |", flush=True)
    print(f"\nmedian wall time {statistics.median(walls):.1f} s over {args.runs} run(s); pytest: {r['summary']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
