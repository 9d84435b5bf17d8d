"""The session recorder: readable by lcm's EventLog, survives a full disk, and a disk that
blocks holds up only its own thread (never the GIL)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import lcm

from rgd.daemon.eventlog import EventLogWriter
from tests.conftest import REPO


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
    assert [e.eventnum for e in events] == list(range(100))
    assert events[99].data == bytes([99]) * 50


def test_flushes_while_running(tmp_path):
    """A crash loses at most the last flush interval, not the whole buffer."""
    w = EventLogWriter(tmp_path / "s.lcmlog", flush_every_s=0.05)
    w.write("G1_LOWCMD", b"abc", utime=7)
    deadline = time.monotonic() + 5.0
    while (tmp_path / "s.lcmlog").stat().st_size == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert (tmp_path / "s.lcmlog").stat().st_size == 28 + len("G1_LOWCMD") + 3
    w.close()


_BLOCKED_DISK = textwrap.dedent(
    """
    import os, time
    from rgd.daemon.eventlog import EventLogWriter
    fifo = os.path.join({tmp!r}, "blocked")
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # open, never read: writes block
    w = EventLogWriter(fifo, flush_every_s=0.01)
    for _ in range(400):
        w.write("G1_LOWSTATE", b"x" * 1000)
    time.sleep(0.5)  # the writer is now stuck in write() on the full pipe
    n, t0 = 0, time.monotonic()
    while time.monotonic() - t0 < 0.3:
        n += 1  # Python keeps running only if the blocked writer released the GIL
    print(n, w.written)
    """
)


def test_blocked_disk_does_not_hold_the_gil(tmp_path):
    r = subprocess.run([sys.executable, "-c", _BLOCKED_DISK.format(tmp=str(tmp_path))],
                       capture_output=True, text=True, timeout=60, cwd=REPO)  # fmt: skip
    assert r.returncode == 0, r.stderr
    spins, written = map(int, r.stdout.split())
    assert written < 400  # the writer really is blocked on the pipe
    assert spins > 1000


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


def test_a_session_cut_to_a_window_keeps_only_what_was_logged_in_it(tmp_path):
    import lcm_types as T
    from rgd import protocol
    from rgd.daemon.replay import read_log

    w = EventLogWriter(tmp_path / "s.lcmlog")
    for i in range(10):
        st = T.status_t()
        st.seq, st.state_name = i, "IDLE" if i < 6 else "DAMP"
        w.write(protocol.STATUS, st.encode(), utime=1000 + 100 * i)
    w.write("UNKNOWN", b"x", utime=1200)
    w.close()
    s = read_log(tmp_path / "s.lcmlog")
    cut = s.before(1600)
    assert [m.seq for m in cut.of(protocol.STATUS)] == list(range(6))
    assert cut.stamps[protocol.STATUS][-1] == 1500 and cut.counts[protocol.STATUS] == 6
    assert len(s.of(protocol.STATUS)) == 10  # the original is untouched
    mid = s.between(1300, 1600)
    assert [m.seq for m in mid.of(protocol.STATUS)] == [3, 4, 5]
    assert mid.counts[protocol.STATUS] == 3 and mid.first_stamp(protocol.STATUS) == 1300
    assert s.between(1750).counts[protocol.STATUS] == 2 and s.first_stamp("UNKNOWN") is None
