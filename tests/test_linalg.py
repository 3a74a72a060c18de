"""The compiled linear algebra of a tick (upright.linalg, upright.jit) against numpy's."""

from __future__ import annotations

import numpy as np

from upright.jit import matvec, tmatvec
from upright.linalg import cholesky, cholesky_solve, gram


def test_cholesky_and_its_solve_match_numpy_on_random_positive_definite_matrices() -> None:
    rng = np.random.default_rng(3)
    for n in (1, 3, 6, 18, 28):
        a = rng.normal(size=(n, n + 4))
        g = a @ a.T + 1e-3 * np.eye(n)
        positive, low = cholesky(g)
        assert positive
        np.testing.assert_allclose(low, np.linalg.cholesky(g), atol=1e-12 * np.abs(g).max())
        b = rng.normal(size=(n, 2))
        np.testing.assert_allclose(cholesky_solve(low, b), np.linalg.solve(g, b), rtol=1e-8, atol=1e-10)


def test_cholesky_reports_a_matrix_that_is_not_positive_definite() -> None:
    assert not cholesky(-np.eye(4))[0]
    assert not cholesky(np.diag([1.0, np.nan, 1.0]))[0]
    indefinite = np.diag([2.0, 1.0, -1e-9])
    assert not cholesky(indefinite)[0]


def test_gram_and_products_match_numpy() -> None:
    rng = np.random.default_rng(5)
    a = rng.normal(size=(7, 11))
    np.testing.assert_allclose(np.tril(gram(a, True)), np.tril(a @ a.T), atol=1e-12)
    np.testing.assert_allclose(np.tril(gram(a, False)), np.tril(a.T @ a), atol=1e-12)
    x, y = rng.normal(size=11), rng.normal(size=7)
    np.testing.assert_allclose(matvec(a, x), a @ x, atol=1e-12)
    np.testing.assert_allclose(tmatvec(a, y), a.T @ y, atol=1e-12)
