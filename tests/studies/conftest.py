"""Fixtures of the studies' tests."""

from __future__ import annotations

import contextlib
import io
import json
import os
import pickle
import shutil

import pytest
from helpers import shared

from mmbc_casadi.studies import generalization as g


@pytest.fixture(scope="session")
def small(model, run_folder):
    """The small draw's run and its folder: the generalization study's draw at ``--quick`` (``QUICK_CASES``
    scenarios of seed ``TEST_SEED``), made once per test run by the first worker that asks (seconds of CPU).  Its
    figure is left out: ``quick`` draws it from the same cases.

    Read-only: a test that writes into the study's folder copies it first."""
    out = run_folder / "generalization-small"

    def make(summary_file):
        summary = g.run(out, model, seed=g.TEST_SEED, n=g.QUICK_CASES, workers=1, progress=False, figure=False)
        summary_file.write_bytes(pickle.dumps(summary))

    return pickle.loads(shared.build(run_folder / "generalization-small.pickle", make).read_bytes()), out


STALE = ("fig2/metrics.json", "future/centroid/metrics.json")
"""Files of an earlier run in ``quick``'s folder before it runs: its run replaces each (a rerun of ``mmbc
reproduce`` into the same folder)."""


@pytest.fixture(scope="session")
def quick(small, run_folder, kernel_library):
    """``mmbc reproduce --quick --out FOLDER``, run once per test run by the first worker that asks (the CLI in
    that process, from the run folder): ``(exit code, standard output, standard error, FOLDER)``.

    Its generalization study resumes the small draw's cases (``small`` runs them); the sweeps' worker processes
    find the session's kernel build.  Standard error is not a terminal.  FOLDER first holds what an earlier run
    leaves and a rerun replaces (:data:`STALE`).  Read-only, as ``small``."""
    from mmbc_casadi.cli import main

    folder = run_folder / "reproduce-quick"

    def make(record):
        shutil.rmtree(folder, ignore_errors=True)  # what a failed attempt left
        shutil.copytree(small[1] / "cases", folder / "generalization" / "cases")
        for name in STALE:  # as an earlier run into the same folder leaves them
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_text("{}")
        out, err, here = io.StringIO(), io.StringIO(), os.getcwd()
        os.chdir(run_folder)
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(["reproduce", "--quick", "--out", str(folder)])
        finally:
            os.chdir(here)
        record.write_text(json.dumps({"code": code, "out": out.getvalue(), "err": err.getvalue()}))

    rec = json.loads(shared.build(run_folder / "reproduce-quick.json", make).read_text())
    return rec["code"], rec["out"], rec["err"], folder
