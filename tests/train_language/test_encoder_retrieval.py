"""The generalization set's reference row: the family of the nearest training caption in the
frozen text encoder's embedding, with no generator."""

from __future__ import annotations

import numpy as np

from train.language.data import Clip
from train.language.families import encoder_retrieval
from train.language.generalization import Prompt
from train.language.text import encode_texts


def _clip(name: str, family: str, captions: list[str]) -> Clip:
    return Clip(name, np.zeros((4, 263), np.float32), captions, family)


def test_a_prompt_lands_on_the_family_of_its_nearest_training_caption():
    train = [
        _clip("a", "clap", ["a person claps their hands", "someone applauds"]),
        _clip("b", "kick", ["a person kicks with the right leg"]),
        _clip("c", "wave_right", ["a man waves his right hand"]),
    ]
    prompts = (
        Prompt("someone applauds", "clap", "paraphrase"),  # a training caption itself
        Prompt("kick the ball hard with your foot", "kick", "paraphrase"),
        Prompt("a man waves his right hand", "kick", "typo"),  # labelled wrong on purpose
    )
    bank = encode_texts([p.text for p in prompts], with_tokens=False)
    out = encoder_retrieval(prompts, train, bank)
    assert out["hits"] == ["clap", "kick", "wave_right"]
    assert out["accuracy"] == 2 / 3
    assert out["by_category"] == {"paraphrase": 1.0, "typo": 0.0}


def test_no_training_captions_give_no_reference():
    prompts = (Prompt("clap", "clap", "paraphrase"),)
    out = encoder_retrieval(prompts, [], encode_texts(["clap"], with_tokens=False))
    assert np.isnan(out["accuracy"]) and out["hits"] == [None]
