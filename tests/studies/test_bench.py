"""`mmbc bench`'s C closed-loop example: the loop in C alone against the Python loop."""

from __future__ import annotations

import pytest
from helpers.cold import FAST_CFLAGS

import mmbc_casadi


@pytest.mark.cold
def test_c_closed_loop_example_equals_python(model, monkeypatch):
    """codegen/closed_loop_example.c runs the loop in C alone; it must agree with the Python loop.

    `mmbc bench` builds the example from the generated C into one program, not against the
    kernel library, so it cannot share the session's build; it is built at FAST_CFLAGS.
    """
    from mmbc_casadi.studies import bench

    monkeypatch.setenv("MMBC_CFLAGS", FAST_CFLAGS)
    out = bench.run_c_example(model)
    m = mmbc_casadi.simulate(bench.example_scenario(), model=model).metrics()["controllers"]["mmbc"]
    assert out["payload_estimate_final"] == pytest.approx(m["payload_estimate_kg"]["final"], abs=1e-9)
    assert out["rms_e2_deg"] == pytest.approx(m["joints"][1]["rms_error_deg"], abs=1e-9)
    assert out["lock_time_s"] == pytest.approx(m["payload_estimate_kg"]["lock_time_s"], abs=1e-12)
