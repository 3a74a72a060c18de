"""`upright.jit.kernel`: what a Ctrl-C does while numba compiles a kernel."""

from __future__ import annotations

import importlib.util
import signal
import sys
from pathlib import Path

import pytest

# A kernel whose compilation itself receives a SIGINT: numba runs an ``overload``'s Python body while it types the
# kernel, so the signal arrives in the middle of the compilation, at the same point on every run. The module is
# written to a fresh directory so that numba's disk cache (``cache=True``) cannot skip the compilation.
MODULE = """
import signal

from numba.extending import overload

from upright.jit import kernel


def interrupt_here() -> None:
    pass


@overload(interrupt_here)
def _interrupt_while_typing():
    signal.raise_signal(signal.SIGINT)
    return lambda: None


@kernel
def plus_one(x):
    interrupt_here()
    return x + 1.0
"""


def _fresh_module(tmp_path: Path):  # type: ignore[no-untyped-def]
    path = tmp_path / "interrupted_kernel.py"
    path.write_text(MODULE)
    spec = importlib.util.spec_from_file_location("interrupted_kernel", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.usefixtures("python_sigint")
def test_a_ctrl_c_during_a_kernels_compilation_arrives_after_it(tmp_path: Path) -> None:
    """The interrupt is held while numba compiles (an interrupt inside llvmlite's callbacks is swallowed, or
    leaves llvmlite half torn down: the run then went on, or ended in llvmlite's own traceback) and raised once
    the kernel is compiled, so that the kernel is whole and the next call runs it."""
    module = _fresh_module(tmp_path)
    try:
        with pytest.raises(KeyboardInterrupt):
            module.plus_one(1.0)
        assert len(module.plus_one.signatures) == 1  # compiled before the interrupt was raised
        assert module.plus_one(1.0) == 2.0
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handler given back
    finally:
        del sys.modules["interrupted_kernel"]
