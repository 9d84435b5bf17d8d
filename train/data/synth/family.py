"""What a motion family is: how to draw its parameters, make its motion, and describe it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from train.data.synth.motion import Seg

Params = dict


@dataclass(frozen=True)
class Family:
    """A kind of motion over a parameter space.

    ``sample(rng, u)`` draws parameters; ``u`` in [0, 1) picks where in the range of the
    family's main parameter (``group_param``) the clip lies, so clips can be split into
    train/val/test by ranges of it. ``make`` turns parameters into segments; ``phrases`` gives
    base-form verb phrases that describe exactly that motion (sides included).
    """

    name: str
    sample: Callable[[np.random.Generator, float], Params]
    make: Callable[[Params], list[Seg]]
    phrases: Callable[[Params], list[str]]
    group_param: str
    mirror: str | None = None  # the family a mirrored clip belongs to (default: this one)


def lerp(lo: float, hi: float, u: float) -> float:
    return float(lo + (hi - lo) * u)


def side_of(rng: np.random.Generator) -> str:
    return "left" if rng.random() < 0.5 else "right"


def other(side: str) -> str:
    return {"left": "right", "right": "left"}.get(side, side)


def speed_words(u: float) -> list[str]:
    """Adverbs for a speed at fraction ``u`` of its range (may be empty: no adverb)."""
    if u < 0.3:
        return ["slowly", "at a slow pace", "gently", ""]
    if u > 0.7:
        return ["quickly", "fast", "briskly", ""]
    return ["", "at a normal pace", "steadily"]


def pick(rng: np.random.Generator, options: list[str]) -> str:
    return options[int(rng.integers(len(options)))]


def adv(phrase: str, word: str) -> str:
    return f"{phrase} {word}".strip() if word else phrase
