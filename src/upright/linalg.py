"""Small dense linear algebra of a tick, compiled (`upright.jit`): Cholesky factorization and solves.

LAPACK through scipy costs 3-5 us a call on the 6 x 6 to 34 x 34 systems of a tick (the wrapper's checks and
copies), several times the arithmetic; these kernels do the same arithmetic (the outer-product-free
Cholesky-Banachiewicz order) without it. ``cholesky`` reports a matrix that is not positive definite instead of
raising: the damped least squares of `upright.control.damped_least_squares` use that as their test.
"""

from __future__ import annotations

import math

import numpy as np

from upright.jit import kernel


@kernel
def cholesky(a: np.ndarray) -> tuple[bool, np.ndarray]:
    """``(True, L)`` with ``L L^T = a``, L lower triangular, for a symmetric positive definite ``a`` (its lower
    triangle is read); ``(False, ...)`` as soon as a pivot is not positive."""
    n = a.shape[0]
    low = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= low[i, k] * low[j, k]
            if i == j:
                if not s > 0.0:  # also NaN
                    return False, low
                low[i, i] = math.sqrt(s)
            else:
                low[i, j] = s / low[j, j]
    return True, low


@kernel
def cholesky_solve(low: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``X`` with ``L L^T X = b`` for the factor of `cholesky` and the columns of ``b`` (n x k)."""
    n, k = b.shape
    x = np.empty((n, k))
    for c in range(k):
        for i in range(n):  # L y = b
            s = b[i, c]
            for j in range(i):
                s -= low[i, j] * x[j, c]
            x[i, c] = s / low[i, i]
        for i in range(n - 1, -1, -1):  # L^T x = y
            s = x[i, c]
            for j in range(i + 1, n):
                s -= low[j, i] * x[j, c]
            x[i, c] = s / low[i, i]
    return x


@kernel
def gram(a: np.ndarray, wide: bool) -> np.ndarray:
    """``a a^T`` when ``wide``, else ``a^T a`` (BLAS; `cholesky` reads its lower triangle only)."""
    return a.dot(np.ascontiguousarray(a.T)) if wide else np.ascontiguousarray(a.T).dot(a)
