"""`upright.interrupts.held`: a SIGINT inside the block is delivered at `deliver` or at the block's end."""

from __future__ import annotations

import signal

import pytest

from upright.interrupts import held


@pytest.mark.usefixtures("python_sigint")
def test_a_sigint_inside_the_block_is_raised_at_deliver_and_the_handler_given_back() -> None:
    reached = []
    with pytest.raises(KeyboardInterrupt), held() as interrupts:
        interrupts.deliver()  # nothing received yet: nothing raised
        signal.raise_signal(signal.SIGINT)
        reached.append("after the signal")  # the block goes on
        interrupts.deliver()
        reached.append("after deliver")
    assert reached == ["after the signal"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.usefixtures("python_sigint")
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


@pytest.mark.usefixtures("python_sigint")
def test_an_ignored_sigint_stays_ignored_inside_the_block() -> None:
    """Sweep workers ignore SIGINT (their parent handles it): the block neither installs its handler nor
    raises one afterwards."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with held() as interrupts:
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
        signal.raise_signal(signal.SIGINT)
        interrupts.deliver()
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
