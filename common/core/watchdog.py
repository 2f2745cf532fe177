"""The one watchdog of the project (an agent's coordinator, a command stream through a
faulted link): fresh while the newest accepted command is young enough."""

from __future__ import annotations

__all__ = ["Watchdog"]


class Watchdog:
    """Fresh while the newest accepted command is at most ``timeout`` old, in the clock
    its owner feeds it (the run's clock for a command stream through a faulted link; the
    monotonic clock for an agent's coordinator); counts each time it goes stale."""

    def __init__(self, timeout: float):
        self.timeout = timeout
        self.last: float | None = None
        self.trips = 0
        self._tripped = False

    def feed(self, t: float) -> None:
        self.last = t

    def fresh(self, now: float) -> bool:
        if self.last is not None and now - self.last <= self.timeout + 1e-9:
            self._tripped = False
            return True
        if self.last is not None and not self._tripped:
            self.trips += 1
        self._tripped = self.last is not None
        return False
