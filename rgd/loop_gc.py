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

    def idle(self, pacer, allowed: bool = True) -> None:
        """After an iteration of ``pacer``'s loop: a short pass every ``every`` iterations,
        when ``allowed`` and at least half of the period is still free."""
        free = pacer.deadline + 0.5 * pacer.period > pacer.clock.now()
        if allowed and free and pacer.k % self.every == 0:
            gc.collect(0)
            self.collections += 1

    def __exit__(self, *exc) -> None:
        gc.enable()
