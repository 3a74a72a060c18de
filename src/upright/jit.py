"""Compiled per-tick arithmetic: `kernel` is numba's ``njit``, cached on disk.

A controller tick is about a hundred small array operations (3-vectors to 18 x 34 Jacobians) between a dozen
calls into Pinocchio and DAQP. numpy costs about a microsecond a call on such arrays whatever the arithmetic
(``a @ b`` on a 3 x 3 matrix: 1.2 us), which made the Python around the compiled libraries five to six times
their own time (`upright bench`'s floor ratio). Each stage's arithmetic after its library calls is therefore
one kernel: a function in numba's subset of Python and numpy, compiled to machine code on first use (about a
second per kernel, then loaded from the ``__pycache__`` beside the module: ``cache=True``) and called for about
half a microsecond.

Kernels take and return arrays and floats only, never the library's objects; each lives in the module of the
concept it computes, beside the docstring of its equations. ``NUMBA_DISABLE_JIT=1`` runs them as the Python
they are written in (slowly), to debug or to step through them.

A Ctrl-C while numba compiles (the first tick of a cold cache) is held until the kernel is compiled
(`upright.interrupts`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import numba
import numpy as np

from upright.interrupts import held

F = TypeVar("F", bound=Callable[..., Any])


def kernel(function: F) -> F:
    """``function`` compiled by numba (no Python objects inside, cached on disk, the GIL released), a SIGINT
    during its compilation raised after it."""
    dispatcher = numba.njit(cache=True, nogil=True)(function)
    compile_ = dispatcher.compile  # numba's entry for a call's types and for a kernel that calls this one

    def compile_holding_interrupts(signature: Any) -> Any:
        with held():
            return compile_(signature)

    dispatcher.compile = compile_holding_interrupts  # type: ignore[assignment]
    return dispatcher  # type: ignore[return-value]


@kernel
def matvec(a: Any, x: Any) -> Any:
    """``a @ x`` in loops: inside a kernel, numba's ``np.dot`` calls BLAS, whose call costs more than the
    arithmetic on a tick's 3 x 3 to 18 x 34 matrices."""
    out = np.zeros(a.shape[0])
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            out[i] += a[i, j] * x[j]
    return out


@kernel
def tmatvec(a: Any, x: Any) -> Any:
    """``a.T @ x`` in loops (see `matvec`)."""
    out = np.zeros(a.shape[1])
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            out[j] += a[i, j] * x[i]
    return out
