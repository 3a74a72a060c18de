"""The singularity-robust least squares against numpy's exact one and its closed form."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from upright.control.damped_least_squares import THRESHOLD, damped_lstsq, svd_damped_lstsq


def test_equals_the_exact_least_squares_when_well_conditioned() -> None:
    rng = np.random.default_rng(0)
    for rows, cols in ((30, 32), (40, 32), (12, 12)):
        a = rng.normal(size=(rows, cols))
        b = rng.normal(size=(rows, 2))
        assert np.linalg.svd(a, compute_uv=False).min() > 0.01
        np.testing.assert_allclose(damped_lstsq(a, b), np.linalg.lstsq(a, b, rcond=None)[0], atol=1e-10)
        np.testing.assert_allclose(damped_lstsq(a, b[:, 0]), np.linalg.lstsq(a, b[:, 0], rcond=None)[0], atol=1e-10)


def test_gain_along_a_small_singular_value_is_the_closed_form_and_bounded() -> None:
    """In the singular basis the gain is s / (s^2 + lambda^2) with lambda^2 = d^2 (1 - (s/t)^2): continuous at
    s = t, linear (s / t^2) below it for d = t, zero at s = 0 (where the exact inverse is unbounded)."""
    rng = np.random.default_rng(1)
    u, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    v, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    t, d = 0.01, 0.01
    gains = []
    for small in np.linspace(0.0, 0.02, 201):
        s = np.array([2.0, 1.0, 0.5, small])
        a = u[:, :4] @ np.diag(s) @ v.T
        x = damped_lstsq(a, u[:, 3], t, d)  # b along the small singular direction
        gain = float(v[:, 3] @ x)
        lam2 = d**2 * (1 - (small / t) ** 2) if small < t else 0.0
        expected = small / (small**2 + lam2) if small > 0 else 0.0
        assert gain == pytest.approx(expected, abs=1e-9)
        assert np.linalg.norm(x - gain * v[:, 3]) < 1e-9  # nothing leaks into the other directions
        gains.append(gain)
    small = np.linspace(0.0, 0.02, 201)
    np.testing.assert_allclose(gains[:100], small[:100] / t**2, atol=1e-9)
    assert gains[50] == pytest.approx(50.0)  # the exact inverse: 200
    assert max(np.abs(np.diff(gains))) < 1.0 + 1e-6  # continuous: steps of 1e-4 in s, no jump at s = t (gain 100)


def test_the_cholesky_path_equals_the_svd_on_both_sides_of_the_threshold() -> None:
    """Wide, square and tall matrices with the smallest singular value just above and just below the threshold:
    the fast path (a Cholesky factorization, taken only above it) and the SVD give the same x."""
    rng = np.random.default_rng(2)
    for rows, cols in ((20, 28), (28, 28), (34, 28)):
        k = min(rows, cols)
        u, _ = np.linalg.qr(rng.normal(size=(rows, k)))
        v, _ = np.linalg.qr(rng.normal(size=(cols, k)))
        b = rng.normal(size=(rows, 3))
        for smallest in (1.2 * THRESHOLD, 1.01 * THRESHOLD, 0.99 * THRESHOLD, 0.5 * THRESHOLD, 0.0):
            s = np.geomspace(3.0, max(smallest, 1e-3), k)
            s[-1] = smallest
            a = u @ np.diag(s) @ v.T
            exact = svd_damped_lstsq(a, b)
            np.testing.assert_allclose(damped_lstsq(a, b), exact, atol=1e-11 * np.abs(exact).max())


def test_rejects_a_zero_threshold() -> None:
    with pytest.raises(ValueError, match="> 0"):
        damped_lstsq(np.eye(2), np.ones(2), threshold=0.0)


def test_a_matrix_numpy_cannot_decompose_gets_a_bounded_solution(monkeypatch: pytest.MonkeyPatch) -> None:
    """A 28 x 28 matrix of the CAM optimizer's map (8), captured from a randomized wall trial, on which numpy's
    SVD (LAPACK gesdd) did not converge (on an Intel machine; on an AMD EPYC one it converges, so the failure is
    also forced here): the damped solution still comes (by gesvd) and solves the system as the pseudo-inverse
    does above the threshold."""
    data = np.load(Path(__file__).parent / "data" / "svd_gesdd_does_not_converge.npz")
    a, b = data["a"], data["b"]
    gesdd = np.linalg.svd

    def failing(m: np.ndarray, *args: object, **kwargs: object) -> object:
        if m.shape == a.shape and np.array_equal(m, a):
            raise np.linalg.LinAlgError("SVD did not converge")
        return gesdd(m, *args, **kwargs)

    monkeypatch.setattr(np.linalg, "svd", failing)
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.svd(a, full_matrices=False)
    x = svd_damped_lstsq(a, b)
    assert np.all(np.isfinite(x))
    np.testing.assert_allclose(damped_lstsq(a, b), x, atol=1e-9)
    u, s, vt = scipy.linalg.svd(a, full_matrices=False, lapack_driver="gesvd")
    kept = s >= THRESHOLD
    np.testing.assert_allclose(u[:, kept].T @ (a @ x), u[:, kept].T @ b, atol=1e-9)


def test_left_solve_is_the_rows_times_the_damped_inverse() -> None:
    """``c X`` from `left_solve` against ``c (X b)`` from `solve` for the columns of the identity, on wide,
    square and tall matrices, with and without a singular value below the threshold (both paths)."""
    from upright.control.damped_least_squares import DampedLeastSquares

    rng = np.random.default_rng(3)
    for rows, cols in ((20, 28), (28, 28), (34, 28)):
        for smallest in (0.5, 0.5 * THRESHOLD):
            a = rng.normal(size=(rows, cols))
            u, s, vt = np.linalg.svd(a, full_matrices=False)
            s[-1] = smallest
            a = u @ np.diag(s) @ vt
            solver = DampedLeastSquares(a)
            assert solver.exact == (smallest > THRESHOLD)
            c = rng.normal(size=(3, cols))
            x = solver.solve(np.eye(rows))
            np.testing.assert_allclose(solver.left_solve(c), c @ x, atol=1e-11 * np.abs(c @ x).max())
            np.testing.assert_allclose(x, svd_damped_lstsq(a, np.eye(rows)), atol=1e-11 * np.abs(x).max())
