"""Fixed-rate loops against absolute deadlines on the monotonic clock.

Deadlines are ``start + k * period``: sleeping never accumulates drift, and an iteration that
overruns is counted, never silently absorbed. The clock is injectable so timing logic is
tested with a fake clock; the optional ``io`` callback lets a loop handle messages (e.g. the
LCM file descriptor) while it waits, instead of sleeping blind.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


class MonotonicClock:
    """The real clock: ``time.monotonic`` and ``time.sleep``."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


class FakeClock:
    """A clock that only moves when slept on or advanced (for tests)."""

    def __init__(self, t0: float = 0.0):
        self.t = t0

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.t += seconds

    def advance(self, seconds: float) -> None:
        self.t += seconds


@dataclass
class PacerStats:
    """Wake-up lateness and overruns of a paced loop."""

    ticks: int = 0
    missed: int = 0
    late_s: deque = field(default_factory=lambda: deque(maxlen=100_000))

    def percentile_ms(self, q: float) -> float:
        if not self.late_s:
            return 0.0
        return float(np.percentile(np.fromiter(self.late_s, float), q) * 1e3)


class Pacer:
    """Sleep to absolute deadlines ``start + k*period``.

    ``catch_up=True`` (an emulator that must keep simulated time locked to wall time) runs
    late iterations back to back; ``catch_up=False`` (a controller) skips deadlines that have
    already passed so the phase is kept and no burst of stale work is done. Either way every
    deadline not met on time is counted in ``stats.missed``.
    """

    def __init__(
        self,
        period: float,
        clock: MonotonicClock | FakeClock | None = None,
        catch_up: bool = False,
        miss_tolerance: float | None = None,
    ):
        if period <= 0:
            raise ValueError("period must be > 0")
        self.period = period
        self.clock = clock or MonotonicClock()
        self.catch_up = catch_up
        # a wake-up later than this counts as a missed deadline (default: half a period)
        self.miss_tolerance = 0.5 * period if miss_tolerance is None else miss_tolerance
        self.start = self.clock.now()
        self.k = 0
        self.stats = PacerStats()

    @property
    def deadline(self) -> float:
        return self.start + self.k * self.period

    def wait(self, io: Callable[[float], None] | None = None) -> float:
        """Block until the next deadline (running ``io(timeout)`` while waiting, if given).

        Returns the lateness of this wake-up in seconds."""
        self.k += 1
        now = self.clock.now()
        if now > self.deadline + self.miss_tolerance and not self.catch_up:
            skipped = int((now - self.deadline) // self.period) + 1
            self.stats.missed += skipped
            self.k += skipped
        served = False
        while True:
            remaining = self.deadline - self.clock.now()
            if remaining <= 0:
                if io is not None and not served:
                    io(0.0)  # running behind (catching up): still take what has arrived
                break
            if io is None:
                self.clock.sleep(remaining)
            else:
                io(remaining)
                served = True
        late = self.clock.now() - self.deadline
        if late > self.miss_tolerance:
            self.stats.missed += 1
        self.stats.ticks += 1
        self.stats.late_s.append(late)
        return late
