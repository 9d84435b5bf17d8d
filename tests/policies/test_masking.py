"""Mask schedule of training and the two unmasking orders."""

from __future__ import annotations

import math

import pytest
import torch

from policies.masking import (
    drop_words,
    iterative_counts,
    mask_ratio,
    sample_training_mask,
    temporal_chunks,
)


def test_mask_ratio_is_cosine():
    tau = torch.linspace(0, 1, 11)
    g = mask_ratio(tau)
    assert g[0] == pytest.approx(1.0) and g[-1] == pytest.approx(0.0, abs=1e-7)
    assert torch.all(g[1:] <= g[:-1])
    assert torch.allclose(g, torch.cos(math.pi * tau / 2))


def test_training_mask_counts_and_lengths(seeded):
    lengths = torch.randint(1, 40, (4000,), generator=seeded)
    m = sample_training_mask(lengths, 40, prefix_prob=0.5, generator=seeded)
    pos = torch.arange(40)[None]
    assert not torch.any(m & (pos >= lengths[:, None]))  # padding is never masked
    n = m.sum(1)
    assert torch.all(n >= 1) and torch.all(n <= lengths)
    # E[cos(pi tau / 2)] = 2 / pi for tau ~ U(0, 1); ceil adds a little
    frac = (n.float() / lengths.float())[lengths >= 30].mean()
    assert 2 / math.pi - 0.01 < float(frac) < 2 / math.pi + 0.05


def test_suffix_masks_are_the_streaming_pattern(seeded):
    lengths = torch.full((200,), 20)
    m = sample_training_mask(lengths, 24, prefix_prob=1.0, generator=seeded)
    for row, ln in zip(m, lengths, strict=True):
        idx = torch.nonzero(row)[:, 0]
        assert idx[-1] == ln - 1 and torch.equal(idx, torch.arange(int(idx[0]), int(ln)))
    r = sample_training_mask(lengths, 24, prefix_prob=0.0, generator=seeded)
    contiguous_to_end = [
        bool(row[: int(ln)].long().diff().ge(0).all()) for row, ln in zip(r, lengths, strict=True)
    ]
    assert not all(contiguous_to_end)  # random positions, not suffixes


@pytest.mark.parametrize(("n", "steps"), [(20, 8), (5, 10), (1, 4), (50, 1)])
def test_iterative_counts_follow_the_cosine_schedule(n, steps):
    counts = iterative_counts(n, steps)
    assert sum(counts) == n and all(c >= 1 for c in counts) and len(counts) <= steps
    masked = n
    for k, c in enumerate(counts[:-1]):
        masked -= c
        assert masked == max(
            0, min(n - sum(counts[:k]) - 1, math.floor(n * math.cos(math.pi / 2 * (k + 1) / steps)))
        )


def test_temporal_chunks_cover_left_to_right():
    assert temporal_chunks(7, 1, 2) == [(0, 1), (1, 3), (3, 5), (5, 7)]
    assert temporal_chunks(1, 1, 4) == [(0, 1)]
    assert temporal_chunks(6, 3, 3) == [(0, 3), (3, 6)]


def test_drop_words_hides_words_but_never_padding_or_a_whole_sentence():
    g = torch.Generator().manual_seed(0)
    mask = torch.zeros(400, 12, dtype=torch.bool)
    mask[:, :8] = True  # 8 words, 4 padding
    mask[0, 1:] = False  # a one-word sentence
    skip = torch.zeros(400, dtype=torch.bool)
    skip[1] = True  # a row whose condition was dropped for CFG
    out = drop_words(mask, skip, 0.25, g)
    assert not (out & ~mask).any()  # padding stays hidden
    assert out.any(dim=1).all()  # every sentence keeps a word
    assert torch.equal(out[0], mask[0]) and torch.equal(out[1], mask[1])
    hidden = (mask & ~out)[2:].sum() / mask[2:].sum()
    assert 0.22 < float(hidden) < 0.28


def test_drop_words_with_probability_zero_changes_nothing():
    mask = torch.tensor([[True, True, False], [True, False, False]])
    out = drop_words(mask, torch.zeros(2, dtype=torch.bool), 0.0)
    assert torch.equal(out, mask)
