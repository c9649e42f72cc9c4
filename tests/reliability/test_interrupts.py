"""Ctrl-C while a node is inside a compiled (numba) call: numba's dispatcher turns the
KeyboardInterrupt into a SystemError caused by it, which the sim and policy nodes must treat as
the Ctrl-C (exit 0, no traceback) rather than crash on. Seen in about 1 of 12 SIGINTs to a
policy node that is stepping the jacobian controller on this machine."""

from __future__ import annotations

import pytest

from ctr_core.interrupts import interrupted


def _raise_wrapped() -> None:
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as interrupt:
        try:
            raise SystemError("<function _numba_unpickle> returned a result with an exception "
                              "set") from interrupt
        except SystemError as inner:
            raise SystemError("CPUDispatcher(<function solve>) returned a result with an "
                              "exception set") from inner


def test_an_interrupt_wrapped_by_numba_is_recognised() -> None:
    with pytest.raises(SystemError) as caught:
        _raise_wrapped()
    assert interrupted(caught.value)
    assert interrupted(KeyboardInterrupt())


def test_other_errors_are_not_interrupts() -> None:
    assert not interrupted(SystemError("a real fault"))
    assert not interrupted(None)
    try:
        try:
            raise ValueError("inner")
        except ValueError as inner:
            raise SystemError("outer") from inner
    except SystemError as error:
        assert not interrupted(error)
    cycle = RuntimeError("a")
    other = RuntimeError("b")
    cycle.__context__, other.__context__ = other, cycle
    assert not interrupted(cycle)
