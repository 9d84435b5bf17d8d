"""Batched sampling of the generator, for evaluation (the runner samples one prompt at a time).

It runs the same algorithm as ``MaskedAutoregressiveGenerator.generate`` for many prompts
of different lengths at once: rows are padded at the end, and because attention is causal a
row's padding never reaches its own tokens in the temporal order. In the iterative order each
row follows its own cosine schedule over its own length. With equal noise the tokens equal the
per-prompt ones up to float rounding (``tests/train_language`` checks it).

The temporal order keeps a key/value cache: with causal attention, a position's keys and
values change only when its own input does (masked -> finalized), so each chunk recomputes
just the previous chunk and the new one instead of the whole prefix (about 6x fewer
transformer rows at 50 tokens). This reads the generator's own layers; it changes no weights.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from policies.generator import MaskedAutoregressiveGenerator
from policies.layers import modulate
from policies.masking import temporal_chunks


def _conditions(gen: MaskedAutoregressiveGenerator, pooled, ctx, ctx_mask, guided: bool):
    b = pooled.shape[0]
    if ctx is None or ctx_mask is None:
        ctx = gen.null_ctx.expand(b, 1, -1)
        ctx_mask = torch.ones(b, 1, dtype=torch.bool, device=pooled.device)
    drop = torch.zeros(b, dtype=torch.bool, device=pooled.device)
    if guided:
        pooled, ctx, ctx_mask = (torch.cat([t, t], 0) for t in (pooled, ctx, ctx_mask))
        drop = torch.cat([drop, ~drop])
    return gen.condition(pooled, ctx, ctx_mask, drop)


def _fill(gen, tokens, known, targets, noise, cond, cfg, mods, coef, upto: int) -> None:
    """Sample the positions ``targets`` [B, N] (bool) in place, looking at ``:upto`` only."""
    c, ctx, ctx_mask = cond
    b = tokens.shape[0]
    guided = c.shape[0] > b
    reps = 2 if guided else 1
    z = gen.transformer(
        tokens[:, :upto].repeat(reps, 1, 1), known[:, :upto].repeat(reps, 1), c, ctx, ctx_mask
    )
    tg = targets[:, :upto]
    zc = z[:b][tg]
    zu = z[b:][tg] if guided else None
    out = gen.head.sample_scheduled(zc, zu, noise[:, :upto][tg], cfg, mods, coef)
    tokens[:, :upto][tg] = out
    known[:, :upto] |= tg


def _iterative_masks(lengths: Tensor, n: int, steps: int, gen: torch.Generator) -> list[Tensor]:
    """Per iteration, the positions each row finalizes (its own random order and counts)."""
    b = len(lengths)
    order = [torch.randperm(int(m), generator=gen) for m in lengths]
    masks = [torch.zeros(b, n, dtype=torch.bool) for _ in range(steps)]
    for r, m in enumerate(lengths.tolist()):
        masked = m
        for k in range(steps):
            left = int(math.floor(m * math.cos(math.pi / 2.0 * (k + 1) / steps)))
            left = 0 if k == steps - 1 else max(0, min(masked - 1, left))
            masks[k][r, order[r][m - masked : m - left]] = True
            masked = left
            if masked == 0:
                break
    return [mk for mk in masks if mk.any()]


class _KVCache:
    """Per-block keys and values [R, heads, N, head_dim] of the positions computed so far."""

    def __init__(self, gen: MaskedAutoregressiveGenerator, rows: int, n: int, dev):
        w, h = gen.cfg.width, gen.cfg.heads
        shape = (rows, h, n, w // h)
        self.k = [torch.zeros(shape, device=dev) for _ in gen.blocks]
        self.v = [torch.zeros(shape, device=dev) for _ in gen.blocks]


def _attend(blk, i: int, h: Tensor, a: int, cache: _KVCache) -> Tensor:
    """Causal self-attention of rows ``[a, a + m)`` against the cached ``[0, a)``."""
    att = blk.attn
    r, m, w = h.shape
    qkv = att.qkv(h).view(r, m, 3, att.heads, w // att.heads).permute(2, 0, 3, 1, 4)
    cache.k[i][:, :, a : a + m], cache.v[i][:, :, a : a + m] = qkv[1], qkv[2]
    keys, vals = cache.k[i][:, :, : a + m], cache.v[i][:, :, : a + m]
    allowed = (
        torch.arange(a + m, device=h.device)[None]
        <= (a + torch.arange(m, device=h.device))[:, None]
    )
    y = F.scaled_dot_product_attention(qkv[0], keys, vals, attn_mask=allowed)
    return att.proj(y.transpose(1, 2).reshape(r, m, w))


def _transformer_rows(gen, tokens, known, a: int, e: int, cond, cache: _KVCache) -> Tensor:
    """Outputs at positions ``[a, e)``, updating the cache there (positions < a unchanged)."""
    c, ctx, ctx_mask = cond
    x = torch.where(known[:, a:e, None], gen.tok_in(tokens[:, a:e]), gen.mask_token)
    x = x + gen.pos[:, a:e]
    cs = F.silu(c)
    for i, blk in enumerate(gen.blocks):
        sa, ca, ga, sm, cm, gm = blk.ada(cs).unsqueeze(1).chunk(6, dim=-1)
        x = x + ga * _attend(blk, i, modulate(blk.norm1(x), sa, ca), a, cache)
        for xa in blk.xattn:
            x = x + xa(x, ctx, ctx_mask)
        x = x + gm * blk.ff(modulate(blk.norm2(x), sm, cm))
    shift, scale = gen.final_ada(cs).unsqueeze(1).chunk(2, dim=-1)
    return modulate(gen.final_norm(x), shift, scale)


def _temporal_cached(gen, tokens, known, valid, noise, cond, cfg, mods, coef) -> None:
    b, n, _ = tokens.shape
    guided = cond[0].shape[0] > b
    reps = 2 if guided else 1
    cache = _KVCache(gen, reps * b, n, tokens.device)
    prev = 0
    for s, e in temporal_chunks(n, gen.cfg.first_chunk_tokens, gen.cfg.chunk_tokens):
        z = _transformer_rows(
            gen, tokens.repeat(reps, 1, 1), known.repeat(reps, 1), prev, e, cond, cache
        )[:, s - prev :]
        tg = valid[:, s:e]
        zu = z[b:][tg] if guided else None
        out = gen.head.sample_scheduled(z[:b][tg], zu, noise[:, s:e][tg], cfg, mods, coef)
        tokens[:, s:e][tg] = out
        known[:, s:e] |= tg
        prev = s


@torch.no_grad()
def generate_batch(
    gen: MaskedAutoregressiveGenerator,
    pooled: Tensor,
    lengths: Tensor,
    noise: Tensor,
    *,
    ctx: Tensor | None = None,
    ctx_mask: Tensor | None = None,
    cfg_scale: float | None = None,
    steps: int | None = None,
    order: str | None = None,
    order_gen: torch.Generator | None = None,
    temperature: float | None = None,
) -> Tensor:
    """Latent tokens [B, N, token_dim] for prompts ``pooled`` [B, 384] of ``lengths`` [B]
    tokens (``noise`` [B, N, token_dim]; N = max length); positions past a row's length are
    left as sampled garbage, ignore them."""
    c = gen.cfg
    cfg = c.cfg_scale if cfg_scale is None else cfg_scale
    mods, coef = gen.head.schedule(steps or c.sampling_steps)
    b, n, _ = noise.shape
    dev = noise.device
    cond = _conditions(gen, pooled, ctx, ctx_mask, cfg != 1.0)
    tokens = torch.zeros(b, n, gen.token_dim, device=dev)
    known = torch.zeros(b, n, dtype=torch.bool, device=dev)
    noise = noise * (c.temperature if temperature is None else temperature)
    valid = torch.arange(n, device=dev)[None] < lengths.to(dev)[:, None]
    if (order or c.order) == "temporal":
        _temporal_cached(gen, tokens, known, valid, noise, cond, cfg, mods, coef)
        return tokens
    g = order_gen or torch.Generator().manual_seed(0)
    for tg in _iterative_masks(lengths.cpu(), n, c.iterative_steps, g):
        _fill(gen, tokens, known, tg.to(dev), noise, cond, cfg, mods, coef, n)
    return tokens
