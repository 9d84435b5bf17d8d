"""Batched evaluation sampling equals the generator's own per-prompt sampling."""

from __future__ import annotations

import pytest
import torch

from policies.generator import MaskedAutoregressiveGenerator
from policies.layers import randomize_zero_init_
from rgd.config import preset
from train.language.sampling import generate_batch


def _gen(**kw) -> MaskedAutoregressiveGenerator:
    torch.manual_seed(0)
    cfg = preset("net.generator", "quick", **kw)
    return randomize_zero_init_(MaskedAutoregressiveGenerator(cfg), std=0.05).eval()


def _one(gen, pooled, ctx, mask, noise, perm, iterative):
    c = gen.cfg
    mods, coef = gen.head.schedule(c.sampling_steps)
    with torch.no_grad():
        return gen.generate(pooled, ctx, mask, noise, perm, iterative, c.cfg_scale, mods, coef,
                            c.iterative_steps, c.first_chunk_tokens, c.chunk_tokens,
                            c.temperature)  # fmt: skip


@pytest.mark.parametrize("iterative", [False, True])
@pytest.mark.parametrize("cross", [False, True])
def test_batched_equals_per_prompt(iterative, cross):
    gen = _gen(cross_attention=cross, chunk_tokens=3)
    g = torch.Generator().manual_seed(1)
    lengths = [7, 2, 12, 5]
    pooled = torch.randn(4, 384, generator=g)
    ctx = torch.randn(4, 6, 384, generator=g)
    mask = torch.ones(4, 6, dtype=torch.bool)
    mask[1, 4:] = False
    noise = torch.randn(4, 12, 64, generator=g)
    kw = {"ctx": ctx, "ctx_mask": mask} if cross else {}
    og = torch.Generator().manual_seed(5)
    order = "iterative" if iterative else "temporal"
    z = generate_batch(gen, pooled, torch.tensor(lengths), noise, order=order, order_gen=og, **kw)
    og = torch.Generator().manual_seed(5)
    perms = [torch.randperm(n, generator=og) for n in lengths]
    null = gen.null_ctx.expand(1, 1, -1), torch.ones(1, 1, dtype=torch.bool)
    for i, n in enumerate(lengths):
        c, m = (ctx[i : i + 1], mask[i : i + 1]) if cross else null
        ref = _one(gen, pooled[i : i + 1], c, m, noise[i, :n], perms[i], iterative)
        assert torch.allclose(ref, z[i, :n], atol=1e-5), float((ref - z[i, :n]).abs().max())


def test_guidance_and_steps_matter():
    gen = _gen()
    g = torch.Generator().manual_seed(2)
    pooled, noise = torch.randn(2, 384, generator=g), torch.randn(2, 6, 64, generator=g)
    n = torch.tensor([6, 6])
    a = generate_batch(gen, pooled, n, noise, cfg_scale=1.0)
    b = generate_batch(gen, pooled, n, noise, cfg_scale=4.0)
    c = generate_batch(gen, pooled, n, noise, cfg_scale=4.0, steps=2)
    assert not torch.allclose(a, b, atol=1e-4) and not torch.allclose(b, c, atol=1e-4)
