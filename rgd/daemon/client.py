"""Client side of the daemon protocol: prompts, status and operator commands over LCM.

Used by ``rgd prompt``, ``rgd status``, ``rgd estop|reset|stop`` and by tests and tools.
"""

from __future__ import annotations

import json
import os
import socket
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field

import lcm_types as T
from rgd import protocol
from rgd.lcm_codec import try_decode

EVENT_NAMES = {
    T.prompt_event_t.ACCEPTED: "accepted",
    T.prompt_event_t.REJECTED: "rejected",
    T.prompt_event_t.STARTED: "started",
    T.prompt_event_t.FINISHED: "finished",
    T.prompt_event_t.PREEMPTED: "preempted",
}
STATE_NAMES = {0: "WAIT_STATE", 1: "STAND", 2: "IDLE", 3: "EXECUTE", 4: "DAMP"}


class NoDaemon(RuntimeError):
    def __init__(self, url: str):
        super().__init__(f"no rgd daemon answering on {url}")


class Client:
    """An LCM handle subscribed to the daemon's status and prompt events."""

    def __init__(self, url: str = protocol.DEFAULT_LCM_URL):
        self.url = url
        self.lc = protocol.open_lcm(url)
        self.events: list[T.prompt_event_t] = []
        self.statuses: list[T.status_t] = []
        self.lc.subscribe(protocol.PROMPT_EVENT, self._on_event)
        self.lc.subscribe(protocol.STATUS, self._on_status)

    def _on_event(self, ch: str, data: bytes) -> None:
        if (m := try_decode(T.prompt_event_t, data)) is not None:
            self.events.append(m)

    def _on_status(self, ch: str, data: bytes) -> None:
        if (m := try_decode(T.status_t, data)) is not None:
            self.statuses.append(m)

    def drain(self) -> None:
        """Handle everything already queued on the socket (possibly old messages)."""
        while self.lc.handle_timeout(0) > 0:
            pass

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.lc.handle_timeout(max(1, int(left * 1000)))

    def spin_until(self, pred, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not pred():
            left = end - time.monotonic()
            if left <= 0:
                return False
            self.lc.handle_timeout(max(1, min(50, int(left * 1000))))
        return True

    # ------------------------------------------------------------------ status
    def status(self, timeout: float = 1.5) -> T.status_t:
        """The next status the daemon publishes from now on."""
        self.drain()
        n = len(self.statuses)
        if not self.spin_until(lambda: len(self.statuses) > n, timeout):
            raise NoDaemon(self.url)
        return self.statuses[-1]

    # ------------------------------------------------------------------ control
    def control(self, command: int, expect, timeout: float = 2.0) -> T.status_t:
        """Send ``command`` (re-sent every 0.2 s) until a status satisfies ``expect``."""
        msg = T.control_t()
        msg.command = command
        msg.source = f"{os.environ.get('USER', 'user')}@{socket.gethostname()}"
        end = time.monotonic() + timeout
        self.drain()
        seen_any = False
        while time.monotonic() < end:
            msg.utime = time.time_ns() // 1000
            n = len(self.statuses)
            self.lc.publish(protocol.CONTROL, msg.encode())
            if self.spin_until(
                lambda n=n: len(self.statuses) > n and expect(self.statuses[-1]), 0.2
            ):
                return self.statuses[-1]
            seen_any = seen_any or len(self.statuses) > 0
        if not seen_any:
            raise NoDaemon(self.url)
        raise TimeoutError(f"daemon did not confirm (state {STATE_NAMES[self.statuses[-1].state]})")

    # ------------------------------------------------------------------ prompts
    def send_prompt(
        self,
        text: str,
        duration_s: float | None = None,
        prompt_id: str | None = None,
        raw_text: bytes | None = None,
        seed: int | None = None,
    ) -> str:
        """Publish a prompt; ``seed`` None: the daemon's own; ``raw_text`` sends arbitrary
        bytes as the text (for tests)."""
        pid = prompt_id or uuid.uuid4().hex[:12]
        msg = T.prompt_t()
        msg.utime = time.time_ns() // 1000
        msg.id = pid
        msg.text = text
        msg.duration_s = float(duration_s) if duration_s else 0.0
        msg.seed = -1 if seed is None else int(seed)
        data = msg.encode() if raw_text is None else _encode_raw_prompt(msg, raw_text)
        self.lc.publish(protocol.PROMPT, data)
        return pid

    def prompt_events(self, pid: str) -> list[T.prompt_event_t]:
        return [e for e in self.events if e.id == pid]

    def follow(
        self, pid: str, wait: bool, timeout: float, answer_timeout: float = 2.0
    ) -> Iterator[T.prompt_event_t]:
        """Yield this prompt's events until it is rejected, accepted (``wait=False``) or
        ended (``wait=True``). Raises NoDaemon / TimeoutError."""
        t0 = time.monotonic()
        seen = 0
        while True:
            evs = self.prompt_events(pid)
            for e in evs[seen:]:
                yield e
                name = EVENT_NAMES.get(e.kind)
                if name == "rejected" or (not wait and name == "accepted"):
                    return
                if name in ("finished", "preempted"):
                    return
            seen = len(evs)
            elapsed = time.monotonic() - t0
            if seen == 0 and elapsed > answer_timeout:
                raise NoDaemon(self.url)
            if elapsed > timeout:
                raise TimeoutError(f"prompt {pid}: no end after {timeout:g} s")
            self.lc.handle_timeout(50)


def _encode_raw_prompt(msg: T.prompt_t, text: bytes) -> bytes:
    import struct

    body = struct.pack(">q", msg.utime)
    for s in (msg.id.encode(), text):
        body += struct.pack(">I", len(s) + 1) + s + b"\0"
    body += struct.pack(">dq", msg.duration_s, msg.seed)
    return T.prompt_t._get_packed_fingerprint() + body


@dataclass
class PromptResult:
    prompt_id: str
    events: list[tuple[str, T.prompt_event_t]] = field(default_factory=list)

    @property
    def kinds(self) -> list[str]:
        return [k for k, _ in self.events]


def run_prompt(
    url: str,
    text: str,
    duration_s: float | None = None,
    wait: bool = False,
    timeout: float = 60.0,
    echo=print,
    seed: int | None = None,
    as_json: bool = False,
) -> PromptResult:
    """``rgd prompt``: send, report each event (a line of text, or of JSON), return them."""
    c = Client(url)
    time.sleep(0.05)  # let the subscription settle before the answer can come back
    pid = c.send_prompt(text, duration_s, seed=seed)
    res = PromptResult(pid)
    for e in c.follow(pid, wait, timeout):
        kind = EVENT_NAMES.get(e.kind, str(e.kind))
        res.events.append((kind, e))
        echo(json.dumps(event_dict(kind, e)) if as_json else describe_event(kind, e))
    return res


def event_dict(kind: str, e: T.prompt_event_t) -> dict:
    """One prompt event as a JSON-ready dict (``rgd prompt --json``): every field of the
    message, ``kind`` by name."""
    return {**{k: getattr(e, k) for k in e.__slots__}, "kind": kind}


def describe_event(kind: str, e: T.prompt_event_t) -> str:
    parts = [f"{kind:9s} prompt {e.id}"]
    if e.reason:
        parts.append(f"reason: {e.reason}")
    if kind != "rejected":
        parts.append(f"+{e.since_prompt_ms:.1f} ms")
    if kind == "accepted" and e.seed >= 0:
        parts.append(f"seed {e.seed}")
    if e.first_token_ms >= 0:
        parts.append(f"first token {e.first_token_ms:.1f} ms")
    if e.full_latent_ms >= 0:
        parts.append(f"full latent {e.full_latent_ms:.1f} ms")
    if e.motion_s > 0:
        parts.append(f"motion {e.motion_s:.1f} s")
    stages = [(n, v) for n, v in (("text", e.text_ms), ("generate", e.generate_ms),
              ("decode", e.decode_ms), ("retarget", e.retarget_ms)) if v > 0]  # fmt: skip
    if stages and kind in ("started", "finished"):
        parts.append(f"{e.pipeline}: " + ", ".join(f"{n} {v:.1f} ms" for n, v in stages))
    return " | ".join(parts)


def describe_status(s: T.status_t) -> str:
    rows = [
        ("state", s.state_name + (f" (fault: {s.fault_reason})" if s.fault_reason else "")),
        ("prompt", f"{s.prompt_id}: {s.prompt_text}" if s.prompt_id else "-"),
        ("loop rate", f"{s.loop_rate_hz:.1f} Hz"),
        ("jitter p99", f"{s.jitter_p99_ms:.3f} ms"),
        ("deadline misses", str(s.deadline_misses)),
        ("ticks", str(s.ticks)),
        ("state age", f"{s.state_age_ms:.1f} ms"),
        ("inference", f"{s.inference_ms:.2f} ms"),
        ("last transition", s.last_transition or "-"),
        ("generator", s.generator),
        ("prompts", f"{s.prompts_accepted} accepted, {s.prompts_rejected} rejected"),
        ("artifact", s.artifact),
        ("logging", s.logging),
    ]
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)
