"""Session recording: every LCM message the daemon sees or sends, in lcm's EventLog format
(readable by lcm-logplayer, lcm-spy and ``rgd replay``), written by its own thread so a slow
or full disk never stalls the control loop."""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from pathlib import Path

import lcm


class EventLogWriter:
    """Bounded queue + writer thread. ``status`` is "ok", "off" or why logging stopped."""

    def __init__(self, path: str | Path | None, max_queue: int = 20_000):
        self.path = Path(path) if path else None
        self.status = "off"
        self.written = 0
        self.dropped = 0
        self._q: queue.Queue = queue.Queue(maxsize=max_queue)
        self._thread: threading.Thread | None = None
        if self.path is None:
            return
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._log = lcm.EventLog(str(self.path), "w", overwrite=True)
        except (OSError, ValueError) as e:
            self.status = f"stopped: cannot open {self.path}: {e}"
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
        while True:
            item = self._q.get()
            if item is None:
                break
            try:
                self._log.write_event(*item)
                self.written += 1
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
