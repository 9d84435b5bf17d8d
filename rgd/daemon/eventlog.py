"""Session recording: every LCM message the daemon sees or sends, in lcm's log file format
(readable by lcm-logplayer, lcm-spy, ``lcm.EventLog`` and ``rgd replay``), written by its own
thread so a slow or full disk never stalls the control loop.

Why not ``lcm.EventLog(..., "w")``: its ``write_event`` keeps the GIL while ``fwrite`` waits on
the disk, so a write held up by writeback froze the control loop and the receive thread with
it (the daemon then missed 100+ ms of lowstates). Python's file objects release the GIL around
the ``write`` system call, so here a slow disk only delays the writer thread.
"""

from __future__ import annotations

import contextlib
import queue
import struct
import threading
import time
from pathlib import Path

LCM_SYNC_WORD = 0xEDA1DA01
_HEADER = struct.Struct(">IqqII")  # sync, event number, utime, channel length, data length


class LcmLogFile:
    """Appends events in the LCM log format (big-endian header, channel, payload)."""

    def __init__(self, path: str | Path, buffer_bytes: int = 1 << 16):
        self._f = open(path, "wb", buffering=buffer_bytes)  # noqa: SIM115 (closed in close())
        self.events = 0

    def write_event(self, utime: int, channel: str, data: bytes) -> None:
        ch = channel.encode()
        self._f.write(_HEADER.pack(LCM_SYNC_WORD, self.events, utime, len(ch), len(data)))
        self._f.write(ch)
        self._f.write(data)
        self.events += 1

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()


class EventLogWriter:
    """Bounded queue + writer thread. ``status`` is "ok", "off" or why logging stopped."""

    def __init__(
        self, path: str | Path | None, max_queue: int = 20_000, flush_every_s: float = 0.5
    ):
        self.path = Path(path) if path else None
        self.status = "off"
        self.written = 0
        self.dropped = 0
        self.flush_every_s = flush_every_s
        self._q: queue.Queue = queue.Queue(maxsize=max_queue)
        self._thread: threading.Thread | None = None
        if self.path is None:
            return
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._log = LcmLogFile(self.path)
        except OSError as e:
            self.status = f"stopped: cannot open {self.path}: {e.strerror or e}"
            return
        self.status = "ok"
        self._thread = threading.Thread(target=self._run, name="rgd-eventlog", daemon=True)
        self._thread.start()

    def write(self, channel: str, data: bytes, utime: int | None = None) -> None:
        """Queue one event (never blocks; counts drops when the writer falls behind)."""
        if self.status != "ok":
            return
        try:
            self._q.put_nowait((utime or time.time_ns() // 1000, channel, data))
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        last_flush = time.monotonic()
        while True:
            try:
                item = self._q.get(timeout=self.flush_every_s)
            except queue.Empty:
                item = ()
            if item is None:
                break
            try:
                if item:
                    self._log.write_event(*item)
                    self.written += 1
                if time.monotonic() - last_flush >= self.flush_every_s:
                    self._log.flush()  # what is on disk is never more than ~0.5 s behind
                    last_flush = time.monotonic()
            except OSError as e:
                self.status = f"stopped: {e.strerror or e}"
                break
        try:
            self._log.close()
        except OSError as e:
            if self.status == "ok":
                self.status = f"stopped: {e.strerror or e}"

    def close(self, timeout: float = 5.0) -> None:
        if self._thread is None:
            return
        with contextlib.suppress(queue.Full):
            self._q.put(None, timeout=timeout)
        self._thread.join(timeout=timeout)
        self._thread = None
