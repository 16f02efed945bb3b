from __future__ import annotations

import numpy as np
import pytest

from mmbc_casadi.sim.trajectory import PROFILES, Trajectory

START, END = np.radians([0.0, -135.0, 135.0]), np.radians([90.0, -90.0, 45.0])


@pytest.mark.parametrize("profile", PROFILES)
def test_rest_to_rest_and_derivatives(profile):
    tr = Trajectory.rest_to_rest(START, END, 1.5, profile)
    q0, v0, _ = tr.sample(0.0)
    q1, v1, _ = tr.sample(1.5)
    np.testing.assert_allclose(q0, START)
    np.testing.assert_allclose(q1, END)
    np.testing.assert_allclose(v0, 0.0)
    np.testing.assert_allclose(v1, 0.0)
    h = 1e-6
    for t in np.linspace(0.05, 1.45, 15):
        _, v, a = tr.sample(t)
        np.testing.assert_allclose(v, (tr.sample(t + h)[0] - tr.sample(t - h)[0]) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(a, (tr.sample(t + h)[1] - tr.sample(t - h)[1]) / (2 * h), atol=1e-5)


def test_quintic_peaks_match_the_reference():
    """shared/reference/puma560.md: peak speeds 1.96/0.98/1.96 rad/s, accelerations 4.03/2.01/4.03."""
    tr = Trajectory.rest_to_rest(START, END, 1.5)
    _, v, a = tr.table(np.linspace(0, 1.5, 3001))
    np.testing.assert_allclose(np.abs(v).max(axis=0), [1.96, 0.98, 1.96], atol=0.01)
    np.testing.assert_allclose(np.abs(a).max(axis=0), [4.03, 2.01, 4.03], atol=0.01)
    np.testing.assert_allclose(tr.sample(1.5)[2], 0.0, atol=1e-12)
