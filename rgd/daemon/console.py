"""The daemon's console log: lines go through a bounded queue to a writer thread, so a slow
or blocked stderr (a full pipe nobody reads) can never stall the control loop; a flood of
lines is rate-limited and the suppressed count reported."""

from __future__ import annotations

import queue
import sys
import threading
import time


class Console:
    def __init__(self, stream=None, rate_hz: float = 20.0, burst: int = 40, maxsize: int = 1000):
        self.stream = stream or sys.stderr
        self.rate, self.burst = rate_hz, float(burst)
        self.tokens, self.t = float(burst), time.monotonic()
        self.suppressed = 0
        self._q: queue.Queue = queue.Queue(maxsize=maxsize)
        self._thread = threading.Thread(target=self._run, name="rgd-console", daemon=True)
        self._thread.start()

    def __call__(self, msg: str) -> None:
        now = time.monotonic()
        self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
        self.t = now
        if self.tokens < 1.0:
            self.suppressed += 1
            return
        self.tokens -= 1.0
        if self.suppressed:
            msg = f"({self.suppressed} lines suppressed) {msg}"
            self.suppressed = 0
        try:
            self._q.put_nowait(f"[rgd serve {time.strftime('%H:%M:%S')}] {msg}\n")
        except queue.Full:
            self.suppressed += 1

    def _run(self) -> None:
        while True:
            line = self._q.get()
            if line is None:
                return
            try:
                self.stream.write(line)
                self.stream.flush()
            except (OSError, ValueError):
                return

    def close(self, timeout: float = 2.0) -> None:
        """Flush what is queued (bounded wait) and stop the writer."""
        try:
            self._q.put(None, timeout=timeout)
        except queue.Full:
            return
        self._thread.join(timeout)


_console: Console | None = None


def log(msg: str) -> None:
    global _console
    if _console is None:
        _console = Console()
    _console(msg)


def close() -> None:
    global _console
    if _console is not None:
        _console.close()
        _console = None
