"""Output schedules: every n steps (derived from a simulated-time interval) or every wall-clock
interval. Simulated-time intervals are rounded to whole outer steps, so a schedule never drifts
with floating-point accumulation of t and is identical after a restart."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

__all__ = ["StepSchedule", "WallSchedule", "steps_for"]


def steps_for(interval: float, dt: float) -> int:
    """Whole steps per simulated-time interval (at least one)."""
    return max(1, int(round(interval / dt)))


@dataclass(frozen=True)
class StepSchedule:
    """Due at every step that is a multiple of ``every``."""

    every: int

    def due(self, step: int) -> bool:
        return step % self.every == 0


@dataclass
class WallSchedule:
    """Due when ``seconds`` of wall-clock time passed since the last :meth:`reset`."""

    seconds: float
    _last: float = field(default_factory=time.monotonic)

    def due(self) -> bool:
        return time.monotonic() - self._last >= self.seconds

    def reset(self) -> None:
        self._last = time.monotonic()
