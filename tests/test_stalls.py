"""Stall attribution from the thread's schedstat: a busy gap is CPU, a sleeping gap is not."""

from __future__ import annotations

import time

import pytest

from rgd.stalls import StallRecorder, read_schedstat


def _spin(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def test_short_gaps_are_not_stalls():
    r = StallRecorder(period_s=0.01, factor=5.0)
    for k in range(5):
        r.mark(k * 0.01)
    assert r.count == 0 and r.summary()["threshold_ms"] == 50.0


def test_busy_gap_counts_as_cpu_and_sleep_as_neither(tmp_path):
    r = StallRecorder(period_s=0.002, factor=10.0)
    r.start(time.monotonic())
    if read_schedstat(r._fd) is None:
        pytest.skip("no /proc/thread-self/schedstat on this kernel")
    _spin(0.08)
    busy = r.mark(time.monotonic())
    time.sleep(0.08)
    idle = r.mark(time.monotonic())
    r.close()
    assert busy is not None and idle is not None and r.count == 2
    assert busy.cpu_ms + busy.runq_ms > 0.5 * busy.gap_ms  # running or waiting for a core
    assert idle.cpu_ms < 0.25 * idle.gap_ms  # asleep: neither on the CPU nor runnable
    worst = r.summary()["worst"]
    assert len(worst) == 2 and worst[0]["gap_ms"] >= worst[1]["gap_ms"]
