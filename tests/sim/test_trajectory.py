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


def test_sampled_quintic_is_reproduced_between_samples():
    """from_arrays with the exact derivatives interpolates by quintic Hermite: a quintic move comes back exactly."""
    move = Trajectory.rest_to_rest(START, END, 1.5)
    t = np.linspace(0.0, 1.5, 16)
    sampled = Trajectory.from_arrays(t, *move.table(t))
    fine = np.linspace(0.0, 2.0, 401)  # past the end: both hold the end pose
    for a, b, tol in zip(sampled.table(fine), move.table(fine), (1e-13, 1e-11, 1e-9)):  # rad, rad/s, rad/s^2
        np.testing.assert_allclose(a, b, rtol=0, atol=tol)
    assert sampled.ends_at_rest and sampled.duration == 1.5 and sampled.n == 3


def test_positions_alone_get_spline_derivatives():
    """q only: a natural cubic spline gives the derivatives, close to the true ones for dense samples."""
    move = Trajectory.rest_to_rest(START, END, 1.5)
    t = np.linspace(0.0, 1.5, 301)
    sampled = Trajectory.from_arrays(t, move.table(t)[0])
    mid = np.linspace(0.2, 1.3, 57)
    q, qd, qdd = sampled.table(mid)
    q0, qd0, qdd0 = move.table(mid)
    np.testing.assert_allclose(q, q0, atol=1e-7)
    np.testing.assert_allclose(qd, qd0, atol=1e-4)
    np.testing.assert_allclose(qdd, qdd0, atol=1e-2)


def test_via_points_pass_through_and_are_twice_differentiable():
    times = np.array([0.0, 0.6, 1.1, 2.0])
    poses = np.radians([[0.0, -135.0, 135.0], [40.0, -110.0, 100.0], [60.0, -120.0, 80.0], [90.0, -90.0, 45.0]])
    via = Trajectory.via_points(times, poses)
    q, qd, qdd = via.table(times)
    np.testing.assert_allclose(q, poses, atol=1e-12)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(qdd[[0, -1]], 0.0, atol=1e-12)
    h = 1e-7
    for knot in times[1:-1]:  # continuous position, velocity and acceleration across each interior pose
        left, right = via.table(np.array([knot - h])), via.table(np.array([knot + h]))
        for a, b, tol in zip(left, right, (1e-6, 1e-5, 1e-4)):
            np.testing.assert_allclose(a, b, atol=tol)
    t = np.linspace(0.05, 1.95, 39)
    _q1, qd1, qdd1 = via.table(t)
    np.testing.assert_allclose(qd1, (via.table(t + h)[0] - via.table(t - h)[0]) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(qdd1, (via.table(t + h)[1] - via.table(t - h)[1]) / (2 * h), atol=1e-5)


def test_a_csv_file_is_read_in_degrees(tmp_path):
    move = Trajectory.rest_to_rest(START, END, 1.5)
    t = np.linspace(0.0, 1.5, 31)
    q, qd, _ = move.table(t)
    rows = ["t_s,q1_deg,q2_deg,q3_deg,qd1_deg_s,qd2_deg_s,qd3_deg_s"]
    rows += [",".join(repr(float(v)) for v in (ti, *np.degrees(qi), *np.degrees(vi))) for ti, qi, vi in zip(t, q, qd)]
    (tmp_path / "move.csv").write_text("\n".join(rows) + "\n")
    read = Trajectory.from_csv(tmp_path / "move.csv")
    np.testing.assert_allclose(read.q, q, atol=1e-12)
    np.testing.assert_allclose(read.qd, qd, atol=1e-12)
    assert read.qdd.shape == q.shape  # from a spline of the velocities


@pytest.mark.parametrize(("text", "message"), [
    ("t_s,q1_deg\n0,0\n0.1,x\n", r"move\.csv: row 3, column q1_deg: not a number: 'x'"),
    ("t_s,q1_deg,speed\n0,0,1\n", r"move\.csv: column 'speed': unknown"),
    ("t_s,q1_deg\n0,0\n0.1\n", r"move\.csv: row 3: has 1 values, the header 2"),
    ("t_s,q1_deg\n0.1,0\n0.2,1\n", r"move\.csv: trajectory\.t: must start at 0 s, got 0\.1"),
    ("t_s,q1_deg\n0,0\n0,1\n", r"move\.csv: trajectory\.t: must increase: sample 1 at 0 s follows 0 s"),
    ("t_s,q1_deg\n0,0\n0.1,nan\n", r"move\.csv: row 3, column q1_deg: not finite"),
    ("", r"move\.csv: empty"),
])
def test_bad_csv_files_are_named(tmp_path, text, message):
    from mmbc_casadi.errors import ValidationError

    (tmp_path / "move.csv").write_text(text)
    with pytest.raises(ValidationError, match=message):
        Trajectory.from_csv(tmp_path / "move.csv")


def test_bad_arrays_are_named():
    from mmbc_casadi.errors import ValidationError

    with pytest.raises(ValidationError, match=r"^trajectory\.q: expected shape 3 x n, got \(2, 3\)"):
        Trajectory.from_arrays([0.0, 1.0, 2.0], np.zeros((2, 3)))
    with pytest.raises(ValidationError, match=r"^trajectory\.t: expected 2 to"):
        Trajectory.from_arrays([0.0], np.zeros((1, 3)))
