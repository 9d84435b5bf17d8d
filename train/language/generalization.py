"""Open-ended prompts: sentences written to appear nowhere in rgd-synth's captions, each with
the motion family it should produce.

Categories: ``paraphrase`` (new wording), ``word_order`` (the usual words, unusual order),
``combination`` (attributes or two actions combined in ways the captions never do; two-action
prompts expect the ``transition`` family), ``typo`` (misspellings) and ``language`` (other
languages; MiniLM-L6 was trained mostly on English, so these measure what it carries over).
``check_unseen`` lists any that do occur in a training split, so a leak is reported, not
hidden.
"""

from __future__ import annotations

import re
from dataclasses import dataclass


@dataclass(frozen=True)
class Prompt:
    text: str
    family: str
    category: str


_SETS: dict[str, list[tuple[str, str]]] = {
    "paraphrase": [
        ("flip backwards in the air", "backflip"),
        ("please do a backflip for me", "backflip"),
        ("swing your arms around in circles", "arm_circles"),
        ("draw slow loops in the air with your outstretched arms", "arm_circles"),
        ("bend over politely to greet the audience", "bow"),
        ("give a round of applause", "clap"),
        ("get low to the ground", "crouch"),
        ("groove to the beat, swaying your hips", "dance_sway"),
        ("jump up and down on a single leg", "hop_one_foot"),
        ("leap ahead with both feet together", "jump_forward"),
        ("bounce straight up without going anywhere", "jump_in_place"),
        ("do some star jumps to warm up", "jumping_jacks"),
        ("kick the air in front of you", "kick"),
        ("show off some martial arts moves", "kung_fu"),
        ("glance around the room", "look_around"),
        ("step forward and drop into a lunge", "lunge"),
        ("march like a soldier on parade", "march"),
        ("throw some punches at an invisible opponent", "punch"),
        ("put both your arms up in the air", "raise_both_arms"),
        ("lift one hand above your head", "raise_one_arm"),
        ("stretch your hand out to grab something ahead", "reach_forward"),
        ("sprint ahead as fast as you can", "run"),
        ("salute like an officer", "salute"),
        ("shuffle sideways to the left", "sidestep"),
        ("spin around on the spot", "spin"),
        ("lower your hips down and stand back up", "squat"),
        ("reach for the sky and stretch your whole body", "stretch"),
        ("turn around to face the other way", "turn_in_place"),
        ("retreat backwards slowly", "walk_backward"),
        ("walk around in a big loop", "walk_circle"),
        ("go for a short stroll ahead", "walk_forward"),
        ("wave hello with both arms over your head", "wave_both"),
        ("say hi with your left hand", "wave_left"),
        ("say goodbye with the right hand", "wave_right"),
    ],
    "word_order": [
        ("backwards through the air, the person flips", "backflip"),
        ("in circles, the person moves their arms", "arm_circles"),
        ("politely at the waist, the man bows", "bow"),
        ("hands together, the woman claps", "clap"),
        ("down low, the person crouches", "crouch"),
        ("side to side, the woman sways while dancing", "dance_sway"),
        ("on one foot, the man hops", "hop_one_foot"),
        ("forward and far, the person jumps", "jump_forward"),
        ("in place, the person jumps up", "jump_in_place"),
        ("jumping jacks are what the man does", "jumping_jacks"),
        ("with the right leg, the woman kicks", "kick"),
        ("a kung fu routine is performed by the woman", "kung_fu"),
        ("around the room, the person looks curiously", "look_around"),
        ("like a soldier, the man marches forward", "march"),
        ("with the left fist, the person punches", "punch"),
        ("both arms the person raises up", "raise_both_arms"),
        ("forward, the person runs quickly", "run"),
        ("with the right hand, the man salutes", "salute"),
        ("to the right, the person steps sideways", "sidestep"),
        ("a squat is what the person does", "squat"),
        ("backward, the woman walks", "walk_backward"),
        ("in a circle, the man walks", "walk_circle"),
        ("forward, the person walks", "walk_forward"),
        ("with both hands, the person waves", "wave_both"),
        ("with the left hand, the man waves", "wave_left"),
        ("with the right hand, the woman waves", "wave_right"),
    ],
    "combination": [
        ("kick high with the right foot, just once", "kick"),
        ("hop forward twice on only the left foot", "hop_one_foot"),
        ("punch slowly with the right fist three times", "punch"),
        ("circle only the left arm, forward, in big loops", "arm_circles"),
        ("spin clockwise twice on the right foot", "spin"),
        ("walk backward very slowly for a few steps", "walk_backward"),
        ("raise the left arm high up and keep it there", "raise_one_arm"),
        ("clap your hands and then take a bow", "transition"),
        ("spin around and then squat down", "transition"),
        ("jump in place and then walk backward", "transition"),
    ],
    "typo": [
        ("do a bakflip", "backflip"),
        ("do arm cirlces", "arm_circles"),
        ("take a boww", "bow"),
        ("clapp your hands", "clap"),
        ("crouh down low", "crouch"),
        ("danse and sway", "dance_sway"),
        ("hopp on one foot", "hop_one_foot"),
        ("jump foward", "jump_forward"),
        ("jump in plcae", "jump_in_place"),
        ("do jumpng jacks", "jumping_jacks"),
        ("kik with your right leg", "kick"),
        ("look arund", "look_around"),
        ("do a lunje", "lunge"),
        ("march forwrd", "march"),
        ("punsh the air", "punch"),
        ("rase your right arm", "raise_one_arm"),
        ("run forwrad", "run"),
        ("salutte with your hand", "salute"),
        ("do a sqaut", "squat"),
        ("strech your arms up", "stretch"),
        ("trun to the left", "turn_in_place"),
        ("walk bakwards", "walk_backward"),
        ("wlak forward", "walk_forward"),
        ("wave boht hands", "wave_both"),
        ("wave your lfet hand", "wave_left"),
        ("wave your rihgt hand", "wave_right"),
    ],
    "language": [
        ("camina hacia adelante", "walk_forward"),
        ("saute sur place", "jump_in_place"),
        ("winke mit der rechten Hand", "wave_right"),
        ("haz una sentadilla", "squat"),
        ("fais un salto arrière", "backflip"),
        ("corri in avanti", "run"),
        ("klatsche in die Hände", "clap"),
        ("da una patada", "kick"),
        ("faça polichinelos", "jumping_jacks"),
    ],
}

PROMPTS: tuple[Prompt, ...] = tuple(
    Prompt(t, f, cat) for cat, items in _SETS.items() for t, f in items
)
CATEGORIES = tuple(_SETS)


def normalize(text: str) -> str:
    """Lower case, letters and digits only, single spaces (how leaks are compared)."""
    return " ".join(re.findall(r"[a-z0-9]+", text.lower()))


def check_unseen(prompts: tuple[Prompt, ...], captions: list[str]) -> list[str]:
    """Prompts whose normalized text equals a training caption's (should be none)."""
    seen = {normalize(c) for c in captions}
    return [p.text for p in prompts if normalize(p.text) in seen]


def usable(prompts: tuple[Prompt, ...], families: set[str]) -> tuple[Prompt, ...]:
    """The prompts whose family exists in the dataset (a user's data has other families)."""
    return tuple(p for p in prompts if p.family in families)
