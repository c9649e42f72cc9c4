"""The lockstep clock of ctr_core.lockstep: which command a tick takes, when a tick is missed,
where a run holds (ROS-free; the stack in lockstep: tests/test_stack.py)."""

from __future__ import annotations

import math

import pytest

from ctr_core.lockstep import Answer, LockstepClock

PERIOD_NS = 10_000_000


def test_ticks_advance_on_the_command_stamped_for_them() -> None:
    clock = LockstepClock(0.01, timeout_s=1.0)
    assert clock.now_ns == PERIOD_NS  # tick 0 is never time zero
    assert clock.answer(PERIOD_NS, wall_s=5.0) is Answer.APPLY
    assert (clock.tick, clock.now_ns, clock.answered) == (1, 2 * PERIOD_NS, 1)
    assert clock.answer(PERIOD_NS, wall_s=5.1) is Answer.LATE  # tick 0 is over
    assert clock.answer(3 * PERIOD_NS, wall_s=5.1) is Answer.EARLY  # not yet published
    assert (clock.tick, clock.late, clock.early) == (1, 1, 1)


def test_a_tick_is_missed_only_after_its_timeout_once_the_controller_has_joined() -> None:
    clock = LockstepClock(0.01, timeout_s=0.5)
    assert not clock.expired(wall_s=1e6)  # before the first command: hold tick 0
    assert clock.tick == 0 and clock.missed == 0
    clock.answer(PERIOD_NS, wall_s=10.0)
    assert not clock.expired(wall_s=10.49)
    assert clock.expired(wall_s=10.5)
    assert (clock.tick, clock.missed) == (2, 1)
    assert not clock.expired(wall_s=10.9)  # the next tick has its own timeout
    assert clock.answer(3 * PERIOD_NS, wall_s=10.9) is Answer.APPLY


def test_a_run_holds_at_its_stop_time() -> None:
    clock = LockstepClock(0.01, timeout_s=0.5, stop_after_s=0.03)
    for tick in range(3):
        assert clock.answer(clock.now_ns, wall_s=1.0 + tick) is Answer.APPLY
    assert clock.holding and clock.tick == 3
    assert clock.answer(clock.now_ns, wall_s=9.0) is Answer.HELD
    assert not clock.expired(wall_s=1e6) and clock.tick == 3
    assert clock.real_time_factor(wall_s=4.0) == pytest.approx(0.03 / 3.0)


def test_a_reset_takes_a_tick_of_its_own() -> None:
    clock = LockstepClock(0.01, timeout_s=0.5)
    clock.skip(wall_s=1.0)
    assert clock.tick == 1 and clock.answered == 0 and clock.missed == 0
    assert math.isnan(clock.real_time_factor(wall_s=2.0))


@pytest.mark.parametrize("arguments, message", [
    ((0.0, 1.0), "period_s"), ((math.nan, 1.0), "period_s"), ((0.01, -1.0), "timeout_s"),
    ((0.01, 1.0, -0.5), "stop_after_s"), ((0.01, 1.0, math.inf), "stop_after_s"),
])
def test_bad_settings_are_refused(arguments, message) -> None:
    with pytest.raises(ValueError, match=message):
        LockstepClock(*arguments)
