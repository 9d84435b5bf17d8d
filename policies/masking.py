"""Mask schedules of the masked-autoregressive generator.

Training masks ``ceil(gamma(tau) * n)`` tokens of each sequence, ``gamma(tau) = cos(pi tau / 2)``
with ``tau ~ U(0, 1)``, either at random positions or as a suffix (the pattern the streaming
order meets at run time: everything before the chunk known, the chunk and after masked).
Tokens keep their temporal positions (no shuffling) and the attention mask is causal.

At run time two orders finalize the tokens:

* iterative: over ``K`` iterations, ``floor(n * cos(pi/2 * (k+1)/K))`` tokens stay masked
  after iteration ``k`` (a random order, seeded), as in MaskGIT/MAR;
* temporal: left-to-right chunks, so the first tokens are final after one chunk.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor


def mask_ratio(tau: Tensor) -> Tensor:
    """gamma(tau) = cos(pi * tau / 2): 1 at tau = 0 (all masked), 0 at tau = 1."""
    return torch.cos(math.pi * tau / 2.0)


def sample_training_mask(
    lengths: Tensor,
    max_len: int,
    prefix_prob: float = 0.5,
    generator: torch.Generator | None = None,
) -> Tensor:
    """Bool [B, max_len], True = masked; each sequence masks at least one of its tokens.

    Positions at or past a sequence's length are never masked (they carry no loss).
    """
    b = lengths.shape[0]
    dev = lengths.device
    tau = torch.rand(b, generator=generator, device=dev)
    n_mask = torch.ceil(mask_ratio(tau) * lengths).long().clamp(min=1)
    n_mask = torch.minimum(n_mask, lengths)
    pos = torch.arange(max_len, device=dev)[None]
    valid = pos < lengths[:, None]
    # random subset: rank valid positions by a random score, mask the n_mask lowest
    score = torch.rand(b, max_len, generator=generator, device=dev).masked_fill(~valid, 2.0)
    rank = score.argsort(dim=1).argsort(dim=1)
    random_mask = rank < n_mask[:, None]
    suffix_mask = (pos >= (lengths - n_mask)[:, None]) & valid
    use_suffix = torch.rand(b, generator=generator, device=dev) < prefix_prob
    return torch.where(use_suffix[:, None], suffix_mask, random_mask)


def iterative_counts(n: int, steps: int) -> list[int]:
    """Tokens finalized at each iteration of the cosine schedule (sums to ``n``, each >= 1)."""
    counts: list[int] = []
    masked = n
    for k in range(steps):
        left = int(math.floor(n * math.cos(math.pi / 2.0 * (k + 1) / steps)))
        left = max(0, min(masked - 1, left))
        if k == steps - 1:
            left = 0
        counts.append(masked - left)
        masked = left
        if masked == 0:
            break
    return counts


def temporal_chunks(n: int, first: int, chunk: int) -> list[tuple[int, int]]:
    """Left-to-right ``[start, end)`` chunks: one of ``first`` tokens, then ``chunk`` each."""
    out: list[tuple[int, int]] = []
    s = 0
    size = first
    while s < n:
        e = min(n, s + size)
        out.append((s, e))
        s = e
        size = chunk
    return out


def drop_words(
    ctx_mask: Tensor, skip: Tensor, prob: float, generator: torch.Generator | None = None
) -> Tensor:
    """Hide each valid text position [B, L] with probability ``prob`` (rows in ``skip`` and
    rows that would lose every position keep their mask): word dropout for cross-attention,
    so the motion follows the sentence, not one word of it."""
    keep = torch.rand(ctx_mask.shape, generator=generator, device=ctx_mask.device) >= prob
    out = ctx_mask & keep
    intact = skip | ~out.any(dim=1)
    return torch.where(intact[:, None], ctx_mask, out)
