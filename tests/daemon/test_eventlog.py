"""The session recorder: readable by lcm's EventLog, survives a full disk."""

from __future__ import annotations

import time

import lcm

from rgd.daemon.eventlog import EventLogWriter


def test_writes_readable_lcm_log(tmp_path):
    w = EventLogWriter(tmp_path / "s.lcmlog")
    for i in range(100):
        w.write("G1_LOWSTATE", bytes([i % 256]) * 50, utime=1000 + i)
    w.close()
    assert w.status == "ok" and w.written == 100
    log = lcm.EventLog(str(tmp_path / "s.lcmlog"), "r")
    events = list(log)
    assert len(events) == 100
    assert events[5].channel == "G1_LOWSTATE" and events[5].timestamp == 1005


def test_disk_full_stops_logging_without_blocking():
    w = EventLogWriter("/dev/full")
    t0 = time.monotonic()
    for _ in range(2000):
        w.write("X", b"y" * 1000)
    assert time.monotonic() - t0 < 1.0  # writes never wait for the disk
    for _ in range(100):
        if w.status != "ok":
            break
        time.sleep(0.01)
    assert w.status.startswith("stopped") and "space" in w.status
    w.close()


def test_off_when_no_path():
    w = EventLogWriter(None)
    w.write("X", b"1")
    assert w.status == "off"
    w.close()
