"""Ctrl-C held through a piece of work that must not be cut in the middle, and raised at its end.

numba's compiled kernels and llvmlite's ctypes callbacks are such pieces: a KeyboardInterrupt raised inside a
ctypes callback is swallowed ("Exception ignored on calling ctypes callback") and the run goes on; raised while
numba's dispatcher calls back into Python it comes out as ``SystemError: ... returned a result with an
exception set``; raised while llvmlite tears a compilation down it leaves llvmlite's own traceback. A closed
loop therefore holds SIGINT through each tick (`upright.run`), and `upright.jit` through each compilation.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType


@contextmanager
def held() -> Iterator[None]:
    """SIGINT recorded instead of handled inside the block, then handed to the handler it had. Only where
    Python runs the handler (the main thread) and only for a Python handler: ignored or default, it never
    raises inside the block."""
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield
        return
    received: list[FrameType | None] = []
    signal.signal(signal.SIGINT, lambda signum, frame: received.append(frame))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if received:
            previous(signal.SIGINT, received[0])
