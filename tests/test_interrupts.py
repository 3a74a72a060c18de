"""`upright.interrupts.held`: a SIGINT inside the block is delivered at `deliver` or at the block's end."""

from __future__ import annotations

import signal

import pytest

from upright.interrupts import held


def test_a_sigint_inside_the_block_is_raised_at_deliver_and_the_handler_given_back() -> None:
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    reached = []
    with pytest.raises(KeyboardInterrupt), held() as interrupts:
        interrupts.deliver()  # nothing received yet: nothing raised
        signal.raise_signal(signal.SIGINT)
        reached.append("after the signal")  # the block goes on
        interrupts.deliver()
        reached.append("after deliver")
    assert reached == ["after the signal"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_sigint_inside_the_block_is_raised_at_its_end_and_nested_blocks_pass_it_outward() -> None:
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with held() as outer:
            with held():
                signal.raise_signal(signal.SIGINT)
            reached.append("after the inner block")  # the inner block handed it to the outer one
            outer.deliver()
    assert reached == ["after the inner block"]
    with held():
        pass  # no signal: nothing raised
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
