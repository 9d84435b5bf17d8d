"""Prompt intake: strict decoding, validation, flood control and the bounded queue.

Every refusal has a reason that goes back to the client in a ``prompt_event_t``. Invalid
UTF-8 is caught by decoding the text bytes strictly (lcm's generated decoder would silently
replace them).
"""

from __future__ import annotations

import io
import struct
import unicodedata
from dataclasses import dataclass, replace

import lcm_types as T


@dataclass(frozen=True)
class Prompt:
    id: str
    text: str
    duration_s: float | None
    utime: int
    rx_time: float
    seed: int | None = None  # None: the daemon's own seed (``rgd serve --seed``)


class PromptRejected(ValueError):
    def __init__(self, reason: str, prompt_id: str = ""):
        super().__init__(reason)
        self.reason = reason
        self.prompt_id = prompt_id


def decode_prompt(data: bytes, rx_time: float) -> Prompt:
    """Decode ``prompt_t`` bytes, refusing anything that is not well-formed UTF-8."""
    buf = io.BytesIO(data)
    if buf.read(8) != T.prompt_t._get_packed_fingerprint():
        raise PromptRejected("not a prompt_t message (wrong fingerprint)")
    try:
        (utime,) = struct.unpack(">q", buf.read(8))
        pid = _read_string(buf, "id")
        text = _read_string(buf, "text", prompt_id=pid)
        (duration, seed) = struct.unpack(">dq", buf.read(16))
    except struct.error:
        raise PromptRejected("truncated prompt_t message") from None
    dur = duration if duration > 0 else None
    return Prompt(pid, text, dur, utime, rx_time, seed if seed >= 0 else None)


def _read_string(buf: io.BytesIO, field: str, prompt_id: str = "") -> str:
    (n,) = struct.unpack(">I", buf.read(4))
    raw = buf.read(n)
    if len(raw) != n or n == 0:
        raise PromptRejected(f"truncated {field}", prompt_id)
    try:
        return raw[:-1].decode("utf-8")
    except UnicodeDecodeError:
        raise PromptRejected(f"{field} is not valid UTF-8", prompt_id) from None


def check_text(text: str, max_chars: int) -> str:
    """The prompt, whitespace-normalised, or ``PromptRejected`` with the reason."""
    if any(unicodedata.category(c) == "Cc" and c not in "\t\n" for c in text):
        raise PromptRejected("prompt contains control characters")
    if any(unicodedata.category(c) in ("Cs", "Co", "Cn") for c in text):
        raise PromptRejected("prompt contains unassigned or surrogate code points")
    clean = " ".join(text.split())
    if not clean:
        raise PromptRejected("empty prompt")
    if len(clean) > max_chars:
        raise PromptRejected(f"prompt is {len(clean)} characters; at most {max_chars}")
    if not any(c.isalpha() for c in clean):
        raise PromptRejected("prompt has no words")
    return clean


class TokenBucket:
    """Flood control: ``rate`` prompts per second sustained, ``burst`` at once."""

    def __init__(self, rate: float, burst: int):
        self.rate, self.burst = rate, float(burst)
        self.tokens = float(burst)
        self.t = None

    def allow(self, now: float) -> bool:
        if self.t is not None:
            self.tokens = min(self.burst, self.tokens + (now - self.t) * self.rate)
        self.t = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


class PromptGate:
    """Validates prompts against the text rules, flood control and the queue bound."""

    def __init__(
        self, max_chars: int, rate_hz: float, burst: int, queue_size: int, max_duration_s: float
    ):
        self.max_chars = max_chars
        self.max_duration_s = max_duration_s
        self.bucket = TokenBucket(rate_hz, burst)
        self.queue_size = queue_size
        self.accepted = 0
        self.rejected = 0

    def admit(
        self, data: bytes, rx_time: float, waiting: int = 0, refuse: str | None = None
    ) -> Prompt:
        """Accept one raw prompt (``waiting`` are already queued), or raise
        ``PromptRejected`` with the reason; ``refuse`` rejects a well-formed prompt for a
        reason the caller knows (e.g. the robot is in damping)."""
        try:
            p = decode_prompt(data, rx_time)
            if refuse:
                raise PromptRejected(refuse, p.id)
            p = self._check(p, waiting)
        except PromptRejected:
            self.rejected += 1
            raise
        self.accepted += 1
        return p

    def _check(self, p: Prompt, waiting: int) -> Prompt:
        try:
            if not self.bucket.allow(p.rx_time):
                raise PromptRejected("too many prompts (flood control)")
            text = check_text(p.text, self.max_chars)
            if p.duration_s is not None and p.duration_s > self.max_duration_s:
                raise PromptRejected(
                    f"duration {p.duration_s:g} s exceeds the {self.max_duration_s:g} s limit"
                )
            if waiting >= self.queue_size:
                raise PromptRejected(f"queue full ({self.queue_size} prompts waiting)")
        except PromptRejected as e:
            e.prompt_id = p.id
            raise
        return replace(p, text=text)
