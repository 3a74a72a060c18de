"""Contact-wrench distribution (eq. 6) with torque limits (eq. 22), solved by DAQP.

Variable: the stacked wrenches ``w`` of the active contacts, one named block per contact (`WrenchBlocks`).

    minimize    || Ad^T w - w_d ||_W^2 + eps ||w||^2
    subject to  A_i w_i <= b_i                         each contact's rows (contacts.py)
                tau_lo <= tau_0 - J'^T w <= tau_hi     (22), tau_0 = tau_ff - S_f^T tau_f^imp

``Ad^T w = sum_i Ad_i^T w_i`` is the resulting CoM wrench (force, moment about the CoM) and ``W`` a diagonal
per-axis weight. DAQP's workspace is set up once per contact set and updated in place every tick; the
previous solution seeds the next (warm start).

When DAQP reports no optimal solution, the torque limits (22) are what cannot hold (the contact rows alone are
always feasible: the unilateral, friction and CoP rows contain every wrench of normal force within its bounds
and zero tangential part). The declared fallback is then, in order:

1. the *relaxed* QP: (22) with a slack ``s >= 0`` per joint, ``|tau_0 - J'^T w| <= tau_bar + s``, and
   ``slack_weight ||s||^2`` added to the cost: the distribution that tracks ``w_d`` while exceeding the torque
   bounds as little as possible (the WBC then clips the torques to ``tau_bar``);
2. each active contact's wrench of the last optimal solve it took part in (whatever the contact set was then),
   scaled into the current normal-force bounds;
3. zero wrenches.

The status says which; the WBC clips torques to the limits in every case.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from functools import cached_property

import daqp
import numpy as np

from upright.control.contacts import Contact
from upright.jit import kernel, matvec, tmatvec
from upright.records import record


class QpStatus(StrEnum):
    OPTIMAL = "optimal"
    RELAXED = "relaxed"
    FALLBACK_LAST = "fallback_last"
    FALLBACK_ZERO = "fallback_zero"


@dataclass(frozen=True)
class WrenchQpConfig:
    """Weights of the wrench QP.

    Attributes:
        force_weight: weight of the CoM force error per axis (1/N^2).
        moment_weight: weight of the CoM moment error per axis (1/(N m)^2); the paper weights the angular part
            higher than the force part.
        regularization: eps, weight of ||w||^2, which spreads the load between the contacts.
        slack_weight: weight of the torque-bound excess ||s||^2 in the relaxed QP (1/(N m)^2); large, so that
            a newton-metre over a bound costs as much as 100 N of CoM force error.
        iteration_limit: DAQP's iteration limit.
    """

    force_weight: tuple[float, float, float] = (1.0, 1.0, 1.0)
    moment_weight: tuple[float, float, float] = (10.0, 10.0, 10.0)
    regularization: float = 1e-4
    slack_weight: float = 1e4
    iteration_limit: int = 500


@dataclass(frozen=True)
class WrenchBlocks:
    """Where each contact's wrench lies in the QP variable."""

    slices: dict[str, slice]
    size: int

    @staticmethod
    def of(contacts: list[Contact]) -> WrenchBlocks:
        slices, start = {}, 0
        for c in contacts:
            slices[c.name] = slice(start, start + c.size)
            start += c.size
        return WrenchBlocks(slices, start)


@dataclass(frozen=True)
class WrenchSolution:
    """Result of one wrench-QP solve.

    Attributes:
        status: optimal, or which fallback was used.
        com_wrench: realized CoM wrench Ad^T w (N, N m about the CoM).
        desired: desired CoM wrench w_d.
        build_time: time (s) to fill the QP matrices.
        solve_time: DAQP solve time (s).
        iterations: DAQP iterations.
        vector: the stacked wrenches w.
        blocks: where each contact's wrench lies in ``vector``.
        rows: ``(A w, upper, lower)`` of every row of the QP at its solution.

    Computed on first use: ``wrenches`` (contact name -> wrench on the robot, world-aligned at the contact
    point; views into ``vector``) and ``max_violation``.
    """

    status: QpStatus
    com_wrench: np.ndarray
    desired: np.ndarray
    build_time: float
    solve_time: float
    iterations: int
    vector: np.ndarray
    blocks: WrenchBlocks = field(repr=False)
    rows: tuple[np.ndarray, np.ndarray, np.ndarray] = field(repr=False)

    @cached_property
    def wrenches(self) -> dict[str, np.ndarray]:
        return {name: self.vector[sl] for name, sl in self.blocks.slices.items()}

    @property
    def max_violation(self) -> float:
        """The largest ``A w - upper`` or ``lower - A w`` over all rows (<= 0 when every row holds)."""
        ax, upper, lower = self.rows
        return max(float((ax - upper).max()), float((lower - ax).max())) if len(ax) else 0.0


@dataclass(frozen=True)
class _QpBuffers:
    """Matrices of one contact set's QP, allocated once and filled in place every tick."""

    blocks: WrenchBlocks
    a: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    places: tuple[tuple[slice, slice], ...]  # per contact, its rows and its columns (its wrench block) in ``a``
    torque_rows: slice  # the rows of (22)
    turning: tuple[int, ...]  # the contacts whose rows turn with their frame (rewritten every tick)
    bounded: list[list[Contact] | None]  # [the contact list whose held contacts' bounds ``upper`` holds]
    hess: np.ndarray  # the cost's Hessian and gradient, refilled every tick (DAQP reads them in its update)
    grad: np.ndarray

    @staticmethod
    def allocate(contacts: list[Contact], n_joints: int) -> _QpBuffers:
        blocks = WrenchBlocks.of(contacts)
        places, row = [], 0
        fixed: list[np.ndarray | None] = []
        for c in contacts:
            rows = c.constraint_matrix(np.eye(3))
            places.append((slice(row, row + rows.shape[0]), blocks.slices[c.name]))
            fixed.append(None if c.turns_with_frame else rows)
            row += rows.shape[0]
        n_rows = row + n_joints
        a = np.zeros((n_rows, blocks.size))
        for place, fixed_rows in zip(places, fixed, strict=True):
            if fixed_rows is not None:
                a[place] = fixed_rows
        lower = np.full(n_rows, -1e30)  # contact rows are one-sided; torque rows get their lower bound per tick
        return _QpBuffers(
            blocks,
            a,
            np.zeros(n_rows),
            lower,
            tuple(places),
            slice(row, n_rows),
            tuple(k for k, c in enumerate(contacts) if c.turns_with_frame),
            [None],
            np.empty((blocks.size, blocks.size)),
            np.empty(blocks.size),
        )


@kernel
def _fill_qp(
    adjoint: np.ndarray,
    weight2: np.ndarray,
    eps2: float,
    desired: np.ndarray,
    joint_jacobian: np.ndarray,
    tau0: np.ndarray,
    tau_limit: np.ndarray,
    a: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    torque_start: int,
    hess: np.ndarray,
    grad: np.ndarray,
) -> None:
    """The cost of (6), ``H = 2 G^T W G + 2 eps I`` and ``f = -2 G^T W w_d`` with ``G = Ad^T`` (``weight2`` is
    2 W's diagonal, ``eps2`` 2 eps), written into ``hess`` and ``grad``, and the rows of (22) from
    ``torque_start`` on, written into ``a``, ``upper`` and ``lower``: ``-tau_bar - tau_0 <= -J'^T w <= tau_bar -
    tau_0``. H is symmetric to the last bit (its upper triangle mirrored), as DAQP's Cholesky reads one
    triangle."""
    size, n = adjoint.shape[0], joint_jacobian.shape[1]
    for i in range(size):
        grad[i] = 0.0
        for k in range(6):
            grad[i] -= adjoint[i, k] * weight2[k] * desired[k]
        for j in range(i, size):
            h = 0.0
            for k in range(6):
                h += adjoint[i, k] * weight2[k] * adjoint[j, k]
            hess[i, j] = h
            hess[j, i] = h
        hess[i, i] += eps2
    for r in range(n):
        for c in range(size):
            a[torque_start + r, c] = -joint_jacobian[c, r]
        upper[torque_start + r] = tau_limit[r] - tau0[r]
        lower[torque_start + r] = -tau_limit[r] - tau0[r]


@kernel
def _norm2(x: np.ndarray) -> float:
    """``x @ x`` (not finite when an entry is not)."""
    total = 0.0
    for value in x:
        total += value * value
    return total


@kernel
def _at_solution(
    adjoint: np.ndarray,
    a: np.ndarray,
    x: np.ndarray,
    upper: np.ndarray,
    lower: np.ndarray,
    desired: np.ndarray,
    out: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> None:
    """What a `WrenchSolution` keeps of a solve, written into ``out``: the CoM wrench ``Ad^T w``, ``A w``, and
    copies of the bounds and of the desired wrench (the QP's buffers are refilled next tick)."""
    com_wrench, ax, upper_copy, lower_copy, desired_copy = out
    com_wrench[:] = tmatvec(adjoint, x)
    ax[:] = matvec(a, x)
    upper_copy[:], lower_copy[:], desired_copy[:] = upper, lower, desired


class WrenchDistribution:
    """Builds and solves the wrench QP; keeps one DAQP workspace per contact set."""

    def __init__(self, config: WrenchQpConfig | None = None) -> None:
        self.config = config or WrenchQpConfig()
        self._weights = np.concatenate([self.config.force_weight, self.config.moment_weight])
        self._weight2 = 2.0 * self._weights  # the cost's 2 W
        self._models: dict[tuple[str, ...], daqp.Model] = {}
        self._last: dict[str, np.ndarray] = {}  # contact name -> its wrench in the last optimal solve
        self._last_optimal: tuple[np.ndarray, WrenchBlocks] | None = None  # not yet in _last
        self._buffers: dict[tuple[str, ...], _QpBuffers] = {}
        self._problem: tuple[np.ndarray, np.ndarray, _QpBuffers] | None = None
        self.fallbacks = 0

    def solve(
        self,
        contacts: list[Contact],
        adjoint: np.ndarray,
        rotations: Sequence[np.ndarray] | np.ndarray,
        joint_jacobian: np.ndarray,
        desired: np.ndarray,
        tau0: np.ndarray,
        tau_limit: np.ndarray,
        t: float,
        key: tuple[str, ...] | None = None,
        releasing: bool | None = None,
    ) -> WrenchSolution:
        """Distribute ``desired`` over ``contacts``.

        Args:
            contacts: active contacts, in the order of the variable blocks.
            adjoint: the contacts' ``Ad_i`` stacked in the same order (sum of rows x 6).
            rotations: per contact, its frame orientation in the world.
            joint_jacobian: stacked ``J'`` (sum of rows x n) in the same order.
            desired: w_d (6).
            tau0: tau_ff - S_f^T tau_f^imp (n): the torques before the contact term.
            tau_limit: tau_bar (n), symmetric torque bound.
            t: time (s), for release ramps.
            key: the contacts' names (computed from ``contacts`` when not given).
            releasing: whether any of them is being released (computed from ``contacts`` when not given).
        """
        build_start = time.perf_counter()
        if key is None:
            key = tuple(c.name for c in contacts)
        buffers = self._buffers.get(key)
        if buffers is None:
            buffers = self._buffers[key] = _QpBuffers.allocate(contacts, joint_jacobian.shape[1])
        blocks, a, bu, bl = buffers.blocks, buffers.a, buffers.upper, buffers.lower
        hess, grad = buffers.hess, buffers.grad
        _fill_qp(
            adjoint,
            self._weight2,
            2.0 * self.config.regularization,
            desired,
            joint_jacobian,
            tau0,
            tau_limit,
            a,
            bu,
            bl,
            buffers.torque_rows.start,
            hess,
            grad,
        )
        for k in buffers.turning:  # the fixed rows (point contacts) were written once, at allocation
            rows, cols = buffers.places[k]  # the other blocks of these rows stay zero
            contacts[k].write_constraint_matrix(rotations[k], a, rows.start, cols.start)
        if releasing is None:
            releasing = any(c.releasing for c in contacts)
        if releasing or buffers.bounded[0] is not contacts:  # held contacts' bounds are constant: written once
            for c, (rows, _) in zip(contacts, buffers.places, strict=True):
                lo, hi = c.normal_force_bounds(t)
                bu[rows.start], bu[rows.start + 1] = -lo, hi  # the normal force's rows; the others' bounds are 0
            buffers.bounded[0] = None if releasing else contacts
        build_time = time.perf_counter() - build_start
        self._problem = (hess, grad, buffers)
        start = time.perf_counter()
        x, exitflag, iterations = self._daqp(key, hess, grad, a, bu, bl)
        elapsed = time.perf_counter() - start
        if exitflag == 1 and x is not None and math.isfinite(_norm2(x)):
            status = QpStatus.OPTIMAL
            if self._last_optimal is not None and self._last_optimal[1] is not blocks:
                self._remember_last_optimal()  # another contact set's: its contacts keep their wrenches
            self._last_optimal = (x, blocks)
        else:
            self._remember_last_optimal()
            self.fallbacks += 1
            relaxed = self._relaxed(hess, grad, a, bu, bl, joint_jacobian.shape[1])
            if relaxed is not None:
                x, status = relaxed, QpStatus.RELAXED
            else:
                x = self._fallback(contacts, rotations, blocks, t)
                known = all(c.name in self._last for c in contacts)
                status = QpStatus.FALLBACK_LAST if known else QpStatus.FALLBACK_ZERO
            iterations = 0
        m = len(bu)
        kept = com_wrench, ax, upper, lower, desired_copy = (
            np.empty(6),
            np.empty(m),
            np.empty(m),
            np.empty(m),
            np.empty(6),
        )
        _at_solution(adjoint, a, x, bu, bl, desired, kept)
        return record(
            WrenchSolution,
            status=status,
            com_wrench=com_wrench,
            desired=desired_copy,
            build_time=build_time,
            solve_time=elapsed,
            iterations=iterations,
            vector=x,
            blocks=blocks,
            rows=(ax, upper, lower),
        )

    def _remember_last_optimal(self) -> None:
        """Fold the last optimal solve's wrenches into ``_last`` (per contact: its latest optimal wrench)."""
        if self._last_optimal is not None:
            x, blocks = self._last_optimal
            for name, sl in blocks.slices.items():
                self._last[name] = x[sl]
            self._last_optimal = None

    def last_problem(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Copies of the last solve's ``(H, f, A, upper, lower)`` (DAQP's form: ``lower <= A w <= upper``)."""
        if self._problem is None:
            raise ValueError("no QP has been solved yet")
        hess, grad, b = self._problem
        return hess.copy(), grad.copy(), b.a.copy(), b.upper.copy(), b.lower.copy()

    def _daqp(
        self, key: tuple[str, ...], hess: np.ndarray, grad: np.ndarray, a: np.ndarray, bu: np.ndarray, bl: np.ndarray
    ) -> tuple[np.ndarray | None, int, int]:
        model = self._models.get(key)
        if model is None:
            model = daqp.Model()
            model.setup(hess, grad, a, bu, bl, np.zeros(len(bu), dtype=np.int32))
            model.settings = {"iter_limit": self.config.iteration_limit}
            self._models[key] = model
        else:
            model.update(hess, grad, a, bu, bl)
        x, _, exitflag, info = model.solve()
        return (
            (None if x is None else np.asarray(x, dtype=float)),
            int(exitflag),
            int(info["iterations"]),
        )

    def _relaxed(
        self, hess: np.ndarray, grad: np.ndarray, a: np.ndarray, bu: np.ndarray, bl: np.ndarray, n: int
    ) -> np.ndarray | None:
        """The relaxed QP of the module docstring; the wrenches, or None when DAQP fails on it too. Variable
        ``(s, w)``: the slacks first, so that ``s >= 0`` are DAQP's simple bounds."""
        m, size = a.shape[0] - n, a.shape[1]
        h = np.zeros((n + size, n + size))
        h[:n, :n] = 2.0 * self.config.slack_weight * np.eye(n)
        h[n:, n:] = hess
        f = np.concatenate([np.zeros(n), grad])
        rows = np.zeros((m + 2 * n, n + size))
        rows[:m, n:] = a[:m]
        rows[m : m + n, :n] = -np.eye(n)  # tau_0 - J'^T w - s <= tau_bar
        rows[m : m + n, n:] = a[m:]
        rows[m + n :, :n] = np.eye(n)  # tau_0 - J'^T w + s >= -tau_bar
        rows[m + n :, n:] = a[m:]
        upper = np.concatenate([np.full(n, 1e30), bu[:m], bu[m:], np.full(n, 1e30)])
        lower = np.concatenate([np.zeros(n), bl[:m], np.full(n, -1e30), bl[m:]])
        sense = np.zeros(len(upper), dtype=np.int32)
        x, _, exitflag, _ = daqp.solve(h, f, rows, upper, lower, sense)
        if exitflag != 1 or x is None:
            return None
        x = np.asarray(x, dtype=float)[n:]
        return x if math.isfinite(float(x @ x)) else None

    def _fallback(
        self, contacts: list[Contact], rotations: Sequence[np.ndarray] | np.ndarray, blocks: WrenchBlocks, t: float
    ) -> np.ndarray:
        if not all(c.name in self._last for c in contacts):
            return np.zeros(blocks.size)
        x = np.zeros(blocks.size)
        for c, rot in zip(contacts, rotations, strict=True):
            s = blocks.slices[c.name]
            x[s] = self._last[c.name]
            _, hi = c.normal_force_bounds(t)
            normal = c.normal_force(x[s], rot)
            if normal > hi:
                x[s] *= hi / normal
        return x
