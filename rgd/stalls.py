"""Why a real-time loop fell behind: when a gap between iterations is much longer than the
period, record how much of it the thread spent on the CPU and how much waiting in the
kernel's run queue (``/proc/thread-self/schedstat``, Linux), with the thread's user/system
split and page faults (``getrusage(RUSAGE_THREAD)``). User time means our own code was slow;
system time with page faults means the kernel was working for us (faults, reclaim); the run
queue means the machine did not give us a core; none of these means we were blocked (a lock,
the GIL, I/O).

The daemon and ``rgd sim`` both keep one, and report the stalls in their summaries.
"""

from __future__ import annotations

import os
import resource
from collections import deque
from dataclasses import dataclass

_SCHEDSTAT = "/proc/thread-self/schedstat"


def read_schedstat(fd: int | None) -> tuple[int, int] | None:
    """(ns on CPU, ns waiting to run) of the calling thread, or None where unavailable."""
    if fd is None:
        return None
    try:
        parts = os.pread(fd, 128, 0).split()
        return int(parts[0]), int(parts[1])
    except (OSError, ValueError, IndexError):
        return None


def _rusage() -> tuple[float, float, int, int] | None:
    """(user s, system s, minor faults, major faults) of the calling thread."""
    try:
        u = resource.getrusage(resource.RUSAGE_THREAD)
    except (AttributeError, OSError):
        return None
    return u.ru_utime, u.ru_stime, u.ru_minflt, u.ru_majflt


@dataclass(frozen=True)
class Stall:
    at_s: float  # loop time when the late iteration started
    gap_ms: float  # time since the previous iteration
    cpu_ms: float | None  # of it, on the CPU
    runq_ms: float | None  # of it, runnable but not running
    sys_ms: float | None = None  # of the CPU time, in the kernel
    minflt: int | None = None
    majflt: int | None = None

    def as_dict(self) -> dict:
        r = lambda v: None if v is None else round(v, 1)  # noqa: E731
        return {"at_s": round(self.at_s, 3), "gap_ms": r(self.gap_ms),
                "cpu_ms": r(self.cpu_ms), "sys_ms": r(self.sys_ms), "runq_ms": r(self.runq_ms),
                "minflt": self.minflt, "majflt": self.majflt}  # fmt: skip


class StallRecorder:
    """Call ``mark(now)`` once per iteration from the loop's own thread."""

    def __init__(self, period_s: float, factor: float = 5.0, keep: int = 200):
        self.threshold = factor * period_s
        self.stalls: deque[Stall] = deque(maxlen=keep)
        self.count = 0
        self._fd: int | None = None
        self._prev_t: float | None = None
        self._prev_stat: tuple[int, int] | None = None
        self._prev_ru: tuple[float, float, int, int] | None = None
        self._t0 = 0.0

    def start(self, now: float) -> None:
        """Open the thread's schedstat (the thread that will call ``mark``)."""
        try:
            self._fd = os.open(_SCHEDSTAT, os.O_RDONLY)
        except OSError:
            self._fd = None
        self._t0 = now
        self._prev_t, self._prev_stat, self._prev_ru = now, read_schedstat(self._fd), _rusage()

    def mark(self, now: float) -> Stall | None:
        if self._prev_t is None:
            self.start(now)
            return None
        stat, ru = read_schedstat(self._fd), _rusage()
        gap = now - self._prev_t
        stall = None
        if gap > self.threshold:
            stall = self._stall(gap, stat, ru)
            self.stalls.append(stall)
            self.count += 1
        self._prev_t, self._prev_stat, self._prev_ru = now, stat, ru
        return stall

    def _stall(self, gap: float, stat, ru) -> Stall:
        cpu = runq = sys_ms = minflt = majflt = None
        if stat is not None and self._prev_stat is not None:
            cpu = (stat[0] - self._prev_stat[0]) / 1e6
            runq = (stat[1] - self._prev_stat[1]) / 1e6
        if ru is not None and self._prev_ru is not None:
            sys_ms = (ru[1] - self._prev_ru[1]) * 1e3
            minflt, majflt = ru[2] - self._prev_ru[2], ru[3] - self._prev_ru[3]
        return Stall(self._prev_t - self._t0, gap * 1e3, cpu, runq, sys_ms, minflt, majflt)

    def summary(self) -> dict:
        worst = sorted(self.stalls, key=lambda s: s.gap_ms, reverse=True)[:10]
        return {"count": self.count, "threshold_ms": round(self.threshold * 1e3, 1),
                "worst": [s.as_dict() for s in worst]}  # fmt: skip

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
