"""LinearProgram (linear_program.py): named blocks, rows per step, against an LP solved by hand."""

from __future__ import annotations

import numpy as np
import pytest

from upright.linear_program import LinearProgram


def test_a_program_of_named_blocks_is_the_lp_it_writes() -> None:
    """min sum(y) with y_k >= |x_k - 1| written as two rows per step, x fixed by an equality per step and
    bounded: the solution is y = |x - 1| with x_k = k / 2, each block where its name says."""
    lp = LinearProgram({"x": 4, "y": 4})
    k = np.arange(4)
    for i in k:
        lp.equal([("x", int(i), 1.0)], i / 2.0)
    lp.at_most([("x", k, 1.0), ("y", k, -1.0)], 1.0)  # x - 1 <= y
    lp.at_most([("x", k, -1.0), ("y", k, -1.0)], -1.0)  # 1 - x <= y
    bounds = np.column_stack([np.full(lp.size, -10.0), np.full(lp.size, 10.0)])
    x = lp.solve({"y": 1.0}, bounds)
    assert x is not None
    np.testing.assert_allclose(x[lp.block["x"]], k / 2.0, atol=1e-9)
    np.testing.assert_allclose(x[lp.block["y"]], np.abs(k / 2.0 - 1.0), atol=1e-9)
    assert list(lp.at("y", np.array([0, 2]))) == [4, 6]
    bounds[lp.at("x", 3)] = 0.0, 1.0  # x_3 = 1.5 no longer fits
    assert lp.solve({"y": 1.0}, bounds) is None


def test_rows_need_terms_of_one_length() -> None:
    lp = LinearProgram({"x": 3, "y": 2})
    with pytest.raises(ValueError):
        lp.equal([("x", np.arange(3), 1.0), ("y", np.arange(2), 1.0)])
