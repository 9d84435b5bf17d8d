"""Garbage collection kept out of real-time loops (the daemon's and ``rgd sim``'s).

Python's automatic collector runs whenever allocations pass a threshold, and a full
collection of a process holding torch or MuJoCo takes tens of milliseconds, landing at a
random tick. Inside ``LoopGc`` the start-up heap is frozen (never scanned again), automatic
collection is off, and the loop asks for a young-generation pass only when the rest of its
period is free.
"""

from __future__ import annotations

import gc


class LoopGc:
    def __init__(self, every: int = 50):
        self.every = every
        self.collections = 0

    def __enter__(self) -> LoopGc:
        gc.collect()
        gc.freeze()
        gc.disable()
        return self

    def idle(self, k: int, free: bool) -> None:
        """At iteration ``k``; ``free``: the rest of the period can afford a short pass."""
        if free and k % self.every == 0:
            gc.collect(0)
            self.collections += 1

    def __exit__(self, *exc) -> None:
        gc.enable()
