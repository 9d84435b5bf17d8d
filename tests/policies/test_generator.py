"""Causal masked-autoregressive generator: causality, conditioning, orders, determinism."""

from __future__ import annotations

import pytest
import torch

from policies.config import GeneratorConfig
from policies.generator import MaskedAutoregressiveGenerator
from policies.layers import randomize_zero_init_
from rgd.config import preset


def _gen(**kw) -> MaskedAutoregressiveGenerator:
    torch.manual_seed(0)
    cfg = preset("net.generator", "quick", **kw)
    return randomize_zero_init_(MaskedAutoregressiveGenerator(cfg), std=0.05).eval()


def _text(b=1, length=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    mask = torch.ones(b, length, dtype=torch.bool)
    mask[:, -1] = False
    return torch.randn(b, 384, generator=g), torch.randn(b, length, 384, generator=g), mask


@pytest.mark.parametrize("cross", [False, True])
@pytest.mark.parametrize("t", [0, 4, 9])
def test_transformer_is_causal(cross, t):
    """Changing tokens or masks at positions > t changes no output at positions <= t."""
    gen = _gen(cross_attention=cross)
    pooled, ctx, mask = _text()
    tokens = torch.randn(1, 12, 64)
    known = torch.rand(1, 12) < 0.5
    tok2, kn2 = tokens.clone(), known.clone()
    tok2[:, t + 1 :] = torch.randn_like(tok2[:, t + 1 :])
    kn2[:, t + 1 :] = ~kn2[:, t + 1 :]
    with torch.no_grad():
        c, cx, cm = gen.encode_condition(pooled, ctx, mask, False)
        a = gen.transformer(tokens, known, c, cx, cm)
        b = gen.transformer(tok2, kn2, c, cx, cm)
    assert torch.equal(a[:, : t + 1], b[:, : t + 1])
    if t < 11:
        assert not torch.allclose(a[:, t + 1 :], b[:, t + 1 :])


def test_masked_positions_hide_their_value():
    gen = _gen()
    pooled, ctx, mask = _text()
    tokens = torch.randn(1, 6, 64)
    known = torch.tensor([[True, True, False, True, False, False]])
    other = tokens.clone()
    other[:, [2, 4, 5]] += 10.0
    with torch.no_grad():
        c, cx, cm = gen.encode_condition(pooled, ctx, mask, False)
        assert torch.equal(
            gen.transformer(tokens, known, c, cx, cm), gen.transformer(other, known, c, cx, cm)
        )


def test_text_conditions_the_output_and_padding_is_ignored():
    gen = _gen(cross_attention=True)
    pooled, ctx, mask = _text()
    tokens, known = torch.randn(1, 5, 64), torch.ones(1, 5, dtype=torch.bool)
    ctx2 = ctx.clone()
    ctx2[:, -1] += 5.0  # a padding position
    with torch.no_grad():
        c, cx, cm = gen.encode_condition(pooled, ctx, mask, False)
        c2, cx2, cm2 = gen.encode_condition(pooled, ctx2, mask, False)
        c3, cx3, cm3 = gen.encode_condition(pooled + 1.0, ctx, mask, False)
        a = gen.transformer(tokens, known, c, cx, cm)
        assert torch.allclose(a, gen.transformer(tokens, known, c2, cx2, cm2), atol=1e-6)
        assert not torch.allclose(a, gen.transformer(tokens, known, c3, cx3, cm3))


def test_guided_condition_rows_are_cond_then_null():
    gen = _gen(cross_attention=True)
    pooled, ctx, mask = _text()
    with torch.no_grad():
        c, cx, cm = gen.encode_condition(pooled, ctx, mask, True)
        c1, _, _ = gen.encode_condition(pooled, ctx, mask, False)
    assert c.shape[0] == 2 and torch.allclose(c[0], c1[0])
    assert torch.allclose(c[1], gen.text_proj(gen.null_text), atol=1e-6)
    assert cm[1].tolist() == [True, False, False, False, False]


def _sample(gen, n, seed=0, iterative=False, cfg=2.0, first=1, chunk=2):
    pooled, ctx, mask = _text()
    g = torch.Generator().manual_seed(seed)
    noise, perm = torch.randn(n, 64, generator=g), torch.randperm(n, generator=g)
    mods, coef = gen.head.schedule(gen.cfg.sampling_steps)
    with torch.no_grad():
        return gen.generate(
            pooled, ctx, mask, noise, perm, iterative, cfg, mods, coef, 4, first, chunk, 1.0
        )


@pytest.mark.parametrize("iterative", [False, True])
@pytest.mark.parametrize(
    ("objective", "sampler"),
    [("ddpm_eps", "ddim"), ("sit_velocity", "euler"), ("sit_velocity", "heun")],
)
def test_generation_is_deterministic_for_fixed_noise(iterative, objective, sampler):
    gen = _gen(objective=objective, sampler=sampler)
    a, b, c = (
        _sample(gen, 9, 0, iterative),
        _sample(gen, 9, 0, iterative),
        _sample(gen, 9, 1, iterative),
    )
    assert a.shape == (9, 64) and torch.equal(a, b) and not torch.allclose(a, c)


def test_streaming_chunks_equal_full_generation():
    """fill() chunk by chunk (what the runner streams) gives generate()'s tokens exactly,
    and tokens already final never change when later chunks are sampled."""
    gen = _gen()
    pooled, ctx, mask = _text()
    n = 7
    g = torch.Generator().manual_seed(0)
    noise, perm = torch.randn(n, 64, generator=g), torch.randperm(n, generator=g)
    mods, coef = gen.head.schedule(gen.cfg.sampling_steps)
    with torch.no_grad():
        full = gen.generate(pooled, ctx, mask, noise, perm, False, 2.0, mods, coef, 4, 1, 2, 1.0)
        c, cx, cm = gen.encode_condition(pooled, ctx, mask, True)
        tokens, known = torch.zeros(1, n, 64), torch.zeros(1, n, dtype=torch.bool)
        for s, e in [(0, 1), (1, 3), (3, 5), (5, 7)]:
            out = gen.fill(
                tokens[:, :e],
                known[:, :e],
                torch.arange(s, e),
                noise[s:e],
                c,
                cx,
                cm,
                2.0,
                mods,
                coef,
            )
            tokens[0, s:e], known[0, s:e] = out, True
            assert torch.equal(tokens[0, :s], full[:s])
    assert torch.equal(tokens[0], full)


def test_first_token_does_not_depend_on_the_chunking():
    # SiT/Euler (eps-DDIM of an untrained head amplifies the rounding of batch 1 vs 3)
    gen = _gen(objective="sit_velocity", sampler="euler")
    a = _sample(gen, 6, first=1, chunk=1)
    b = _sample(gen, 6, first=3, chunk=3)
    assert torch.allclose(a[0], b[0], atol=1e-5)
    assert not torch.allclose(a[1:], b[1:])


def test_cfg_scale_one_equals_conditional_generation():
    gen = _gen()
    pooled, ctx, mask = _text()
    g = torch.Generator().manual_seed(0)
    noise = torch.randn(4, 64, generator=g)
    mods, coef = gen.head.schedule(gen.cfg.sampling_steps)
    with torch.no_grad():
        cond = gen.encode_condition(pooled, ctx, mask, False)
        guided = gen.encode_condition(pooled, ctx, mask, True)
        idx = torch.arange(4)
        tokens, known = torch.zeros(1, 4, 64), torch.zeros(1, 4, dtype=torch.bool)
        a = gen.fill(tokens, known, idx, noise, *cond, 1.0, mods, coef)
        b = gen.fill(tokens, known, idx, noise, *guided, 1.0, mods, coef)
        c = gen.fill(tokens, known, idx, noise, *guided, 4.0, mods, coef)
    assert torch.allclose(a, b, atol=1e-5) and not torch.allclose(a, c, atol=1e-3)


def test_iterative_order_finalizes_every_token():
    gen = _gen()
    out = _sample(gen, 11, iterative=True)
    assert out.shape == (11, 64) and torch.all(out.abs().sum(1) > 0)


def test_length_prediction_range():
    gen = _gen()
    n = gen.predict_length(torch.randn(5, 384))
    assert n.shape == (5,) and torch.all((n >= 1) & (n <= gen.max_tokens))


@pytest.mark.parametrize("objective", ["ddpm_eps", "sit_velocity"])
@pytest.mark.parametrize("cross", [False, True])
def test_training_loss_backpropagates(objective, cross, seeded):
    sampler = "ddim" if objective == "ddpm_eps" else "euler"
    gen = _gen(objective=objective, sampler=sampler, cross_attention=cross).train()
    pooled, ctx, mask = _text(b=3)
    lengths = torch.tensor([10, 4, 7])
    out = gen.training_loss(torch.randn(3, 10, 64), lengths, pooled, ctx, mask, seeded)
    assert set(out) == {"loss", "diffusion", "length"} and torch.isfinite(out["loss"])
    out["loss"].backward()
    missing = [n for n, p in gen.named_parameters() if p.grad is None]
    # the null condition is only reached through dropout (10%); the rest must get gradients
    assert set(missing) <= {"null_text", "null_ctx"}, missing


def test_word_dropout_acts_in_training_only():
    """Hidden words change the training loss; validation (eval mode) sees every word."""
    kw = {"cross_attention": True, "dropout": 0.0, "cond_drop_prob": 0.0}
    plain, dropping = _gen(**kw), _gen(word_drop_prob=0.5, **kw)
    pooled, ctx, mask = _text(b=4, length=12)
    x, lengths = torch.randn(4, 10, 64), torch.tensor([10, 4, 7, 9])

    def loss(gen):
        g = torch.Generator().manual_seed(1)
        with torch.no_grad():
            return float(gen.training_loss(x, lengths, pooled, ctx, mask, g)["diffusion"])

    assert loss(dropping) == loss(plain)  # both in eval mode
    dropping.train(), plain.train()
    assert loss(dropping) != loss(plain)


def test_condition_dropout_uses_the_null_text(seeded):
    gen = _gen(cond_drop_prob=0.0)
    pooled, ctx, mask = _text(b=2)
    drop = torch.tensor([True, False])
    c, cx, cm = gen.condition(pooled, ctx, mask, drop)
    assert torch.allclose(c[0], gen.text_proj(gen.null_text), atol=1e-6)
    assert torch.allclose(c[1], gen.text_proj(pooled[1]), atol=1e-6)
    assert cm[0].tolist() == [True, False, False, False, False] and torch.equal(cm[1], mask[1])


def test_config_rejects_mismatched_sampler():
    with pytest.raises(ValueError, match="sampler"):
        GeneratorConfig(objective="sit_velocity", sampler="ddim")


@pytest.mark.slow
@pytest.mark.parametrize(
    "objective,head", [("ddpm_eps", "mlp"), ("sit_velocity", "mlp"), ("sit_velocity", "dit")]
)
def test_generator_overfits_two_prompts(objective, head, seeded):
    """Two 'prompts' with fixed token sequences: after training, sampling (temporal order,
    guidance 1) reproduces each prompt's sequence, not the other one."""
    torch.manual_seed(0)
    sampler = "ddim" if objective == "ddpm_eps" else "euler"
    cfg = preset(
        "net.generator",
        "quick",
        cond_drop_prob=0.0,
        dropout=0.0,
        sampling_steps=20,
        head_width=128,
        head_kind=head,
        head_depth=4 if head == "mlp" else 2,
        objective=objective,
        sampler=sampler,
    )
    gen = MaskedAutoregressiveGenerator(cfg).train()
    pooled = torch.nn.functional.normalize(torch.randn(2, 384, generator=seeded), dim=-1)
    latents = torch.randn(2, 6, 64, generator=seeded)
    lengths = torch.tensor([6, 6])
    opt = torch.optim.AdamW(gen.parameters(), lr=2e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, 1500)
    for _ in range(1500):
        loss = gen.training_loss(latents, lengths, pooled, generator=seeded)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
    gen.eval()
    ctx, mask = gen.null_ctx.expand(1, 1, -1), torch.ones(1, 1, dtype=torch.bool)
    for i in range(2):
        out = gen.sample(pooled[i : i + 1], ctx, mask, 6, seed=i, cfg_scale=1.0)
        err, other = (out - latents[i]).abs().mean(), (out - latents[1 - i]).abs().mean()
        assert err < 0.3 * other, (float(err), float(other))
    assert torch.equal(gen.predict_length(pooled), torch.tensor([6, 6]))
