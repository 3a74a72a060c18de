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
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

THRESHOLD = 0.004
"""Singular values below this are damped (the units of the matrix; (3)'s is in m/rad and 1)."""
DAMPING = THRESHOLD
"""lambda at a zero singular value."""


def damped_lstsq(a: np.ndarray, b: np.ndarray, threshold: float = THRESHOLD, damping: float = DAMPING) -> np.ndarray:
    """The x of the module docstring for ``a x ~ b``; ``b`` may have several columns."""
    if threshold <= 0.0 or damping <= 0.0:
        raise ValueError("threshold and damping must be > 0")
    try:
        u, s, vt = np.linalg.svd(a, full_matrices=False)
    except np.linalg.LinAlgError:
        # LAPACK's divide-and-conquer (gesdd, numpy's) can fail to converge on a finite matrix (met once in a
        # 28 x 28 CAM map of a randomized wall trial); the QR iteration (gesvd) is slower and converges.
        u, s, vt = scipy.linalg.svd(a, full_matrices=False, lapack_driver="gesvd")
    lam2 = np.where(s < threshold, damping**2 * (1.0 - (s / threshold) ** 2), 0.0)
    gain = s / (s**2 + lam2)
    ub = u.T @ b
    return vt.T @ (gain[:, None] * ub if ub.ndim == 2 else gain * ub)
