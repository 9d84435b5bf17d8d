"""The rgd-synth motion families, by name, and the clip generator that turns one into joints,
contact labels and captions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from train.data.synth import fam_air, fam_body, fam_steps, fam_upper
from train.data.synth.captions import join_phrases, make_captions, mirror_text
from train.data.synth.family import Family
from train.data.synth.motion import Builder, mirror_seg

MAX_SECONDS, MIN_SECONDS = 10.0, 2.0

# transitions: one motion, a pause standing, then another
PAIRS = (
    ("walk_forward", "wave_right"),
    ("walk_forward", "turn_in_place"),
    ("turn_in_place", "walk_forward"),
    ("squat", "jump_in_place"),
    ("wave_left", "walk_forward"),
    ("run", "walk_forward"),
    ("clap", "jump_in_place"),
    ("walk_forward", "squat"),
    ("bow", "walk_backward"),
    ("sidestep", "punch"),
    ("jump_forward", "spin"),
    ("march", "salute"),
    ("walk_backward", "wave_both"),
    ("kick", "punch"),
    ("raise_both_arms", "squat"),
    ("look_around", "walk_forward"),
    ("walk_circle", "bow"),
    ("jumping_jacks", "stretch"),
)


def _base() -> dict[str, Family]:
    fams = fam_steps.FAMILIES + fam_upper.FAMILIES + fam_body.FAMILIES + fam_air.FAMILIES
    return {f.name: f for f in fams}


_BASE = _base()


def _shorten(p: dict) -> dict:
    """Parameters of a transition's part, trimmed so two parts fit in a clip."""
    q = dict(p)
    for k, lim in (("duration", 4.5), ("hold", 1.0)):
        if k in q:
            q[k] = min(q[k], lim)
    for k, lim in (("reps", 2), ("punches", 2)):
        if k in q:
            q[k] = min(q[k], lim)
    if "turns" in q:  # a shorter circle walk keeps its radius and speed
        q["duration"] = min(q.get("duration", 4.5), 4.5)
        q["turns"] = (q["duration"] - 1.6) * q["speed"] / (2 * np.pi * q["radius"])
    return q


def _trans_sample(rng, u):
    i = min(int(u * len(PAIRS)), len(PAIRS) - 1)
    a, b = PAIRS[i]
    return {
        "pair": i,
        "first": a,
        "second": b,
        "a": _shorten(_BASE[a].sample(rng, rng.random())),
        "b": _shorten(_BASE[b].sample(rng, rng.random())),
    }


def _trans_make(p):
    return _BASE[p["first"]].make(p["a"]) + _BASE[p["second"]].make(p["b"])


def _trans_phrases(p):
    return [*_BASE[p["first"]].phrases(p["a"]), "|", *_BASE[p["second"]].phrases(p["b"])]


TRANSITION = Family("transition", _trans_sample, _trans_make, _trans_phrases, "pair")
FAMILIES: dict[str, Family] = {**_BASE, "transition": TRANSITION}


@dataclass
class Generated:
    joints: np.ndarray  # (T, 22, 3) metres, Y up, facing +Z at the start
    contacts: np.ndarray  # (T-1, 4) left ankle, left toe, right ankle, right toe (rows of features)
    captions: list[str]
    shortfall: float


def captions_for(family: Family, params: dict, rng: np.random.Generator, count: int) -> list[str]:
    phrases = family.phrases(params)
    if "|" in phrases:
        k = phrases.index("|")
        return join_phrases(phrases[:k], phrases[k + 1 :], rng, count)
    return make_captions(phrases, rng, count)


def generate(
    family: Family, params: dict, rng: np.random.Generator, captions: int = 3
) -> Generated:
    """Joints, contact labels and captions of one clip of ``family``."""
    b = Builder()
    for seg in family.make(params):
        b.add(seg)
    built = b.build()
    planted = built.planted
    contacts = (planted[:-1] & planted[1:]).astype(np.float32)
    return Generated(
        built.joints, contacts, captions_for(family, params, rng, captions), built.shortfall
    )


def generate_mirrored(family: Family, params: dict, captions: list[str]) -> Generated:
    """The mirror image of ``generate``'s clip, solved on the skeleton, with mirrored captions."""
    b = Builder()
    for seg in family.make(params):
        b.add(mirror_seg(seg))
    built = b.build()
    planted = built.planted
    contacts = (planted[:-1] & planted[1:]).astype(np.float32)
    return Generated(built.joints, contacts, mirrored_captions(captions), built.shortfall)


def mirror_family(name: str) -> str:
    return FAMILIES[name].mirror or name


def mirrored_captions(captions: list[str]) -> list[str]:
    return [mirror_text(c) for c in captions]
