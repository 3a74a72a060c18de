"""The matrix of the commanded motion (3), factored once per tick for every controller that solves with it.

(3) asks for the joint rates that keep the contacts still while the CoM and the base move as commanded and the
free joints follow their references: ``[J'; S_f] qdot = [-Ad v_c; qdot_f]``, solved by damped least squares
(`damped_least_squares`). The WBC solves it for the commanded velocity and acceleration, the CAM optimizer for
its map of task velocities to joint rates (8); in a rising tick both have the same matrix, whose factorization
is the most expensive step of the tick, so it is memoized on the tick's `ModelTerms`.
"""

from __future__ import annotations

import numpy as np

from upright.control.damped_least_squares import DampedLeastSquares
from upright.jit import kernel
from upright.model import ModelTerms, from_centroidal


def motion_solver(
    terms: ModelTerms, contacts: tuple[str, ...], free: np.ndarray, base_rotation: bool = False
) -> DampedLeastSquares:
    """The factored ``[J'_contacts; S_free]`` (columns ``qdot``), or with ``base_rotation`` the matrix on
    ``(omega_b, qdot)``, ``[[Ad_contacts[:, 3:6], J'_contacts], [0, S_free]]`` (the base orientation left free)."""
    key = ("motion", contacts, free.tobytes(), base_rotation)
    return terms.memo(key, lambda: DampedLeastSquares(motion_matrix(terms, contacts, free, base_rotation)))


def motion_matrix(terms: ModelTerms, contacts: tuple[str, ...], free: np.ndarray, base_rotation: bool) -> np.ndarray:
    """The matrix of `motion_solver`."""
    stack, rows = terms.contact_stack, terms.contact_rows(contacts)
    return _motion_matrix(stack.joint_jacobian[rows], stack.adjoint[rows], free, base_rotation)


@kernel
def _motion_matrix(jprime: np.ndarray, adjoint: np.ndarray, free: np.ndarray, base_rotation: bool) -> np.ndarray:
    """``[J'; S_free]``, or ``[[Ad[:, 3:6], J'], [0, S_free]]`` with ``base_rotation``."""
    k0 = 3 if base_rotation else 0
    n_rows, n = jprime.shape
    mat = np.zeros((n_rows + free.shape[0], k0 + n))
    for i in range(n_rows):
        for j in range(k0):
            mat[i, j] = adjoint[i, 3 + j]
        for j in range(n):
            mat[i, k0 + j] = jprime[i, j]
    for k in range(free.shape[0]):
        mat[n_rows + k, k0 + free[k]] = 1.0
    return mat


@kernel
def motion_rhs(
    adjoint: np.ndarray,
    com_velocity: np.ndarray,
    omega: np.ndarray,
    com_acceleration: np.ndarray,
    alpha: np.ndarray,
    free_velocity: np.ndarray,
    free_acceleration: np.ndarray,
) -> np.ndarray:
    """The right-hand sides of (3) for the commanded velocity and acceleration, as two columns:
    ``[-Ad v_c; qdot_free]`` with v_c = (xdot_c, omega_b), and the same for the accelerations."""
    n_rows = adjoint.shape[0]
    rhs = np.empty((n_rows + free_velocity.shape[0], 2))
    for i in range(n_rows):
        v, a = 0.0, 0.0
        for j in range(3):
            v += adjoint[i, j] * com_velocity[j] + adjoint[i, 3 + j] * omega[j]
            a += adjoint[i, j] * com_acceleration[j] + adjoint[i, 3 + j] * alpha[j]
        rhs[i, 0], rhs[i, 1] = -v, -a
    for k in range(free_velocity.shape[0]):
        rhs[n_rows + k, 0], rhs[n_rows + k, 1] = free_velocity[k], free_acceleration[k]
    return rhs


@kernel
def commanded_nu(
    rotation: np.ndarray,
    com_jacobian: np.ndarray,
    com_velocity: np.ndarray,
    omega: np.ndarray,
    com_acceleration: np.ndarray,
    alpha: np.ndarray,
    solution: np.ndarray,
    base_rotation: bool,
    out: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    """(3)'s solution (two columns: velocity, acceleration) in Pinocchio's coordinates, written into ``out`` =
    ``(nu, nudot, omega_b)``: T_c^{-1} (xdot_c, omega_b, qdot) for each column, with omega_b and its rate taken
    from the solution's first three rows when ``base_rotation`` (the base orientation left free), else the
    commanded ones."""
    nu, nudot, omega_out = out
    nv, k0 = nu.shape[0], 3 if base_rotation else 0
    x = np.empty(nv)
    for col in range(2):
        for a in range(3):
            x[a] = com_velocity[a] if col == 0 else com_acceleration[a]
            if base_rotation:
                x[3 + a] = solution[a, col]
            else:
                x[3 + a] = omega[a] if col == 0 else alpha[a]
        for j in range(nv - 6):
            x[6 + j] = solution[k0 + j, col]
        if col == 0:
            omega_out[:] = x[3:6]
            nu[:] = from_centroidal(rotation, com_jacobian, x)
        else:
            nudot[:] = from_centroidal(rotation, com_jacobian, x)
