"""Prompt intake: every bad class rejected with a reason, good prompts normalised."""

from __future__ import annotations

import pytest

import lcm_types as T
from rgd.daemon.client import _encode_raw_prompt
from rgd.daemon.prompts import PromptGate, PromptRejected, TokenBucket, decode_prompt


def raw(text: str | bytes, pid: str = "p1", duration: float = 0.0, seed: int = -1) -> bytes:
    m = T.prompt_t()
    m.utime, m.id, m.duration_s, m.seed = 1, pid, duration, seed
    if isinstance(text, bytes):
        return _encode_raw_prompt(m, text)
    m.text = text
    return m.encode()


def gate(**kw) -> PromptGate:
    args = dict(max_chars=500, rate_hz=5.0, burst=10, queue_size=4, max_duration_s=30.0)
    args.update(kw)
    return PromptGate(**args)


@pytest.mark.parametrize(
    "data,reason",
    [
        (raw(""), "empty"),
        (raw("   \t "), "empty"),
        (raw("x" * 501), "at most 500"),
        (raw("wave\x07 your hand"), "control characters"),
        (raw("wave\x1b[31m red"), "control characters"),
        (raw(b"wave \xff\xfe hand"), "not valid UTF-8"),
        (raw(b"\xc3\x28"), "not valid UTF-8"),
        (raw("1234 !!!"), "no words"),
        (raw("walk", duration=99.0), "exceeds"),
        (b"\x00" * 40, "fingerprint"),
        (raw("walk forward")[:14], "truncated"),
    ],
    ids=[
        "empty",
        "blank",
        "too_long",
        "bell",
        "escape",
        "bad_utf8",
        "bad_utf8_2",
        "no_words",
        "too_long_duration",
        "garbage",
        "truncated",
    ],
)
def test_bad_prompts_rejected_with_reason(data, reason):
    g = gate()
    with pytest.raises(PromptRejected, match=reason):
        g.admit(data, 0.0)
    assert g.rejected == 1 and g.accepted == 0


def test_rejection_carries_prompt_id():
    with pytest.raises(PromptRejected) as e:
        gate().admit(raw("", pid="abc"), 0.0)
    assert e.value.prompt_id == "abc"


def test_good_prompts_accepted_and_normalised():
    g = gate()
    p = g.admit(raw("  do a   backflip\n", duration=3.0), 1.0)
    assert p.text == "do a backflip" and p.duration_s == 3.0 and p.rx_time == 1.0
    for text in (
        "Saluda con la mano derecha",
        "踊って",
        "wave 👋 hello",
        "x; DROP TABLE robots;--",
        "$(rm -rf /) jump",
    ):
        assert g.admit(raw(text), 2.0).text == text
    assert g.admit(raw("walk"), 3.0).duration_s is None


def test_flood_rejected_but_sustained_rate_passes():
    g = gate()
    results = []
    for i in range(100):  # 100 prompts within one second
        try:
            g.admit(raw("walk", pid=str(i)), i * 0.01)
            results.append(True)
        except PromptRejected as e:
            assert "flood" in e.reason
            results.append(False)
    assert 10 <= sum(results) <= 16
    assert g.admit(raw("walk"), 10.0)  # later, the bucket has refilled


def test_queue_bound():
    g = gate(queue_size=2)
    g.admit(raw("walk"), 0.0, waiting=1)
    with pytest.raises(PromptRejected, match="queue full"):
        g.admit(raw("walk"), 0.1, waiting=2)


def test_token_bucket():
    b = TokenBucket(rate=2.0, burst=2)
    assert b.allow(0.0) and b.allow(0.0) and not b.allow(0.0)
    assert b.allow(0.5) and not b.allow(0.5)


def test_strict_decode_matches_lcm_for_valid_input():
    p = decode_prompt(raw("kick with the left leg", pid="k", duration=2.5), 0.0)
    m = T.prompt_t.decode(raw("kick with the left leg", pid="k", duration=2.5))
    assert (p.id, p.text, p.duration_s) == (m.id, m.text, m.duration_s)


@pytest.mark.parametrize("seed,expect", [(-1, None), (-5, None), (0, 0), (7, 7), (2**40, 2**40)])
def test_prompt_seed_decoded_negative_means_the_daemons(seed, expect):
    p = decode_prompt(raw("walk forward", seed=seed), 0.0)
    assert p.seed == expect
    assert gate().admit(raw("  walk   forward ", seed=seed), 0.0).seed == expect


def test_raw_prompt_carries_the_seed():
    m = T.prompt_t()
    m.utime, m.id, m.seed = 1, "s", 11
    assert decode_prompt(_encode_raw_prompt(m, b"walk"), 0.0).seed == 11
