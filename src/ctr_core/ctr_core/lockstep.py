"""Lockstep time of a simulated robot: the simulator advances one tick only once the controller
has answered the state of the current tick, so a run is deterministic and goes as fast as the
CPUs allow.

Tick k has the sim time ``(k + 1) * period`` (never zero: ROS reads a zero time as "no clock
yet"). The simulator publishes the state of tick k stamped with that time, and waits for the
command stamped with the same time (a controller stamps each command with the stamp of the
state it answers). Such a command is applied and the clock moves to tick k + 1. A command
stamped earlier answers a tick already over (late: dropped); one stamped later answers a state
never published (dropped). Once the controller has answered a first time, a tick that gets no
answer within ``timeout_s`` of wall time is missed: no motion, and the clock moves on. Before
that first answer the simulator holds tick 0, so a run starts at the same tick however long
the other nodes take to come up. At ``stop_after_s`` of sim time past tick 0 it holds for
good, so that a run of a given sim duration ends at the same tick.
"""

from __future__ import annotations

import enum
import math


class Answer(enum.Enum):
    """What a lockstep simulator does with a command, by its stamp."""

    APPLY = "apply"  # answers the current tick: apply it, then advance
    LATE = "late"  # answers a tick already over
    EARLY = "early"  # answers a tick not yet published
    HELD = "held"  # the run has reached its stop time


class LockstepClock:
    """The tick counter, timeouts and counts of a lockstep simulator (ROS-free; the sim node
    publishes its times).

    :param period_s: sim time per tick (s)
    :param timeout_s: wall time a tick waits for its command once the controller has joined
    :param stop_after_s: sim time past tick 0 at which to hold for good; None: never
    :raises ValueError: a period or timeout that is not finite and > 0, or a negative stop
    """

    def __init__(self, period_s: float, timeout_s: float,
                 stop_after_s: float | None = None) -> None:
        for name, value in (("period_s", period_s), ("timeout_s", timeout_s)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if stop_after_s is not None and not (math.isfinite(stop_after_s) and stop_after_s >= 0):
            raise ValueError(f"stop_after_s must be finite and >= 0, got {stop_after_s}")
        self.period_ns = int(round(period_s * 1e9))
        self.timeout_s = timeout_s
        self.stop_tick = None if stop_after_s is None else int(round(stop_after_s / period_s))
        self.tick = 0
        self.answered = 0  # ticks that got their command
        self.missed = 0  # ticks that timed out
        self.late = 0  # commands for a tick already over
        self.early = 0  # commands for a tick not yet published
        self.joined_wall: float | None = None  # wall time (s) of the first answer
        self._deadline: float | None = None

    @property
    def now_ns(self) -> int:
        """The sim time of the current tick (ns)."""
        return (self.tick + 1) * self.period_ns

    @property
    def holding(self) -> bool:
        """Whether the run has reached its stop time."""
        return self.stop_tick is not None and self.tick >= self.stop_tick

    def answer(self, stamp_ns: int, wall_s: float) -> Answer:
        """Classify a command by its stamp; an :attr:`Answer.APPLY` has already advanced the
        clock (apply the command to the state the caller then publishes)."""
        if self.holding:
            return Answer.HELD
        if stamp_ns < self.now_ns:
            self.late += 1
            return Answer.LATE
        if stamp_ns > self.now_ns:
            self.early += 1
            return Answer.EARLY
        if self.joined_wall is None:
            self.joined_wall = wall_s
        self.answered += 1
        self._advance(wall_s)
        return Answer.APPLY

    def expired(self, wall_s: float) -> bool:
        """Whether the current tick has waited out its timeout; if so it is counted as missed
        and the clock has advanced (no motion for it)."""
        if self.joined_wall is None or self.holding or wall_s < self._deadline:
            return False
        self.missed += 1
        self._advance(wall_s)
        return True

    def skip(self, wall_s: float) -> None:
        """Advance one tick that answers no command (the simulator's own: a reset), so the
        state it then publishes is newer than every state before."""
        self._advance(wall_s)

    def real_time_factor(self, wall_s: float) -> float:
        """Sim time per wall time since the controller joined (nan before)."""
        if self.joined_wall is None or wall_s <= self.joined_wall:
            return math.nan
        return self.tick * self.period_ns * 1e-9 / (wall_s - self.joined_wall)

    def _advance(self, wall_s: float) -> None:
        self.tick += 1
        self._deadline = wall_s + self.timeout_s
