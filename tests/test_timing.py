"""Fixed-rate pacing against absolute deadlines, with a fake clock."""

from __future__ import annotations

import pytest

from rgd.timing import FakeClock, Pacer


def test_deadlines_do_not_drift():
    clock = FakeClock(100.0)
    p = Pacer(0.02, clock=clock)
    for k in range(1, 1001):
        clock.advance(0.007)  # work that takes 7 ms
        p.wait()
        assert clock.now() == pytest.approx(100.0 + k * 0.02, abs=1e-9)
    assert p.stats.missed == 0


def test_overrun_counted_and_phase_kept():
    clock = FakeClock(0.0)
    p = Pacer(0.02, clock=clock)
    p.wait()  # t = 0.02
    clock.advance(0.065)  # a 65 ms stall: deadlines 0.04, 0.06, 0.08 pass
    p.wait()
    assert p.stats.missed == 3
    assert clock.now() == pytest.approx(0.10)  # next deadline on the original grid
    p.wait()
    assert clock.now() == pytest.approx(0.12)


def test_catch_up_runs_late_ticks_back_to_back():
    clock = FakeClock(0.0)
    p = Pacer(0.002, clock=clock, catch_up=True)
    p.wait()
    clock.advance(0.0095)
    late = [p.wait() for _ in range(5)]
    assert late[0] > 0.005
    assert p.stats.missed >= 3  # every late wake-up is counted
    assert clock.now() == pytest.approx(0.012)  # caught up with the grid


def test_late_ticks_still_service_io():
    """An emulator catching up after a freeze must still read what arrived meanwhile (else a
    frozen sim times its own motors out on commands that sat unread in the socket)."""
    clock = FakeClock(0.0)
    p = Pacer(0.002, clock=clock, catch_up=True)
    calls = []
    p.wait(io=lambda t: (calls.append(t), clock.sleep(t)))
    clock.advance(0.05)  # frozen for 25 ticks
    calls.clear()
    for _ in range(3):
        p.wait(io=calls.append)
    assert calls == [0.0, 0.0, 0.0]  # one non-blocking poll per late tick


def test_io_callback_used_while_waiting():
    clock = FakeClock(0.0)
    calls = []

    def io(timeout):
        calls.append(timeout)
        clock.sleep(min(timeout, 0.003))

    p = Pacer(0.01, clock=clock)
    p.wait(io)
    assert len(calls) == 4 and clock.now() == pytest.approx(0.01)


def test_bad_period():
    with pytest.raises(ValueError):
        Pacer(0.0)
