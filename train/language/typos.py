"""Misspelled copies of training captions, so the generator learns prompts as people type them.

The frozen sentence encoder splits a misspelled word into other word pieces, so "wlak forward"
lands away from "walk forward" and a generator trained on clean captions only has never seen
that input. The noise model is the usual one of spelling-error augmentation: one to two edits
per caption, each on a random word of three or more letters, drawn from the four
Damerau-Levenshtein operations (swap two neighbouring letters, drop one, double one, replace
one with a random letter). Variants are fixed per run (seeded) so their encoder features are
computed once, with the clean captions, in the text cache.
"""

from __future__ import annotations

import string

import numpy as np

from train.language.generalization import PROMPTS, normalize

EDITS = ("swap", "drop", "double", "replace")


def misspell(text: str, rng: np.random.Generator, edits: int = 1) -> str:
    """``text`` with ``edits`` random letter edits, each on a random word of >= 3 letters
    (``text`` unchanged when it has no such word)."""
    words = text.split(" ")
    for _ in range(edits):
        long = [i for i, w in enumerate(words) if sum(ch.isalpha() for ch in w) >= 3]
        if not long:
            break
        i = long[int(rng.integers(len(long)))]
        words[i] = _edit(words[i], EDITS[int(rng.integers(len(EDITS)))], rng)
    return " ".join(words)


def _edit(word: str, kind: str, rng: np.random.Generator) -> str:
    k = int(rng.integers(len(word) - 1)) if kind == "swap" else int(rng.integers(len(word)))
    if kind == "swap":
        return word[:k] + word[k + 1] + word[k] + word[k + 2 :]
    if kind == "drop":
        return word[:k] + word[k + 1 :]
    if kind == "double":
        return word[:k] + word[k] + word[k:]
    letters = [c for c in string.ascii_lowercase if c != word[k].lower()]
    return word[:k] + letters[int(rng.integers(len(letters)))] + word[k + 1 :]


def typo_variants(captions: list[str], per_caption: int, seed: int) -> dict[str, list[str]]:
    """``per_caption`` misspellings of each caption (1 edit, or 2 with probability 0.3),
    differing from it; a caption that cannot be misspelled maps to ``[]``. A misspelling that
    equals a prompt of the generalization set is never kept: that set must stay unseen."""
    rng = np.random.default_rng(seed)
    held_out = {normalize(p.text) for p in PROMPTS}
    out: dict[str, list[str]] = {}
    for cap in captions:
        got: list[str] = []
        for _ in range(4 * per_caption):
            if len(got) == per_caption:
                break
            v = misspell(cap, rng, edits=1 + int(rng.random() < 0.3))
            if v != cap and v not in got and normalize(v) not in held_out:
                got.append(v)
        out[cap] = got
    return out
