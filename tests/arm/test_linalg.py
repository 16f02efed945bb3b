"""The unrolled Cholesky helpers against numpy and hand-computed cases."""

from __future__ import annotations

import casadi as ca
import numpy as np

from mmbc_casadi.arm.linalg import cholesky, cholesky_inverse, cholesky_log_det, cholesky_solve, symmetric


def _function(n: int, cols: int) -> ca.Function:
    a, b = ca.SX.sym("a", n, n), ca.SX.sym("b", n, cols)
    low = cholesky(a)
    factor = ca.vertcat(*[ca.horzcat(*[low[i][j] if j <= i else 0 for j in range(n)]) for i in range(n)])
    return ca.Function("f", [a, b], [factor, cholesky_solve(low, b), cholesky_log_det(low)])


def test_cholesky_solve_and_log_det_equal_numpy():
    rng = np.random.default_rng(0)
    for n in (1, 3, 7):
        g = rng.normal(size=(n, n))
        a = g @ g.T + n * np.eye(n)
        b = rng.normal(size=(n, 4))
        factor, x, log_det = (np.array(v) for v in _function(n, 4)(a, b))
        np.testing.assert_allclose(factor, np.linalg.cholesky(a), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-10)
        np.testing.assert_allclose(log_det.item(), np.linalg.slogdet(a)[1], rtol=1e-12)


def test_cholesky_inverse_equals_numpy_and_is_exactly_symmetric():
    a = ca.SX.sym("a", 7, 7)
    f = ca.Function("inv", [a], [cholesky_inverse(cholesky(a))])
    rng = np.random.default_rng(1)
    for n in (1, 3, 7):
        g = rng.normal(size=(n, n))
        m = g @ g.T + 0.1 * np.eye(n)
        padded = np.eye(7)
        padded[:n, :n] = m
        inv = np.array(f(padded))[:n, :n]
        np.testing.assert_allclose(inv, np.linalg.inv(m), rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(inv, inv.T)
    np.testing.assert_allclose(np.array(f(np.diag([4.0, 2.0, 1.0, 1.0, 1.0, 1.0, 0.5]))).diagonal(),
                               [0.25, 0.5, 1.0, 1.0, 1.0, 1.0, 2.0], rtol=1e-15)


def test_cholesky_of_a_hand_computed_matrix():
    """[[4, 2], [2, 5]] = L L' with L = [[2, 0], [1, 2]]; log det = log 16."""
    a, b = np.array([[4.0, 2.0], [2.0, 5.0]]), np.array([8.0, 9.0])
    factor, x, log_det = (np.array(v) for v in _function(2, 1)(a, b))
    np.testing.assert_array_equal(factor, [[2.0, 0.0], [1.0, 2.0]])
    np.testing.assert_allclose(x.ravel(), [1.375, 1.25], rtol=1e-15)
    assert abs(log_det.item() - np.log(16.0)) < 1e-15
    a_sym = ca.SX.sym("a", 2, 2)
    inv = ca.Function("inv", [a_sym], [cholesky_inverse(cholesky(a_sym))])  # inverse: [[5, -2], [-2, 4]] / 16
    np.testing.assert_allclose(np.array(inv(a)), np.array([[5.0, -2.0], [-2.0, 4.0]]) / 16.0, rtol=1e-15)


def test_symmetric_computes_each_pair_once():
    calls = []
    m = symmetric(3, lambda i, j: calls.append((i, j)) or ca.SX(10 * i + j))
    assert calls == [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
    np.testing.assert_array_equal(np.array(ca.DM(m)), [[0, 1, 2], [1, 11, 12], [2, 12, 22]])
