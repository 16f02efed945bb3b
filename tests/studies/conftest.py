"""Fixtures of the studies' tests."""

from __future__ import annotations

import pickle

import pytest
from helpers import shared

from mmbc_casadi.studies import generalization as g


@pytest.fixture(scope="session")
def small(model, run_folder):
    """The small draw's run and its folder: the generalization study's draw at ``--quick`` (``QUICK_CASES``
    scenarios of seed ``TEST_SEED``), made once per test run by the first worker that asks (seconds of CPU).

    Read-only: a test that writes into the study's folder copies it first."""
    out = run_folder / "generalization-small"

    def make(summary_file):
        summary = g.run(out, model, seed=g.TEST_SEED, n=g.QUICK_CASES, workers=1, progress=False)
        summary_file.write_bytes(pickle.dumps(summary))

    return pickle.loads(shared.build(run_folder / "generalization-small.pickle", make).read_bytes()), out
