"""Goal-tolerance curricula of the paper (eqs. 8-10), driven by the total number of env steps."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum


class CurriculumKind(str, Enum):
    CONSTANT = "constant"
    LINEAR = "linear"
    DECAY = "decay"


@dataclass(frozen=True)
class GoalTolerance:
    """delta(t): the goal tolerance (m) after t environment steps, summed over all envs.

    :param kind: ``constant`` (eq. 8, holds the final tolerance), ``linear`` (eq. 9) or ``decay``
        (eq. 10, exponential)
    :param initial: delta(0) (m), paper 20 mm
    :param final: delta(N_ts) (m), paper 1 mm; held after N_ts steps
    :param steps: N_ts, steps over which the schedule runs (paper 200,000)
    """

    kind: CurriculumKind = CurriculumKind.DECAY
    initial: float = 0.020
    final: float = 0.001
    steps: int = 200_000

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", CurriculumKind(self.kind))
        if not (math.isfinite(self.initial) and math.isfinite(self.final)
                and self.initial > 0.0 and self.final > 0.0):
            raise ValueError(
                f"tolerances must be positive, got initial={self.initial}, final={self.final}"
            )
        if int(self.steps) != self.steps or self.steps <= 0:
            raise ValueError(f"steps (N_ts) must be a positive integer, got {self.steps}")

    @property
    def slope(self) -> float:
        """a of eq. 9 (m per step)."""
        return (self.final - self.initial) / self.steps

    @property
    def decay_rate(self) -> float:
        """r of eq. 10."""
        return 1.0 - (self.final / self.initial) ** (1.0 / self.steps)

    def __call__(self, step: int | float) -> float:
        """Tolerance (m) in force at total step ``step`` (>= 0)."""
        if step < 0:
            raise ValueError(f"step must be >= 0, got {step}")
        if self.kind is CurriculumKind.CONSTANT or step >= self.steps:
            return self.final
        if self.kind is CurriculumKind.LINEAR:
            return self.slope * step + self.initial
        return self.initial * (1.0 - self.decay_rate) ** step
