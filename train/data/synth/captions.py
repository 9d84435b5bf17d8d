"""Captions for rgd-synth clips: varied sentences from verb phrases, and their mirror images.

A family describes a clip with verb phrases in the base form ("wave {their} right hand");
this module turns them into sentences of several kinds (third person, progressive,
imperative, with different subjects) and picks distinct ones per clip. Mirroring a clip swaps
left and right (and clockwise and counterclockwise) in its captions, as HumanML3D does.
"""

from __future__ import annotations

import re

import numpy as np

SUBJECTS = (
    ("a person", "their"),
    ("a man", "his"),
    ("a woman", "her"),
    ("someone", "their"),
    ("the person", "their"),
    ("a figure", "their"),
    ("the man", "his"),
    ("a human", "their"),
)
_DOUBLE = {
    "run",
    "hop",
    "jog",
    "step",
    "clap",
    "skip",
    "spin",
    "stop",
    "sit",
    "squat",
    "trot",
    "swing",
}
_NO_DOUBLE_ING = {"swing"}
_ES = ("s", "sh", "ch", "x", "z", "o")
_SWAP = {
    "left": "right",
    "right": "left",
    "clockwise": "counterclockwise",
    "counterclockwise": "clockwise",
    "counter-clockwise": "clockwise",
    "anticlockwise": "clockwise",
}
_SWAP_RE = re.compile(
    r"\b(counter-clockwise|counterclockwise|anticlockwise|clockwise|left|right)\b", re.I
)


def third_person(verb: str) -> str:
    if verb == "be":
        return "is"
    if verb == "have":
        return "has"
    if verb.endswith("y") and verb[-2:-1] not in "aeiou":
        return verb[:-1] + "ies"
    return verb + ("es" if verb.endswith(_ES) else "s")


def gerund(verb: str) -> str:
    if verb in _DOUBLE and verb not in _NO_DOUBLE_ING:
        return verb + verb[-1] + "ing"
    if verb.endswith("ie"):
        return verb[:-2] + "ying"
    if verb.endswith("e") and not verb.endswith(("ee", "ye", "oe")):
        return verb[:-1] + "ing"
    return verb + "ing"


def _conj(phrase: str, form) -> str:
    """Conjugate the first verb of each ``and``/``then`` clause of a base-form phrase."""
    parts = re.split(r"(\b(?:and then|and|then)\b\s+)", phrase)
    out = []
    for p in parts:
        if re.fullmatch(r"\b(?:and then|and|then)\b\s+", p or "") or not p:
            out.append(p)
            continue
        w, _, rest = p.partition(" ")
        tail = w[len(w.rstrip(",.;")) :]
        out.append(form(w.rstrip(",.;")) + tail + (" " + rest if rest else ""))
    return "".join(out)


def sentence(phrase: str, kind: int, subject: tuple[str, str]) -> str:
    """One sentence of kind 0 (third person), 1 (progressive) or 2 (imperative)."""
    subj, their = subject
    if kind == 2:
        return phrase.replace("{their}", "your")
    body = _conj(phrase, third_person if kind == 0 else gerund).replace("{their}", their)
    return f"{subj} {body}" if kind == 0 else f"{subj} is {body}"


def make_captions(phrases: list[str], rng: np.random.Generator, count: int = 3) -> list[str]:
    """``count`` distinct captions: each from a different phrase where possible, kinds and
    subjects varied."""
    if not phrases:
        raise ValueError("a clip needs at least one phrase")
    order = rng.permutation(len(phrases))
    out: list[str] = []
    k = 0
    while len(out) < count and k < count * 6:
        ph = phrases[order[k % len(order)]]
        kind = int(rng.choice([0, 0, 0, 1, 2]))
        subj = SUBJECTS[int(rng.integers(len(SUBJECTS)))]
        s = sentence(ph, kind, subj)
        if s not in out:
            out.append(s)
        k += 1
    return out


def join_phrases(a: list[str], b: list[str], rng: np.random.Generator, count: int = 3) -> list[str]:
    """Captions for one motion followed by another."""
    out: list[str] = []
    for _ in range(count * 6):
        pa, pb = a[int(rng.integers(len(a)))], b[int(rng.integers(len(b)))]
        subj = SUBJECTS[int(rng.integers(len(SUBJECTS)))]
        their = subj[1]
        form = int(rng.integers(4))
        a3 = _conj(pa, third_person).replace("{their}", their)
        b3 = _conj(pb, third_person).replace("{their}", their)
        if form == 0:
            s = f"{subj[0]} {a3} and then {b3}"
        elif form == 1:
            s = f"{subj[0]} {a3}, then {b3}"
        elif form == 2:
            s = f"first {pa.replace('{their}', 'your')}, then {pb.replace('{their}', 'your')}"
        else:
            s = f"{subj[0]} {a3} before {_conj(pb, gerund).replace('{their}', their)}"
        if s not in out:
            out.append(s)
        if len(out) == count:
            break
    return out


def mirror_text(text: str) -> str:
    """Swap left/right and clockwise/counterclockwise, keeping capitalisation."""

    def sub(m: re.Match) -> str:
        w = m.group(0)
        r = _SWAP[w.lower()]
        return r.capitalize() if w[0].isupper() else r

    return _SWAP_RE.sub(sub, text)


def times_word(n: int) -> str:
    return {1: "once", 2: "twice", 3: "three times", 4: "four times"}.get(n, f"{n} times")


def count_word(n: int) -> str:
    words = ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten"]
    return words[n] if 0 <= n < len(words) else str(n)
