"""Dense linear algebra on small symmetric matrices, as SX expressions unrolled entry by entry.

CasADi's ``solve`` on a symbolic matrix unrolls a QR factorisation (square roots of column norms,
Householder-like updates), and ``det`` expands the matrix.  The mass matrix and the innovation
covariances of the filters are symmetric positive definite, so a Cholesky factor gives the solve,
the inverse and the log-determinant with fewer operations (n = 7: 1,736 instructions against 2,919
for a solve with 14 right-hand sides), and :func:`symmetric` forms a symmetric product once per
pair of entries.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca


def symmetric(m: int, entry: Callable[[int, int], ca.SX]) -> ca.SX:
    """The symmetric ``m`` x ``m`` matrix whose entry (i, j), i <= j, is ``entry(i, j)``, each computed once."""
    rows: list[list] = [[None] * m for _ in range(m)]
    for i in range(m):
        for j in range(i, m):
            rows[i][j] = rows[j][i] = entry(i, j)
    return ca.vertcat(*[ca.horzcat(*row) for row in rows])


def cholesky(a: ca.SX) -> list[list[ca.SX]]:
    """The lower factor L of a symmetric positive definite ``a`` = L L', as rows (entries above the diagonal
    are not used).  Only the lower triangle of ``a`` is read."""
    n = a.shape[0]
    low: list[list] = [[None] * n for _ in range(n)]
    for j in range(n):
        low[j][j] = ca.sqrt(a[j, j] - sum(low[j][k] ** 2 for k in range(j)))
        for i in range(j + 1, n):
            low[i][j] = (a[i, j] - sum(low[i][k] * low[j][k] for k in range(j))) / low[j][j]
    return low


def forward_solve(low: list[list[ca.SX]], b: ca.SX) -> ca.SX:
    """y with L y = ``b`` (any number of columns), by forward substitution."""
    n = len(low)
    cols = []
    for c in range(b.shape[1]):
        y: list = [None] * n
        for i in range(n):
            y[i] = (b[i, c] - sum(low[i][k] * y[k] for k in range(i))) / low[i][i]
        cols.append(ca.vertcat(*y))
    return ca.horzcat(*cols)


def backward_solve(low: list[list[ca.SX]], y: ca.SX) -> ca.SX:
    """x with L' x = ``y`` (any number of columns), by back substitution."""
    n = len(low)
    cols = []
    for c in range(y.shape[1]):
        x: list = [None] * n
        for i in reversed(range(n)):
            x[i] = (y[i, c] - sum(low[k][i] * x[k] for k in range(i + 1, n))) / low[i][i]
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)


def cholesky_solve(low: list[list[ca.SX]], b: ca.SX) -> ca.SX:
    """x with L L' x = ``b`` (any number of columns), by forward and back substitution."""
    return backward_solve(low, forward_solve(low, b))


def factor_matrix(low: list[list[ca.SX]]) -> ca.SX:
    """The factor as a matrix (zeros above the diagonal), to pass between Functions."""
    n = len(low)
    return ca.vertcat(*[ca.horzcat(*[low[i][j] if j <= i else ca.SX(0.0) for j in range(n)]) for i in range(n)])


def factor_rows(matrix: ca.SX) -> list[list[ca.SX]]:
    """The rows of a factor passed as a matrix (:func:`factor_matrix`), as :func:`cholesky` gives them."""
    n = matrix.shape[0]
    return [[matrix[i, j] for j in range(i + 1)] + [None] * (n - i - 1) for i in range(n)]


def cholesky_inverse(low: list[list[ca.SX]]) -> ca.SX:
    """(L L')^-1 = L^-T L^-1, symmetric: L^-1 by forward substitution, then each upper-triangle entry once."""
    n = len(low)
    inv: list[list] = [[None] * n for _ in range(n)]  # L^-1, lower triangular
    for j in range(n):
        inv[j][j] = 1 / low[j][j]
        for i in range(j + 1, n):
            inv[i][j] = -sum(low[i][k] * inv[k][j] for k in range(j, i)) / low[i][i]
    return symmetric(n, lambda i, j: sum(inv[k][i] * inv[k][j] for k in range(max(i, j), n)))


def cholesky_log_det(low: list[list[ca.SX]]) -> ca.SX:
    """log det(L L') = 2 sum log L_ii."""
    return 2 * sum(ca.log(low[i][i]) for i in range(len(low)))
