"""Misspelled caption copies: one letter edit at a time, seeded, never a generalization prompt,
and fed to the generator's batches only when asked for."""

from __future__ import annotations

import numpy as np
import pytest

from train.language.generalization import PROMPTS, normalize
from train.language.typos import misspell, typo_variants


def _osa_distance(a: str, b: str) -> int:
    """Optimal string alignment distance (Levenshtein plus neighbour swaps)."""
    d = np.zeros((len(a) + 1, len(b) + 1), dtype=int)
    d[:, 0], d[0, :] = np.arange(len(a) + 1), np.arange(len(b) + 1)
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            sub = d[i - 1, j - 1] + (a[i - 1] != b[j - 1])
            d[i, j] = min(d[i - 1, j] + 1, d[i, j - 1] + 1, sub)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                d[i, j] = min(d[i, j], d[i - 2, j - 2] + 1)
    return int(d[-1, -1])


def test_one_edit_on_one_long_word():
    rng = np.random.default_rng(0)
    text = "a person waves their right hand"
    for _ in range(200):
        v = misspell(text, rng)
        assert _osa_distance(text, v) <= 1  # a swap of two equal letters changes nothing
        changed = [(a, b) for a, b in zip(text.split(" "), v.split(" "), strict=True) if a != b]
        assert len(changed) <= 1 and all(len(a) >= 3 for a, _ in changed)


def test_short_words_only_stay_as_they_are():
    assert misspell("do a j", np.random.default_rng(0), edits=2) == "do a j"


def test_variants_are_seeded_distinct_and_differ_from_the_caption():
    caps = ["walk forward", "do a backflip", "a figure does small arm circles forward"]
    a, b = typo_variants(caps, 4, seed=3), typo_variants(caps, 4, seed=3)
    assert a == b and a != typo_variants(caps, 4, seed=4)
    for cap, vs in a.items():
        assert len(vs) == 4 == len(set(vs)) and cap not in vs
        assert all(1 <= _osa_distance(cap, v) <= 2 for v in vs)


def test_a_generalization_prompt_is_never_made():
    """'jump foward' is a typo prompt of the generalization set: 32 misspellings of 'jump
    forward' would make it (a dropped r) about 1 time in 3 without the filter."""
    target = {normalize(p.text) for p in PROMPTS if p.category == "typo"}
    made = set()
    for seed in range(20):
        vs = typo_variants(["jump forward", "wave your right hand"], 32, seed)
        made |= {normalize(v) for v in vs["jump forward"] + vs["wave your right hand"]}
    assert not made & target
    assert len(made) > 100  # the filter removes only the held-out prompts


@pytest.fixture(scope="module")
def autoencoder(tiny_data, tmp_path_factory):
    from tests.train_language.conftest import small
    from train.language.autoencoder import run_train_autoencoder

    out = tmp_path_factory.mktemp("typo_ae")
    run_train_autoencoder(
        small("train.autoencoder", out, tiny_data, steps=2, batch_size=4, window_frames=32)
    )
    return out


def _task(tiny_data, autoencoder, tmp_path, **kw):
    from tests.train_language.conftest import small
    from train.language.dist import DistInfo
    from train.language.generator import GeneratorTask
    from train.language.runner import setup, with_data

    cfg = small("train.generator", tmp_path, tiny_data, autoencoder=str(autoencoder), **kw)
    info, data = setup(cfg)
    assert isinstance(info, DistInfo)
    return GeneratorTask(with_data(cfg, data), data, info)


def test_batches_use_misspelled_captions_only_when_asked(tiny_data, autoencoder, tmp_path):
    from train.language.text import distinct_captions

    clean = _task(tiny_data, autoencoder, tmp_path / "clean")
    noisy = _task(tiny_data, autoencoder, tmp_path / "noisy", caption_typo_prob=1.0,
                  caption_typo_variants=2)  # fmt: skip
    captions = set(distinct_captions(clean.train_clips, clean.val_clips))
    assert set(clean.text.texts) == captions and clean.typos == {}
    variants = {v for vs in noisy.typos.values() for v in vs}
    assert variants and variants <= set(noisy.text.texts) and captions <= set(noisy.text.texts)
    b_clean, b_noisy = clean.batch(1), noisy.batch(1)
    assert (b_clean["latents"] == b_noisy["latents"]).all()  # same rows, only the words differ
    assert not (b_clean["pooled"] == b_noisy["pooled"]).all(dim=1).any()
