"""The daemon's LCM link: a receive thread on the LCM file descriptor, so the control loop
never blocks on the network. Implements ``rgd.robot.Robot`` for the control loop.

The thread keeps only the freshest lowstate (raw bytes and arrival time; decoding happens
in the loop, once per tick), queues prompts and operator commands, and watches the command
channel for a second controller.
"""

from __future__ import annotations

import collections
import os
import select
import threading
import time
from collections.abc import Callable

import lcm_types as T
from rgd import protocol
from rgd.lcm_codec import decode, encode, try_decode
from rgd.robot import LowCmd, LowState
from rgd.stalls import StallRecorder


def new_source_id() -> int:
    """A random, positive 63-bit id for this controller session."""
    return int.from_bytes(os.urandom(8), "big") & 0x7FFF_FFFF_FFFF_FFFF or 1


def commanding_controller(url: str, listen_s: float) -> int | None:
    """The source id of a controller already sending lowcmd on ``url`` (None if none in
    ``listen_s``). Needs only LCM: ``rgd serve`` asks before it imports torch or starts a sim,
    so a refused start costs the running robot nothing."""
    lc = protocol.open_lcm(url)
    seen: list[int] = []

    def on_cmd(_channel: str, data: bytes) -> None:
        msg = try_decode(T.lowcmd_t, data)
        if msg is not None:
            seen.append(msg.source_id)

    sub = lc.subscribe(protocol.LOWCMD, on_cmd)
    try:
        end = time.monotonic() + listen_s
        while not seen and (left := end - time.monotonic()) > 0:
            lc.handle_timeout(max(1, int(left * 1e3)))
    finally:
        lc.unsubscribe(sub)
    return seen[0] if seen else None


class LcmLink:
    """LCM transport for ``rgd serve``."""

    def __init__(
        self,
        url: str,
        source_id: int,
        clock: Callable[[], float] = time.monotonic,
        log: Callable[[str, bytes], None] | None = None,
    ):
        self.url = url
        self.source_id = source_id
        self.clock = clock
        self._log = log
        self.lc = protocol.open_lcm(url)
        self._lock = threading.Lock()
        self._state_raw: bytes | None = None
        self.state_rx_time = float("nan")
        self.states_received = 0
        self.states_undecodable = 0
        self.last_state_seq = -1
        self.seq_regressions = 0
        self.last_regression_time = float("nan")
        self.state_one_way_ms: collections.deque = collections.deque(maxlen=5000)
        self.prompts: collections.deque = collections.deque(maxlen=1000)
        self.controls: collections.deque = collections.deque(maxlen=100)
        self.foreign_cmd_time = float("nan")
        self.foreign_source = 0
        self.undecodable: dict[str, int] = collections.Counter()
        # gaps of 10+ lowstate periods (2 ms) seen by the receive thread (see rgd.stalls)
        self.rx_stalls = StallRecorder(0.002, factor=10.0)
        for ch, fn in (
            (protocol.LOWSTATE, self._on_state),
            (protocol.LOWCMD, self._on_cmd),
            (protocol.PROMPT, self._on_prompt),
            (protocol.CONTROL, self._on_control),
            (protocol.SIM_TRUTH, self._on_passive),
        ):
            self.lc.subscribe(ch, fn)
        self._stop = False
        self._thread = threading.Thread(target=self._run, name="rgd-lcm-rx", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ receive thread
    def _run(self) -> None:
        fd = self.lc.fileno()
        while not self._stop:
            ready, _, _ = select.select([fd], [], [], 0.05)
            if ready:
                try:
                    self.lc.handle()
                except OSError:
                    continue

    def _record(self, channel: str, data: bytes) -> None:
        if self._log is not None:
            self._log(channel, data)

    def _on_state(self, channel: str, data: bytes) -> None:
        now = self.clock()
        self.rx_stalls.mark(now)
        self._record(channel, data)
        msg = try_decode(T.lowstate_t, data)
        if msg is None:
            self.states_undecodable += 1
            return
        with self._lock:
            if msg.seq < self.last_state_seq:
                self.seq_regressions += 1
                self.last_regression_time = now
            self.last_state_seq = msg.seq
            self._state_raw = data
            self.state_rx_time = now
            self.states_received += 1
            self.state_one_way_ms.append((time.time_ns() // 1000 - msg.utime) / 1e3)

    def _on_cmd(self, channel: str, data: bytes) -> None:
        msg = try_decode(T.lowcmd_t, data)
        if msg is None:
            return
        if msg.source_id != self.source_id:
            self._record(channel, data)
            with self._lock:
                self.foreign_cmd_time = self.clock()
                self.foreign_source = msg.source_id

    def _on_prompt(self, channel: str, data: bytes) -> None:
        self._record(channel, data)
        self.prompts.append((self.clock(), data))

    def _on_control(self, channel: str, data: bytes) -> None:
        self._record(channel, data)
        msg = try_decode(T.control_t, data)
        if msg is None:
            self.undecodable[channel] += 1
            return
        self.controls.append((self.clock(), msg))

    def _on_passive(self, channel: str, data: bytes) -> None:
        self._record(channel, data)

    # ------------------------------------------------------------------ Robot interface
    def read_state(self) -> LowState | None:
        with self._lock:
            raw, rx = self._state_raw, self.state_rx_time
        if raw is None:
            return None
        st = decode(raw, LowState)
        st.rx_time = rx
        return st

    def send(self, cmd: LowCmd) -> None:
        cmd.source_id = self.source_id
        self.publish(protocol.LOWCMD, encode(cmd))

    # ------------------------------------------------------------------ publishing
    def publish(self, channel: str, data: bytes) -> None:
        self.lc.publish(channel, data)
        self._record(channel, data)

    def publish_msg(self, channel: str, msg) -> None:
        self.publish(channel, msg.encode())

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=1.0)
