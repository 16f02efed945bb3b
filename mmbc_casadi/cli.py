"""The ``mmbc`` command line (also ``python -m mmbc_casadi``).

Exit codes: 0 success, 1 a check or study failed, 2 bad input (one line on stderr, no
traceback).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path
from typing import Any, NoReturn

from mmbc_casadi.errors import MMBCError, ValidationError
from mmbc_casadi.studies import GENERALIZATION_ARMS, STUDIES

FIELD_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
"""A ``--set`` field: dotted names of letters, digits and underscores."""


def parse_sets(items: list[str]) -> dict:
    """``["payload.mass_kg=3.0", ...]`` -> ``{"payload.mass_kg": 3.0}``; values are TOML, one per line."""
    import tomllib

    out = {}
    for item in items:
        if "\n" in item or "\r" in item:
            raise ValidationError("--set", f"one FIELD=VALUE per --set, on one line; got a line break in {item!r}")
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValidationError("--set", f"expected FIELD=VALUE, got {item!r}")
        if not FIELD_NAME.fullmatch(key.strip()):
            raise ValidationError("--set", f"{key.strip()!r} is not a field name (dotted names such as "
                                  "payload.mass_kg)")
        try:
            out[key.strip()] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = value  # a bare word: a string
    return out


def _shipped_kind(path: Path) -> str:
    """``"sweep"`` for a sweep file (it has ``base`` or ``axes``), else ``"scenario"``."""
    from mmbc_casadi.config.scenario import read_toml

    return "sweep" if {"base", "axes"} & set(read_toml(path)) else "scenario"


def _resolve(name: str | None, want: str) -> Path | None:
    """A scenario or sweep argument: a file path, or the name of a shipped file (``fig4``); checks its kind."""
    from mmbc_casadi.config.scenario import resolve_source, shipped_files

    if name is None:
        return None
    path = resolve_source(name)
    if path in shipped_files().values() and _shipped_kind(path) != want:
        other = "simulate" if want == "sweep" else "sweep"
        raise ValidationError(name, f"a shipped {_shipped_kind(path)} file: run it with 'mmbc {other} {name}'")
    return path


def _list(args: argparse.Namespace) -> int:
    from mmbc_casadi.config.scenario import read_toml, shipped_files

    print("shipped files (name them anywhere: mmbc simulate NAME, mmbc sweep NAME, simulate(\"NAME\")):")
    for name, path in shipped_files().items():
        kind = _shipped_kind(path)
        text = read_toml(path).get("description") or next(
            (line.lstrip("# ").strip() for line in path.read_text("utf-8").splitlines() if line.startswith("#")), "")
        print(f"  {name:<14} {kind:<9} {text}")
    return 0


def check_run_folder(out: Path, force: bool) -> Path:
    """Refuse, before running, an ``--out`` that cannot take a run's files, or would lose other results.

    Parameters
    ----------
    out : Path
        The run's folder.
    force : bool
        Allow replacing a previous run's folder (one holding only a run's files, ``results.RUN_FILES``).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ValidationError
        As :func:`mmbc_casadi.files.check_replaceable_folder`, the check :meth:`Result.write` makes too.
    """
    from mmbc_casadi.files import check_replaceable_folder
    from mmbc_casadi.loop.results import RUN_FILES

    return check_replaceable_folder(out, RUN_FILES, force, "--out", "--force")


def _simulate(args: argparse.Namespace) -> int:
    from mmbc_casadi.config.scenario import load_scenario
    from mmbc_casadi.loop.closed_loop import simulate

    check_run_folder(args.out, args.force)
    scenario = load_scenario(_resolve(args.scenario, "scenario"), overrides=parse_sets(args.set))
    if args.log is not None and args.log not in scenario["controller"]["controllers"]:
        raise ValidationError("--log", f"{args.log!r} is not one of the scenario's controllers "
                              f"{scenario['controller']['controllers']}")
    result = simulate(scenario, engine=args.engine)
    written = result.write(args.out, replace=args.force, plot=args.plot, log=args.log)  # one set: all or nothing
    print(summary_table(result.metrics()))
    print(f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _estimate(args: argparse.Namespace) -> int:
    from mmbc_casadi.files import write_folder_atomic
    from mmbc_casadi.loop.replay import Log, estimate_log
    from mmbc_casadi.model import load_model

    check_run_folder(args.out, args.force)
    tables: dict[str, dict] = {}
    for key, value in parse_sets(args.set).items():
        table, _, name = key.partition(".")
        if not name or "." in name:
            raise ValidationError("--set", f"{key!r}: expected TABLE.FIELD, e.g. estimator.bank_kg=[0, 1, 2, 3], or "
                                  "options.FIELD for the estimator's own options")
        tables.setdefault(table, {})[name] = value
    options = tables.pop("options", None)
    from mmbc_casadi.arm.params import load_params

    log = Log.read(args.log, load_params(args.arm).dof)  # the input checked before the kernels are loaded
    model = load_model(args.arm)
    estimates = estimate_log(model, log, estimator=args.estimator, settings=tables, options=options,
                             friction=not args.no_friction)
    files = {"estimate.csv": estimates.csv().encode()}
    if args.plot:
        import io

        import matplotlib.pyplot as plt

        from mmbc_casadi.loop.plotting import DPI, estimate_figure

        fig = estimate_figure(estimates, args.estimator)
        png = io.BytesIO()
        fig.savefig(png, format="png", dpi=DPI, bbox_inches="tight")
        plt.close(fig)
        files["estimate.png"] = png.getvalue()
    written = write_folder_atomic(args.out, files, replace=args.force)
    print(f"final estimate {estimates.payload_estimate[-1]:.3f} kg over {log.t[-1]:.3f} s; "
          f"wrote {', '.join(str(p) for p in written)}")
    return 0


def _export_c(args: argparse.Namespace) -> int:
    from mmbc_casadi.arm.params import load_params
    from mmbc_casadi.config.scenario import parse_scenario
    from mmbc_casadi.files import check_replaceable_folder, write_folder_atomic
    from mmbc_casadi.loop.controller import Controller
    from mmbc_casadi.loop.export_c import CONTROLLER_SOURCES, export_files

    scenario = parse_scenario(_resolve(args.scenario, "scenario"), overrides=parse_sets(args.set))
    arm = load_params(scenario.model).name
    check_replaceable_folder(args.out, ("mmbc_config.h", *CONTROLLER_SOURCES, f"mmbc_{arm}.c", f"mmbc_{arm}.h"),
                             args.force, "--out", "--force")
    name = args.controller or ("mmbc" if "mmbc" in scenario.controller.controllers else None)
    if name is None or name not in scenario.controller.controllers:
        raise ValidationError("--controller", f"{name!r} is not one of the scenario's controllers "
                              f"{list(scenario.controller.controllers)}")
    ctrl = Controller.from_scenario(scenario, estimator=name)
    written = write_folder_atomic(args.out, export_files(ctrl, args.scenario or "the default scenario"),
                                  replace=args.force)
    print(f"wrote {', '.join(str(p) for p in written)}; build: cc -O2 -I{args.out} your_loop.c "
          f"{args.out}/mmbc_controller.c {args.out}/mmbc_{ctrl.model.params.name}.c -lm")
    return 0


def summary_table(metrics: dict) -> str:
    """A Markdown table of per-controller errors and estimates."""
    n = len(next(iter(metrics["controllers"].values()))["joints"])
    head = "| controller | " + " | ".join(f"joint {i + 1} RMS / peak (deg)" for i in range(n))
    lines = [head + " | final a_hat (kg) | lock time (s) |", "|---" * (n + 3) + "|"]
    for name, c in metrics["controllers"].items():
        cells = [f"{j['rms_error_deg']:.4f} / {j['peak_abs_error_deg']:.4f}" for j in c["joints"]]
        lock = c["payload_estimate_kg"]["lock_time_s"]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {c['payload_estimate_kg']['final']:.3f} | "
                     + ("never" if lock is None else f"{lock:.3f}") + " |")
    return "\n".join(lines)


def _reproduce(args: argparse.Namespace) -> int:
    import time

    from mmbc_casadi.config.sweep import MAX_CASES
    from mmbc_casadi.files import check_output_folder
    from mmbc_casadi.studies.reproduce import claims_table, reproduce

    if args.cases is not None and args.cases > MAX_CASES:
        raise ValidationError("--cases", f"at most {MAX_CASES} (a sweep's limit), got {args.cases}")
    check_output_folder(args.out, "--out")
    if args.arm is not None and args.study not in ("generalization", "all"):
        raise ValidationError("--arm", f"only the generalization study draws on an arm, not {args.study!r} "
                                       "(mmbc reproduce ur5, mmbc reproduce panda: figures 2 and 4 on those arms)")
    t0 = time.perf_counter()
    outputs = reproduce(args.study, args.out, seeds=args.seeds, quick=args.quick, progress=not args.no_progress,
                        generalization_seed=args.seed, generalization_cases=args.cases,
                        generalization_arm=args.arm or "puma560")
    print(claims_table(outputs))
    print(f"wrote {args.out}/{{{','.join(o.name for o in outputs)}}} in {time.perf_counter() - t0:.1f} s")
    return 0


SWEEP_FAILURE_BASE = 10
"""``mmbc sweep`` exits 10 + N when N cases failed (N capped at 100): never confused with 1 or 2."""


def check_sweep_folder(out: Path, ids: list[str], force: bool) -> Path:
    """Refuse, before running, a sweep ``--out`` that is unusable or holds something other than this sweep.

    Parameters
    ----------
    out : Path
        The sweep folder.
    ids : list of str
        This sweep's case ids.
    force : bool
        Allow a folder that holds another sweep's cases (they stay; the summary becomes this sweep's).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ValidationError
        ``--out`` is a file, a device, under a file or unwritable; a non-empty folder that is not a
        sweep's; or, without ``force``, another sweep's.
    """
    import json

    from mmbc_casadi.files import check_output_folder

    check_output_folder(out, "--out")
    if not out.is_dir() or not any(out.iterdir()):
        return out
    try:
        index = json.loads((out / "index.json").read_bytes())
        theirs = {row["id"] for row in index}
    except (OSError, ValueError, TypeError, KeyError):
        raise ValidationError("--out", f"{out} is not empty and is not a sweep's folder (no readable index.json); "
                              "choose an empty or new folder") from None
    if theirs != set(ids) and not force:
        raise ValidationError("--out", f"{out} holds another sweep ({len(theirs - set(ids))} of its {len(theirs)} "
                              "cases are not this sweep's); give --force to run this one there too (its summary "
                              "replaced), or choose another folder")
    return out


MAX_WORKERS = os.cpu_count() or 1
"""The most local worker processes ``mmbc sweep --workers`` starts: one per CPU."""


def connect_dask(address: str, timeout: float) -> object:
    """A Dask client on ``address``, checked: connected within ``timeout`` s, with workers that run this package.

    Parameters
    ----------
    address : str
        The scheduler, e.g. ``tcp://host:8786``.
    timeout : float
        Seconds to wait for the scheduler, and then for a first worker.

    Returns
    -------
    distributed.Client
        Connected; close it when done.

    Raises
    ------
    ValidationError
        Named ``--scheduler``: dask.distributed missing, no scheduler answering, no workers, or
        workers that cannot import this package (the message says what to install).
    """
    try:
        import dask
        from dask.distributed import Client
    except ImportError:
        raise ValidationError("--scheduler", "needs dask.distributed: pip install 'mmbc-casadi[distributed]'") from None
    from importlib import metadata

    def first_line(exc: BaseException) -> str:
        return (str(exc).strip().splitlines() or [""])[0][:200]

    import threading

    outcome: list[Any] = []

    def connect() -> None:  # in a thread: a peer that accepts and never answers must not hang the command
        try:
            with dask.config.set({"distributed.comm.timeouts.connect": f"{timeout}s"}):
                outcome.append(Client(address, timeout=timeout))
        except Exception as exc:  # OSError, TimeoutError, ValueError (a malformed address), a non-Dask peer...
            outcome.append(exc)

    thread = threading.Thread(target=connect, daemon=True)
    thread.start()
    thread.join(1.5 * timeout + 1)
    if not outcome or isinstance(outcome[0], Exception):
        why = (f"{type(outcome[0]).__name__}: {first_line(outcome[0])}" if outcome else "no answer")
        raise ValidationError("--scheduler", f"no Dask scheduler answered at {address} within {timeout:g} s "
                              f"({why}); check the address, or start one with 'dask scheduler'")
    client = outcome[0]
    try:
        try:
            client.wait_for_workers(1, timeout=timeout)
        except Exception:
            raise ValidationError("--scheduler", f"the scheduler at {address} has no workers (waited {timeout:g} s);"
                                  f" start some with 'dask worker {address}'") from None
        try:
            client.run(exec, "import mmbc_casadi.studies.sweeps")
        except Exception as exc:
            version = metadata.version("mmbc-casadi")
            raise ValidationError("--scheduler", f"the workers at {address} cannot run the sweep "
                                  f"({type(exc).__name__}: {first_line(exc)}); install this package on every "
                                  f"worker: pip install 'mmbc-casadi=={version}'") from None
    except BaseException:
        client.close()
        raise
    return client


def _sweep(args: argparse.Namespace) -> int:
    import time

    from mmbc_casadi.config.sweep import load_sweep
    from mmbc_casadi.files import check_output_folder
    from mmbc_casadi.studies.sweeps import ignore_interrupts, load_results, run_sweep, summary, write_summary

    check_output_folder(args.out, "--out")
    # every case validated before anything runs (a progress bar while expanding a large sweep)
    _, cases = load_sweep(_resolve(args.sweep, "sweep"), seeds=args.seeds, progress=not args.no_progress)
    check_sweep_folder(args.out, [c.id for c in cases], args.force)
    axes = [k for k in cases[0].labels if k != "seed"] + ["seed"]
    t0 = time.perf_counter()
    kw = {"progress": not args.no_progress, "timeseries": args.timeseries}
    try:
        if args.scheduler:
            client = connect_dask(args.scheduler, args.connect_timeout)
            try:
                outcome = run_sweep(cases, args.out, client.get_executor(), **kw)
            finally:
                client.close()
        elif args.workers == 1:
            outcome = run_sweep(cases, args.out, None, **kw)
        else:
            from concurrent.futures import ProcessPoolExecutor

            pool = ProcessPoolExecutor(max_workers=min(args.workers or MAX_WORKERS, len(cases)),
                                       initializer=ignore_interrupts)
            try:
                outcome = run_sweep(cases, args.out, pool, **kw)
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
    except KeyboardInterrupt:
        print("mmbc: interrupted; the finished cases are kept: rerun the same command to resume", file=sys.stderr)
        return 130
    wall = time.perf_counter() - t0
    rows = summary(load_results(args.out, cases), axes)
    write_summary(args.out, rows)
    if not args.no_plot:
        from mmbc_casadi.studies import figures  # matplotlib: half a second, not to be spent while the cases run

        for axis in axes[:-1]:  # not the seed: the figures are means over the seeds
            figures.axis_figure(rows, axis, args.out / f"rms_vs_{axis.replace('.', '_')}",
                                f"{Path(str(args.sweep)).stem}: joint-2 RMS error against the "
                                f"{figures.axis_name(axis)}")
    print((args.out / "summary.md").read_text())
    ran = outcome["done"] + len(outcome["failed"])
    print(f"{len(cases)} cases: {outcome['done']} run, {outcome['skipped']} already done, "
          f"{len(outcome['failed'])} failed; {ran / wall if wall > 0 and ran else 0:.1f} cases/s")
    for cid, err in outcome["failed"].items():
        print(f"  failed {cid}: {err}", file=sys.stderr)
    n_failed = len(outcome["failed"])
    return SWEEP_FAILURE_BASE + min(n_failed, 100) if n_failed else 0


def _bench(args: argparse.Namespace) -> int:
    from mmbc_casadi.files import check_output_file
    from mmbc_casadi.studies import bench_run

    if args.json is not None:
        check_output_file(args.json, "--json")
    if args.figure is not None:
        check_output_file(args.figure, "--figure")
    if args.what == "linearization":  # issue 16: minutes (valgrind, the Pinocchio build once); not part of "all"
        from mmbc_casadi.studies import linearization

        return linearization.run(args.json, args.figure)
    return bench_run.run(args.what, args.json)


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {value}")
    return value


def _workers(text: str) -> int:
    value = _positive_int(text)
    if value > MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"at most {MAX_WORKERS} (one per CPU), got {value}")
    return value


def _timeout(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not 0.1 <= value <= 300:
        raise argparse.ArgumentTypeError(f"expected 0.1 to 300 s, got {text}")
    return value


class _Parser(argparse.ArgumentParser):
    """argparse with the package's error format: one line on stderr, exit 2."""

    def error(self, message: str) -> NoReturn:
        print(f"mmbc: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


MAX_SEEDS = 1000
"""The most noise seeds per case ``mmbc reproduce --seeds`` runs: refused before any work beyond it."""


def _at_most(limit: int) -> Any:
    """An argparse type: an integer from 1 to ``limit``."""
    def parse(text: str) -> int:
        value = _positive_int(text)
        if value > limit:
            raise argparse.ArgumentTypeError(f"at most {limit}, got {value}")
        return value

    return parse


def build_parser() -> argparse.ArgumentParser:
    from mmbc_casadi import __version__

    parser = _Parser(prog="mmbc", description="Multiple Model-Based Control of a PUMA-560")
    parser.add_argument("--version", action="version", version=f"mmbc-casadi {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    li = sub.add_parser("list", help="list the shipped scenario and sweep files, by name")
    li.set_defaults(run=_list)
    s = sub.add_parser("simulate", help="run one scenario, write metrics.json and timeseries.csv")
    s.add_argument("scenario", nargs="?", default=None,
                   help="scenario TOML, or a shipped one's name (mmbc list); default: the built-in defaults")
    s.add_argument("--out", type=Path, required=True, help="output folder")
    s.add_argument("--plot", action="store_true",
                   help="also write DIR/plot.png: errors, torques, payload estimates, probabilities")
    s.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a scenario field, e.g. --set payload.mass_kg=3.0 (repeatable)")
    s.add_argument("--engine", default="auto", choices=["auto", "python", "fused"],
                   help="auto (default): one compiled call per sample where the estimator allows, else python")
    s.add_argument("--force", action="store_true", help="replace the results of a previous run in --out")
    s.add_argument("--log", default=None, metavar="CONTROLLER",
                   help="also write DIR/log.csv: that controller's run as a recorded run (mmbc estimate reads it)")
    s.set_defaults(run=_simulate)
    e = sub.add_parser("estimate", help="run the payload estimator over a recorded run (a log of a real arm)")
    e.add_argument("log", type=Path, help="CSV: t_s, q_meas<j>_deg, tau<j>_nm, q_des<j>_deg, qd_des<j>_deg_s, "
                                          "qdd_des<j>_deg_s2 (mmbc simulate --log writes one)")
    e.add_argument("--arm", required=True, help="the arm: a built-in name (puma560, ur5, panda) or a parameter file")
    e.add_argument("--out", type=Path, required=True, help="output folder: estimate.csv (and estimate.png)")
    e.add_argument("--estimator", default="mmbc", help="a registered estimator (default mmbc) or file.py:Class")
    e.add_argument("--set", action="append", default=[], metavar="TABLE.FIELD=VALUE",
                   help="a setting, as in a scenario: --set estimator.bank_kg=[0,1,2,3], or the estimator's own "
                        "option: --set options.gain=2 (repeatable)")
    e.add_argument("--no-friction", action="store_true", help="the controller's model had no friction compensation")
    e.add_argument("--plot", action="store_true", help="also write DIR/estimate.png")
    e.add_argument("--force", action="store_true", help="replace the results of a previous run in --out")
    e.set_defaults(run=_estimate)
    x = sub.add_parser("export-c", help="write a scenario's controller as C: its config header, the C controller "
                                        "and the arm's kernels")
    x.add_argument("scenario", nargs="?", default=None, help="scenario TOML, or a shipped one's name (mmbc list)")
    x.add_argument("--out", type=Path, required=True, help="output folder")
    x.add_argument("--controller", default=None, help="which of the scenario's controllers (default mmbc)")
    x.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help="override a scenario field")
    x.add_argument("--force", action="store_true", help="replace a previous export in --out")
    x.set_defaults(run=_export_c)
    r = sub.add_parser("reproduce", help="reproduce the paper's studies (figures 2-4, trajectory dependence)")
    r.add_argument("study", nargs="?", default="all",
                   choices=[*STUDIES, "all"])
    r.add_argument("--out", type=Path, default=Path("results"), help="output folder (default ./results)")
    r.add_argument("--seeds", type=_at_most(MAX_SEEDS), default=5,
                   help=f"noise seeds per case (default 5, at most {MAX_SEEDS})")
    r.add_argument("--seed", type=_non_negative_int, default=2,
                   help="generalization: the seed of the random scenarios (default 2, the test seed; 1 is the "
                        "training seed the defaults were chosen on)")
    r.add_argument("--cases", type=_positive_int, default=None,
                   help="generalization: how many random scenarios (default 300 on the PUMA-560, 150 on the UR5 "
                        "and the Panda; at most a sweep's 100000 cases)")
    r.add_argument("--arm", default=None, choices=[*GENERALIZATION_ARMS, "all"],
                   help="generalization: the arm whose random scenarios are drawn, payloads up to its rated payload "
                        "(default puma560; another arm writes OUT/generalization-ARM; all: the three)")
    r.add_argument("--quick", action="store_true", help="one seed, first and last value of each axis (smoke test)")
    r.add_argument("--no-progress", action="store_true", help="no progress bars")
    r.set_defaults(run=_reproduce)
    w = sub.add_parser("sweep", help="run a sweep file's cases (process pool or Dask), resumable")
    w.add_argument("sweep", help="sweep TOML (base scenario, seeds, [axes]), or a shipped one's name (mmbc list)")
    w.add_argument("--out", type=Path, required=True, help="output folder (rerun to resume)")
    w.add_argument("--workers", type=_workers, default=None,
                   help=f"local processes, at most {MAX_WORKERS} (default: the CPU count)")
    w.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on this Dask scheduler instead")
    w.add_argument("--connect-timeout", type=_timeout, default=15.0, metavar="SECONDS",
                   help="wait this long for the scheduler, then for a worker (default 15)")
    w.add_argument("--force", action="store_true", help="use an --out that holds another sweep's cases")
    w.add_argument("--seeds", type=_positive_int, default=None, help="override the file's seeds")
    w.add_argument("--timeseries", action="store_true", help="also write each case's timeseries.csv")
    w.add_argument("--no-plot", action="store_true",
                   help="write the summary tables only, no rms_vs_<axis> figures (and no matplotlib import)")
    w.add_argument("--no-progress", action="store_true", help="no progress bar")
    w.set_defaults(run=_sweep)
    b = sub.add_parser("bench", help="print kernel and loop timings")
    b.add_argument("what", nargs="?", default="all",
                   choices=["kernels", "steps", "controller", "runs", "startup", "scaling", "sweep", "estimators",
                            "all",
                            "linearization"])
    b.add_argument("--json", type=Path, default=None, help="also write the figures to this JSON file")
    b.add_argument("--figure", type=Path, default=None, metavar="PNG",
                   help="linearization: write the time-against-n figure here")
    b.set_defaults(run=_bench)
    return parser


def _stdout_closed() -> bool:
    """Whether standard output's reader has gone (``mmbc list | head -1``): its pipe reports an error."""
    import select

    try:
        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(events & select.POLLERR for _, events in poll.poll(0))
    except (OSError, ValueError, AttributeError):  # no file descriptor (a StringIO), no poll
        return False


def main(argv: list[str] | None = None) -> int:
    """Run ``mmbc`` with ``argv`` (default ``sys.argv[1:]``); return the exit code (module docstring).

    The working directory is put first on ``sys.path``, as ``python -m mmbc_casadi`` does, so a
    scenario's ``module:Class`` imports the same module under both.  A reader that closes standard
    output early (``| head``) ends the command quietly with its own exit code: the work is done.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        return int(args.run(args))
    except BrokenPipeError as exc:
        if not _stdout_closed():  # another pipe (a socket): a failed run
            print(f"mmbc: error: BrokenPipeError: {exc}", file=sys.stderr)
            return 1
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # nothing more to flush at exit
        return 0
    except ValidationError as exc:
        print(f"mmbc: error: {exc}", file=sys.stderr)
        return 2
    except MMBCError as exc:
        print(f"mmbc: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("mmbc: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # never a traceback: one line (MMBC_DEBUG=1 shows it)
        if os.environ.get("MMBC_DEBUG"):
            raise
        text = (str(exc).strip().splitlines() or [""])[0]
        print(f"mmbc: error: {type(exc).__name__}: {text} (MMBC_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
