"""Garbage collection in a real-time loop: off automatically, young passes only with room."""

from __future__ import annotations

import gc

from rgd.loop_gc import LoopGc
from rgd.timing import FakeClock, Pacer


def test_collects_only_every_n_with_room_and_restores():
    clock = FakeClock(0.0)
    pacer = Pacer(0.02, clock=clock)
    with LoopGc(every=2) as lg:
        assert not gc.isenabled()
        for _ in range(4):
            pacer.wait()
            lg.idle(pacer)  # on time: half the period is free
        assert lg.collections == 2
        pacer.wait()
        pacer.wait()
        clock.advance(0.015)  # 3/4 of the period used
        lg.idle(pacer)
        lg.idle(pacer, allowed=False)
        assert lg.collections == 2
    assert gc.isenabled()
