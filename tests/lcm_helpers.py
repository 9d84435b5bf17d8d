"""Test-side LCM peer: publish from this process, collect what the sim publishes."""

from __future__ import annotations

import select
import threading
import time
from collections import defaultdict

import lcm


class Peer:
    """An LCM handle serviced by a background thread, recording (rx_time, bytes) per channel."""

    def __init__(self, url: str, channels: tuple[str, ...]):
        self.lc = lcm.LCM(url)
        self._pub = lcm.LCM(url)  # publishing handle, separate from the receiving thread's
        self.rx: dict[str, list[tuple[float, bytes]]] = defaultdict(list)
        self._lock = threading.Lock()
        for ch in channels:
            self.lc.subscribe(ch, self._on)
        self._stop = False
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _on(self, channel: str, data: bytes) -> None:
        with self._lock:
            self.rx[channel].append((time.time(), data))

    def _run(self) -> None:
        fd = self.lc.fileno()
        while not self._stop:
            r, _, _ = select.select([fd], [], [], 0.05)
            if r:
                self.lc.handle()

    def publish(self, channel: str, data: bytes) -> None:
        self._pub.publish(channel, data)

    def messages(self, channel: str) -> list[tuple[float, bytes]]:
        with self._lock:
            return list(self.rx[channel])

    def close(self) -> None:
        self._stop = True
        self._t.join(timeout=1.0)
