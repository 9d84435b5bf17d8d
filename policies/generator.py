"""Text -> motion latents: a causal masked-autoregressive transformer with a diffusion head.

Each position ``i`` of the sequence holds either a known latent token (projected) or a learned
mask token, plus a learned position embedding. Attention is *causal*, so the output ``z_i``
depends only on positions ``<= i``: tokens past a chunk never change it, and the streaming
order (finalize left to right in chunks) is exact. The pooled sentence embedding conditions
every block by AdaLN-Zero; optionally the blocks also cross-attend to the encoder's token
states. The diffusion head turns ``z_i`` of a masked position into a token.

Training (``training_loss``): mask ``ceil(cos(pi tau / 2) n)`` tokens (random positions or a
suffix), drop the text condition 10% of the time (for CFG), optionally hide single words from
cross-attention (``word_drop_prob``), and apply the head's diffusion loss on the masked
tokens; a small head on the pooled embedding learns the length.

Sampling (``encode_condition``, ``fill``, ``generate``) is TorchScript-compatible, so the
exported ``generator.ts`` carries the whole algorithm; its noise comes from the caller (one
``[N, token_dim]`` draw per seed), which makes every order deterministic and makes the
streamed tokens identical to the ones ``generate`` returns in temporal order.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from policies.config import GeneratorConfig
from policies.diffusion_head import DiffusionHead, DiTHead
from policies.layers import modulate
from policies.masking import drop_words, sample_training_mask


class SelfAttention(nn.Module):
    """Causal multi-head self-attention."""

    def __init__(self, width: int, heads: int, dropout: float):
        super().__init__()
        self.heads, self.p = heads, dropout
        self.qkv = nn.Linear(width, 3 * width)
        self.proj = nn.Linear(width, width)

    def forward(self, x: Tensor) -> Tensor:
        b, n, w = x.shape
        qkv = self.qkv(x).view(b, n, 3, self.heads, w // self.heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv[0], qkv[1], qkv[2]
        p = self.p if self.training else 0.0
        y = F.scaled_dot_product_attention(q, k, v, dropout_p=p, is_causal=True)
        return self.proj(y.transpose(1, 2).reshape(b, n, w))


class CrossAttention(nn.Module):
    """Attention from tokens to the text encoder's token states (padding masked out)."""

    def __init__(self, width: int, ctx_dim: int, heads: int, dropout: float):
        super().__init__()
        self.heads, self.p = heads, dropout
        self.norm = nn.LayerNorm(width)
        self.q = nn.Linear(width, width)
        self.kv = nn.Linear(ctx_dim, 2 * width)
        self.proj = nn.Linear(width, width)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)

    def forward(self, x: Tensor, ctx: Tensor, ctx_mask: Tensor) -> Tensor:
        b, n, w = x.shape
        h = self.heads
        q = self.q(self.norm(x)).view(b, n, h, w // h).transpose(1, 2)
        kv = self.kv(ctx).view(b, ctx.shape[1], 2, h, w // h).permute(2, 0, 3, 1, 4)
        k, v = kv[0], kv[1]
        p = self.p if self.training else 0.0
        y = F.scaled_dot_product_attention(
            q, k, v, attn_mask=ctx_mask[:, None, None, :], dropout_p=p
        )
        return self.proj(y.transpose(1, 2).reshape(b, n, w))


class Block(nn.Module):
    """Transformer block with AdaLN-Zero text conditioning (shift, scale, gate per branch)."""

    def __init__(self, width: int, heads: int, ff: int, dropout: float, cross: bool, ctx_dim: int):
        super().__init__()
        self.norm1 = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.attn = SelfAttention(width, heads, dropout)
        self.xattn = nn.ModuleList(
            [CrossAttention(width, ctx_dim, heads, dropout)] if cross else []
        )
        self.norm2 = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.ff = nn.Sequential(
            nn.Linear(width, ff),
            nn.GELU(approximate="tanh"),
            nn.Dropout(dropout),
            nn.Linear(ff, width),
        )
        self.ada = nn.Linear(width, 6 * width)
        nn.init.zeros_(self.ada.weight)
        nn.init.zeros_(self.ada.bias)

    def forward(self, x: Tensor, c: Tensor, ctx: Tensor, ctx_mask: Tensor) -> Tensor:
        sa, ca, ga, sm, cm, gm = self.ada(c).unsqueeze(1).chunk(6, dim=-1)
        x = x + ga * self.attn(modulate(self.norm1(x), sa, ca))
        for xa in self.xattn:
            x = x + xa(x, ctx, ctx_mask)
        return x + gm * self.ff(modulate(self.norm2(x), sm, cm))


class MaskedAutoregressiveGenerator(nn.Module):
    """G(text features) -> latent tokens; see the module docstring."""

    def __init__(self, cfg: GeneratorConfig):
        super().__init__()
        self.cfg = cfg
        w = cfg.width
        self.token_dim, self.text_dim, self.max_tokens = cfg.token_dim, cfg.text_dim, cfg.max_tokens
        self.cond_drop_prob, self.prefix_mask_prob = cfg.cond_drop_prob, cfg.prefix_mask_prob
        self.word_drop_prob = cfg.word_drop_prob
        self.tok_in = nn.Linear(cfg.token_dim, w)
        self.mask_token = nn.Parameter(torch.randn(1, 1, w) * 0.02)
        self.pos = nn.Parameter(torch.randn(1, cfg.max_tokens, w) * 0.02)
        self.text_proj = nn.Sequential(nn.Linear(cfg.text_dim, w), nn.SiLU(), nn.Linear(w, w))
        self.null_text = nn.Parameter(torch.randn(cfg.text_dim) * 0.02)
        self.null_ctx = nn.Parameter(torch.randn(1, 1, cfg.text_dim) * 0.02)
        ff = int(round(cfg.ff_mult * w))
        self.blocks = nn.ModuleList(
            [
                Block(w, cfg.heads, ff, cfg.dropout, cfg.cross_attention, cfg.text_dim)
                for _ in range(cfg.depth)
            ]
        )
        self.final_norm = nn.LayerNorm(w, elementwise_affine=False, eps=1e-6)
        self.final_ada = nn.Linear(w, 2 * w)
        nn.init.zeros_(self.final_ada.weight)
        nn.init.zeros_(self.final_ada.bias)
        dit = {"patches": cfg.head_patches, "heads": cfg.head_heads}
        head_cls, extra = (DiTHead, dit) if cfg.head_kind == "dit" else (DiffusionHead, {})
        self.head = head_cls(
            cfg.token_dim,
            w,
            **extra,
            width=cfg.head_width,
            depth=cfg.head_depth,
            objective=cfg.objective,
            train_timesteps=cfg.train_timesteps,
            noise_schedule=cfg.noise_schedule,
            batch_mul=cfg.head_batch_mul,
            x0_clip=cfg.x0_clip,
        )
        self.head.heun = cfg.sampler == "heun"
        self.length_head = nn.Sequential(
            nn.Linear(cfg.text_dim, cfg.length_hidden),
            nn.SiLU(),
            nn.Linear(cfg.length_hidden, cfg.max_tokens),
        )

    # ---- transformer -----------------------------------------------------------------------

    def transformer(
        self, tokens: Tensor, known: Tensor, c: Tensor, ctx: Tensor, ctx_mask: Tensor
    ) -> Tensor:
        """Outputs ``z`` [B, n, width] for tokens [B, n, token_dim] (``known`` [B, n] bool)."""
        n = tokens.shape[1]
        x = torch.where(known[..., None], self.tok_in(tokens), self.mask_token)
        x = x + self.pos[:, :n]
        cs = F.silu(c)
        for blk in self.blocks:
            x = blk(x, cs, ctx, ctx_mask)
        shift, scale = self.final_ada(cs).unsqueeze(1).chunk(2, dim=-1)
        return modulate(self.final_norm(x), shift, scale)

    def condition(
        self, pooled: Tensor, ctx: Tensor, ctx_mask: Tensor, drop: Tensor
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Text embedding ``c`` [B, width] and context; rows with ``drop`` get the null text."""
        pooled = torch.where(drop[:, None], self.null_text[None], pooled)
        null_ctx = self.null_ctx.expand(ctx.shape[0], ctx.shape[1], -1)
        ctx = torch.where(drop[:, None, None], null_ctx, ctx)
        first = torch.zeros_like(ctx_mask)
        first[:, 0] = True
        ctx_mask = torch.where(drop[:, None], first, ctx_mask)
        return self.text_proj(pooled), ctx, ctx_mask

    # ---- training --------------------------------------------------------------------------

    def training_loss(
        self,
        latents: Tensor,
        lengths: Tensor,
        pooled: Tensor,
        ctx: Tensor | None = None,
        ctx_mask: Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> dict[str, Tensor]:
        """Losses for latents [B, N, token_dim] of ``lengths`` [B] tokens and their text.

        ``ctx``/``ctx_mask`` are the encoder's token states [B, L, text_dim] and padding mask
        (needed with cross-attention; a single null token is used otherwise).
        """
        b, n, _ = latents.shape
        if n > self.max_tokens:
            raise ValueError(f"{n} tokens > max_tokens {self.max_tokens}")
        dev = latents.device
        if ctx is None or ctx_mask is None:
            ctx = self.null_ctx.expand(b, 1, -1)
            ctx_mask = torch.ones(b, 1, dtype=torch.bool, device=dev)
        drop = torch.rand(b, generator=generator, device=dev) < self.cond_drop_prob
        c, ctx, ctx_mask = self.condition(pooled, ctx, ctx_mask, drop)
        if self.training and self.word_drop_prob > 0:
            ctx_mask = drop_words(ctx_mask, drop, self.word_drop_prob, generator)
        masked = sample_training_mask(lengths, n, self.prefix_mask_prob, generator)
        z = self.transformer(latents, ~masked, c, ctx, ctx_mask)
        diff = self.head.loss(latents[masked], z[masked], generator).mean()
        target = (lengths - 1).clamp(0, self.max_tokens - 1)
        length = F.cross_entropy(self.length_head(pooled), target)
        return {"loss": diff + 0.1 * length, "diffusion": diff, "length": length}

    # ---- sampling (TorchScript) ------------------------------------------------------------

    @torch.jit.export
    def predict_length(self, pooled: Tensor) -> Tensor:
        """Most likely length [B] in tokens (1..max_tokens) from the pooled text."""
        return self.length_head(pooled).argmax(dim=-1) + 1

    @torch.jit.export
    def encode_condition(
        self, pooled: Tensor, ctx: Tensor, ctx_mask: Tensor, guided: bool
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Condition rows for one prompt: ``[cond]`` or ``[cond, null]`` (for CFG)."""
        if guided:
            pooled = pooled.expand(2, -1)
            ctx = ctx.expand(2, -1, -1)
            ctx_mask = ctx_mask.expand(2, -1)
            drop = torch.tensor([False, True], device=pooled.device)
        else:
            drop = torch.zeros(1, dtype=torch.bool, device=pooled.device)
        return self.condition(pooled, ctx, ctx_mask, drop)

    @torch.jit.export
    def fill(
        self,
        tokens: Tensor,
        known: Tensor,
        targets: Tensor,
        noise: Tensor,
        c: Tensor,
        ctx: Tensor,
        ctx_mask: Tensor,
        cfg: float,
        step_mods: Tensor,
        coef: Tensor,
    ) -> Tensor:
        """Sample the tokens at positions ``targets`` [k] of ``tokens`` [1, n, token_dim].

        ``known`` [1, n] marks finalized tokens (the rest are masked); ``noise`` [k, token_dim]
        is their initial noise. Returns [k, token_dim]. Rows of ``c`` beyond the first are the
        unconditional half for guidance.
        """
        r = c.shape[0]
        z = self.transformer(tokens.expand(r, -1, -1), known.expand(r, -1), c, ctx, ctx_mask)
        zt = z[:, targets]
        z_u = zt[1] if r > 1 else None
        return self.head.sample_scheduled(zt[0], z_u, noise, cfg, step_mods, coef)

    @torch.jit.export
    def generate(
        self,
        pooled: Tensor,
        ctx: Tensor,
        ctx_mask: Tensor,
        noise: Tensor,
        order: Tensor,
        iterative: bool,
        cfg: float,
        mods: Tensor,
        coef: Tensor,
        iterative_steps: int,
        first_chunk: int,
        chunk: int,
        temperature: float,
    ) -> Tensor:
        """All ``N = noise.shape[0]`` tokens [N, token_dim] for one prompt.

        Temporal: left-to-right chunks. Iterative: cosine schedule over ``iterative_steps``,
        finalizing positions in the given permutation ``order`` [N]. ``mods``/``coef``: the
        head's step table (``head.schedule(steps)``).
        """
        n = noise.shape[0]
        c, ctx, ctx_mask = self.encode_condition(pooled, ctx, ctx_mask, cfg != 1.0)
        tokens = torch.zeros(1, n, self.token_dim, device=noise.device)
        known = torch.zeros(1, n, dtype=torch.bool, device=noise.device)
        noise = noise * temperature
        if not iterative:
            s = 0
            size = first_chunk
            while s < n:
                e = min(n, s + size)
                idx = torch.arange(s, e, device=noise.device)
                out = self.fill(
                    tokens[:, :e], known[:, :e], idx, noise[s:e], c, ctx, ctx_mask, cfg, mods, coef
                )
                tokens[0, s:e] = out
                known[0, s:e] = True
                s = e
                size = chunk
            return tokens[0]
        masked = n
        for k in range(iterative_steps):
            left = int(math.floor(n * math.cos(math.pi / 2.0 * (k + 1) / iterative_steps)))
            left = max(0, min(masked - 1, left))
            if k == iterative_steps - 1:
                left = 0
            idx = order[n - masked : n - left]
            out = self.fill(tokens, known, idx, noise[idx], c, ctx, ctx_mask, cfg, mods, coef)
            tokens[0, idx] = out
            known[0, idx] = True
            masked = left
            if masked == 0:
                break
        return tokens[0]

    def sample(
        self,
        pooled: Tensor,
        ctx: Tensor,
        ctx_mask: Tensor,
        num_tokens: int,
        seed: int = 0,
        order: str | None = None,
        cfg_scale: float | None = None,
        steps: int | None = None,
    ) -> Tensor:
        """Eager sampling with the config's settings (evaluation during training)."""
        c = self.cfg
        g = torch.Generator().manual_seed(seed)
        noise = torch.randn(num_tokens, self.token_dim, generator=g)
        perm = torch.randperm(num_tokens, generator=g)
        mods, coef = self.head.schedule(steps or c.sampling_steps)
        with torch.no_grad():
            return self.generate(
                pooled,
                ctx,
                ctx_mask,
                noise,
                perm,
                (order or c.order) == "iterative",
                c.cfg_scale if cfg_scale is None else cfg_scale,
                mods,
                coef,
                c.iterative_steps,
                c.first_chunk_tokens,
                c.chunk_tokens,
                c.temperature,
            )

    def forward(self, tokens: Tensor, known: Tensor, pooled: Tensor) -> Tensor:
        """Transformer outputs for a batch with pooled text only (tests, analysis)."""
        b = tokens.shape[0]
        drop = torch.zeros(b, dtype=torch.bool, device=tokens.device)
        ctx = self.null_ctx.expand(b, 1, -1)
        ctx_mask = torch.ones(b, 1, dtype=torch.bool, device=tokens.device)
        c, ctx, ctx_mask = self.condition(pooled, ctx, ctx_mask, drop)
        return self.transformer(tokens, known, c, ctx, ctx_mask)
