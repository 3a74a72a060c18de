"""A sparse linear program built from named blocks of one variable vector (BLF's ``VariablesHandler``), solved
by HiGHS: the rows are written per block and step, ``sum coefficient * block[k] (= or <=) rhs``."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.optimize
import scipy.sparse as sp


class _Rows:
    """Sparse linear rows ``sum coefficient * x[index] (= or <=) rhs`` over a `LinearProgram`'s vector."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.vals: list[np.ndarray] = []
        self.rhs: list[np.ndarray] = []
        self.count = 0

    def add(self, terms: Sequence[tuple[np.ndarray, float]], rhs: float | np.ndarray) -> None:
        n = len(terms[0][0])
        r = self.count + np.arange(n)
        for index, coefficient in terms:
            self.rows.append(r)
            self.cols.append(index)
            self.vals.append(np.full(n, coefficient))
        self.rhs.append(np.broadcast_to(np.asarray(rhs, float), (n,)))
        self.count += n

    def matrix(self, size: int) -> tuple[sp.csr_matrix, np.ndarray]:
        a = sp.csr_matrix(
            (np.concatenate(self.vals), (np.concatenate(self.rows), np.concatenate(self.cols))),
            shape=(self.count, size),
        )
        return a, np.concatenate(self.rhs)


class LinearProgram:
    """The linear program's variables as named blocks of one vector, its equality and its ``<=`` rows."""

    def __init__(self, sizes: dict[str, int]) -> None:
        self.block: dict[str, slice] = {}
        start = 0
        for name, size in sizes.items():
            self.block[name] = slice(start, start + size)
            start += size
        self.size = start
        self.equalities, self.inequalities = _Rows(), _Rows()

    def at(self, name: str, k: np.ndarray | int) -> np.ndarray:
        """The vector indices of block ``name``'s entries ``k``."""
        return self.block[name].start + np.atleast_1d(np.asarray(k))

    def _terms(self, terms: Sequence[tuple[str, np.ndarray | int, float]]) -> list[tuple[np.ndarray, float]]:
        indices = [self.at(name, k) for name, k, _ in terms]
        n = max(len(i) for i in indices)
        return [(np.broadcast_to(i, (n,)), c) for i, (_, _, c) in zip(indices, terms, strict=True)]

    def equal(self, terms: Sequence[tuple[str, np.ndarray | int, float]], rhs: float | np.ndarray = 0.0) -> None:
        """Rows ``sum coefficient * block[k] = rhs``, one per entry of the index arrays (a scalar index repeats)."""
        self.equalities.add(self._terms(terms), rhs)

    def at_most(self, terms: Sequence[tuple[str, np.ndarray | int, float]], rhs: float | np.ndarray = 0.0) -> None:
        """Rows ``sum coefficient * block[k] <= rhs``, as `equal`."""
        self.inequalities.add(self._terms(terms), rhs)

    def solve(self, cost: dict[str, float], bounds: np.ndarray) -> np.ndarray | None:
        """The vector minimizing ``sum cost[name] * sum(block)`` within the rows and ``bounds`` (size x 2), by
        HiGHS; None where there is none."""
        c = np.zeros(self.size)
        for name, weight in cost.items():
            c[self.block[name]] = weight
        a_eq, b_eq = self.equalities.matrix(self.size)
        a_ub, b_ub = self.inequalities.matrix(self.size)
        res = scipy.optimize.linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs")
        return res.x if res.status == 0 else None
