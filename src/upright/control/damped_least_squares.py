"""Least squares that stays bounded near a singularity (Nakamura's singularity-robust inverse, damping only the
small singular values).

``x = V diag(s_i / (s_i^2 + lambda_i^2)) U^T b`` with ``A = U diag(s) V^T`` and

    lambda_i^2 = damping^2 (1 - (s_i / threshold)^2)   for s_i < threshold,   0 otherwise.

Above ``threshold`` this is the minimum-norm least-squares solution (``numpy.linalg.lstsq``). Below it the gain
``s / (s^2 + lambda^2)`` goes continuously to 0 instead of growing as ``1 / s``; with ``damping = threshold``
(the default) it is ``s / threshold^2`` there, linear from 0 to the ``1 / threshold`` of the boundary.

A stretched leg is such a case: at a straight knee (Talos' knee limit, 0 rad) the foot can no longer move along the
leg, and the exact solution of (3) turns a small vertical CoM command into an unbounded knee rate (measured on
Talos: the smallest singular value of (3)'s matrix is >= 0.028 while the knees are bent by 0.23 rad or more, 0.009
at 0.077 rad, 0.001 at 0; a standing Talos whose knees straightened got a 65 kN CoM force command and fell).

The threshold, 0.004, damps only the last few hundredths of a radian before a straight knee. It must stay below
the smallest nonzero singular value of a sitting robot's closed chains (feet, thighs and hands in contact: 0.005
to 0.0065 through the chair's push, measured): with 0.01 those directions were damped as well and the chair's
push fell from 204 N to 145 N.

Cost. An SVD of (3)'s 28 x 28 matrix takes ~85 us; most ticks have no singular value below the threshold, where
the formula is the exact minimum-norm least-squares solution. So `damped_lstsq` first tries a Cholesky
factorization of the smaller Gram matrix ``G`` (``A A^T`` or ``A^T A``) shifted by ``threshold^2``: it exists iff
every singular value exceeds ``threshold`` (the eigenvalues of ``G`` are the ``s_i^2``), and then
``x = A^T G^{-1} b`` (or ``G^{-1} A^T b``) is the same solution (to rounding, ~1e-11 of the largest entry for
a condition number of 750, as the tests check against the SVD; Talos's matrices stay below 100) for ~15 us
(the Gram matrix and the two Cholesky factorizations, compiled: `upright.linalg`). Otherwise it takes the SVD.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from upright.jit import kernel
from upright.linalg import cholesky, cholesky_solve, gram

THRESHOLD = 0.004
"""Singular values below this are damped (the units of the matrix; (3)'s is in m/rad and 1)."""
DAMPING = THRESHOLD
"""lambda at a zero singular value."""


def damped_lstsq(a: np.ndarray, b: np.ndarray, threshold: float = THRESHOLD, damping: float = DAMPING) -> np.ndarray:
    """The x of the module docstring for ``a x ~ b``; ``b`` may have several columns."""
    return DampedLeastSquares(a, threshold, damping).solve(b)


class DampedLeastSquares:
    """`damped_lstsq` for one matrix ``a``, factored once for any number of right-hand sides."""

    def __init__(self, a: np.ndarray, threshold: float = THRESHOLD, damping: float = DAMPING) -> None:
        if threshold <= 0.0 or damping <= 0.0:
            raise ValueError("threshold and damping must be > 0")
        self.a = np.ascontiguousarray(a, dtype=float)
        self._wide = a.shape[0] <= a.shape[1]
        exact, factor = _exact_factor(self.a, self._wide, threshold * threshold)
        self._factor: np.ndarray | None = factor if exact else None
        self._svd = None if exact else _damped_svd(self.a, threshold, damping)

    @property
    def exact(self) -> bool:
        """True when no singular value is below the threshold (no damping acts)."""
        return self._factor is not None

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``X b``, X the damped pseudo-inverse of ``a``: x for the right-hand side ``b`` (a vector or columns)."""
        if self._factor is None:
            assert self._svd is not None  # one of the two is set
            vt_t, gain, u_t = self._svd
            ub = u_t @ b
            return vt_t @ (gain[:, None] * ub if ub.ndim == 2 else gain * ub)
        columns = np.ascontiguousarray(b, dtype=float)
        x = _exact_solve(self.a, self._factor, columns if columns.ndim == 2 else columns[:, None], self._wide)
        return x if columns.ndim == 2 else x[:, 0]

    def left_solve(self, c: np.ndarray) -> np.ndarray:
        """``c X`` (rows of ``c`` times the damped pseudo-inverse): for a few rows ``c`` cheaper than ``X``
        itself, as ``c X b`` is needed for many columns b."""
        if self._factor is None:
            assert self._svd is not None  # one of the two is set
            vt_t, gain, u_t = self._svd
            return ((c @ vt_t) * gain) @ u_t
        return _exact_left_solve(self.a, self._factor, np.ascontiguousarray(c, dtype=float), self._wide)


@kernel
def _exact_factor(a: np.ndarray, wide: bool, shift: float) -> tuple[bool, np.ndarray]:
    """The Cholesky factor of the smaller Gram matrix G of ``a`` when G - shift I is positive definite (every
    singular value above the threshold, the module docstring), else (False, ...)."""
    g = gram(a, wide)
    shifted = g.copy()
    for i in range(g.shape[0]):
        shifted[i, i] -= shift
    above, _ = cholesky(shifted)
    if not above:
        return False, g
    return cholesky(g)


@kernel
def _exact_solve(a: np.ndarray, low: np.ndarray, b: np.ndarray, wide: bool) -> np.ndarray:
    """``X b`` with X = a^T G^-1 (wide) or G^-1 a^T (tall), G = L L^T."""
    if wide:
        return np.ascontiguousarray(a.T).dot(cholesky_solve(low, b))
    return cholesky_solve(low, np.ascontiguousarray(a.T).dot(b))


@kernel
def _exact_left_solve(a: np.ndarray, low: np.ndarray, c: np.ndarray, wide: bool) -> np.ndarray:
    """``c X``: (G^-1 a c^T)^T (wide) or (G^-1 c^T)^T a^T (tall)."""
    if wide:
        return np.ascontiguousarray(cholesky_solve(low, a.dot(np.ascontiguousarray(c.T))).T)
    return np.ascontiguousarray(cholesky_solve(low, np.ascontiguousarray(c.T)).T).dot(np.ascontiguousarray(a.T))


def svd_damped_lstsq(
    a: np.ndarray, b: np.ndarray, threshold: float = THRESHOLD, damping: float = DAMPING
) -> np.ndarray:
    """`damped_lstsq` by the SVD, whatever the singular values."""
    vt_t, gain, u_t = _damped_svd(a, threshold, damping)
    ub = u_t @ b
    return vt_t @ (gain[:, None] * ub if ub.ndim == 2 else gain * ub)


def _damped_svd(a: np.ndarray, threshold: float, damping: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(V, gains, U^T)`` of the module docstring's formula."""
    if threshold <= 0.0 or damping <= 0.0:
        raise ValueError("threshold and damping must be > 0")
    try:
        u, s, vt = np.linalg.svd(a, full_matrices=False)
    except np.linalg.LinAlgError:
        # LAPACK's divide-and-conquer (gesdd, numpy's) can fail to converge on a finite matrix (met once in a
        # 28 x 28 CAM map of a randomized wall trial); the QR iteration (gesvd) is slower and converges.
        u, s, vt = scipy.linalg.svd(a, full_matrices=False, lapack_driver="gesvd")
    lam2 = np.where(s < threshold, damping**2 * (1.0 - (s / threshold) ** 2), 0.0)
    return vt.T, s / (s**2 + lam2), u.T
