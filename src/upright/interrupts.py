"""Ctrl-C held through a piece of work that must not be cut in the middle, and raised at its end.

numba's compiled kernels and llvmlite's ctypes callbacks are such pieces: a KeyboardInterrupt raised inside a
ctypes callback is swallowed ("Exception ignored on calling ctypes callback") and the run goes on; raised while
numba's dispatcher calls back into Python it comes out as ``SystemError: ... returned a result with an
exception set``; raised while llvmlite tears a compilation down it leaves llvmlite's own traceback. A closed
loop therefore holds SIGINT through the run and delivers it between ticks (`upright.run`), and `upright.jit`
holds it through each compilation.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType, TracebackType
from typing import Any


class HeldInterrupts:
    """SIGINT recorded instead of handled inside the block and handed to the handler it had at the block's end,
    or earlier at `deliver`. Only where Python runs the handler (the main thread) and only for a Python
    handler: ignored or default, it never raises inside the block."""

    def __init__(self) -> None:
        self._previous: Any = None
        self._received: list[FrameType | None] = []

    def __enter__(self) -> HeldInterrupts:
        previous = signal.getsignal(signal.SIGINT)
        if threading.current_thread() is threading.main_thread() and callable(previous):
            self._previous = previous
            signal.signal(signal.SIGINT, lambda signum, frame: self._received.append(frame))
        return self

    def deliver(self) -> None:
        """A SIGINT received so far handed to the previous handler now (which raises KeyboardInterrupt)."""
        if self._received:
            frame = self._received.pop()
            self._received.clear()
            self._previous(signal.SIGINT, frame)

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, traceback: TracebackType | None
    ) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self.deliver()


def held() -> HeldInterrupts:
    """``with held() as interrupts:`` SIGINT held through the block (`HeldInterrupts`)."""
    return HeldInterrupts()
