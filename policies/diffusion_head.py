"""The generator's diffusion head: a residual AdaLN MLP that denoises one latent token from
the transformer's output ``z`` (MAR's "SimpleMLPAdaLN", 16 blocks in the paper).

Modulations are split into a ``z`` part and a diffusion-step part,
``mod = A(silu(embed(z))) + B(silu(embed(t)))``: the step part of a fixed-step sampler is then
a table computed once (``schedule``), and each sampling call computes the ``z`` part once for
all its steps. The adaLN projections and the output layer start at zero (AdaLN-Zero).

Classifier-free guidance happens inside the head: both halves (conditional ``z`` and
unconditional ``z``) denoise the *same* noisy token, and the guided prediction
``u + s (c - u)`` moves that one shared sample.

Sampling takes its step table as an argument (``schedule`` makes it), so an exported head
needs only the tables of the step counts it serves, not the step embedder.

``DiTHead`` is the same denoiser and samplers with a small DiT as the network (the paper's
Table 5 compares the two): the token is cut into ``patches`` pieces that attend to each other
in AdaLN-Zero transformer blocks, modulated the same way.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from policies.diffusion import (
    SIT_TIME_SCALE,
    alphas_cumprod,
    ddim_alphas,
    ddim_timesteps,
    q_sample,
    sit_interpolate,
    sit_times,
)
from policies.layers import TimestepEmbedder, modulate


class HeadBlock(nn.Module):
    """x + gate * MLP(modulate(LN(x)))."""

    def __init__(self, width: int):
        super().__init__()
        self.norm = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.fc1 = nn.Linear(width, width)
        self.fc2 = nn.Linear(width, width)

    def forward(self, x: Tensor, shift: Tensor, scale: Tensor, gate: Tensor) -> Tensor:
        h = self.fc2(F.silu(self.fc1(modulate(self.norm(x), shift, scale))))
        return x + gate * h


class DiffusionHead(nn.Module):
    """Denoiser of ``token_dim`` values conditioned on ``cond_dim`` values, with samplers."""

    def __init__(
        self,
        token_dim: int,
        cond_dim: int,
        width: int = 256,
        depth: int = 16,
        objective: str = "ddpm_eps",
        train_timesteps: int = 1000,
        noise_schedule: str = "linear",
        batch_mul: int = 4,
        freq_dim: int = 256,
        x0_clip: float = 0.0,
    ):
        super().__init__()
        if objective not in ("ddpm_eps", "sit_velocity"):
            raise ValueError(f"unknown objective {objective!r}")
        self.token_dim, self.width, self.depth = token_dim, width, depth
        self.is_eps = objective == "ddpm_eps"
        self.heun = False  # SiT only; set by the sampler choice
        self.train_timesteps, self.batch_mul = train_timesteps, batch_mul
        self.time_scale = SIT_TIME_SCALE
        self.x0_clip = float(x0_clip)
        self.n_mod = self._build(token_dim, width, depth)
        self.z_embed = nn.Linear(cond_dim, width)
        self.t_embed = TimestepEmbedder(width, freq_dim)
        self.mod_z = nn.Linear(width, self.n_mod)
        self.mod_t = nn.Linear(width, self.n_mod, bias=False)
        self.final_norm = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.register_buffer("ac", alphas_cumprod(train_timesteps, noise_schedule))
        for m in (self.mod_z, self.mod_t, self.out):
            nn.init.zeros_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)

    # ---- network ---------------------------------------------------------------------------

    def _build(self, token_dim: int, width: int, depth: int) -> int:
        """The input, blocks and output layers; returns the modulation size."""
        self.x_in = nn.Linear(token_dim, width)
        self.blocks = nn.ModuleList([HeadBlock(width) for _ in range(depth)])
        self.out = nn.Linear(width, token_dim)
        return (3 * depth + 2) * width

    def cond_modulation(self, z: Tensor) -> Tensor:
        return self.mod_z(F.silu(self.z_embed(z)))

    def step_modulation(self, t: Tensor) -> Tensor:
        """Step part of the modulations for embedding times ``t`` [S] (float)."""
        return self.mod_t(F.silu(self.t_embed(t)))

    def run(self, x: Tensor, mods: Tensor) -> Tensor:
        """Prediction for noisy tokens ``x`` [R, token_dim] and full modulations [R, n_mod]."""
        w = self.width
        h = self.x_in(x)
        o = 0
        for blk in self.blocks:
            h = blk(
                h, mods[:, o : o + w], mods[:, o + w : o + 2 * w], mods[:, o + 2 * w : o + 3 * w]
            )
            o += 3 * w
        h = modulate(self.final_norm(h), mods[:, o : o + w], mods[:, o + w : o + 2 * w])
        return self.out(h)

    @torch.jit.unused
    def forward(self, x: Tensor, t: Tensor, z: Tensor) -> Tensor:
        """Prediction (eps or velocity) for ``x`` at embedding times ``t`` [R] given ``z``."""
        return self.run(x, self.cond_modulation(z) + self.step_modulation(t))

    # ---- training --------------------------------------------------------------------------

    def loss(self, target: Tensor, z: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Per-row diffusion loss [R] (``batch_mul`` noise draws per row, averaged)."""
        r = target.shape[0]
        m = self.batch_mul
        x0 = target.repeat(m, 1)
        zz = z.repeat(m, 1)
        noise = torch.randn(x0.shape, generator=generator, device=x0.device)
        if self.is_eps:
            t = torch.randint(0, self.train_timesteps, (x0.shape[0],), generator=generator)
            t = t.to(x0.device)
            pred = self.forward(q_sample(x0, t, noise, self.ac), t.float(), zz)
            err = (pred - noise) ** 2
        else:
            t = torch.rand(x0.shape[0], generator=generator, device=x0.device)
            xt, v = sit_interpolate(x0, t, noise)
            err = (self.forward(xt, t * self.time_scale, zz) - v) ** 2
        return err.mean(dim=1).view(m, r).mean(dim=0)

    # ---- sampling --------------------------------------------------------------------------

    def schedule(self, steps: int) -> tuple[Tensor, Tensor]:
        """(step modulations, coefficients) of a ``steps``-step sampler, computed once.

        DDIM: rows per step, coefficients ``(sqrt a_t, sqrt(1-a_t), sqrt a_n, sqrt(1-a_n))``.
        SiT: rows per time ``t_0 = 1 .. t_S = 0``, coefficient ``t``.
        """
        if self.is_eps:
            ts = ddim_timesteps(self.train_timesteps, steps).to(self.ac.device)
            a_t, a_n = ddim_alphas(self.ac, ts)
            coef = torch.stack([a_t.sqrt(), (1 - a_t).sqrt(), a_n.sqrt(), (1 - a_n).sqrt()], 1)
            return self.step_modulation(ts.float()), coef
        times = sit_times(steps).to(self.ac.device)
        return self.step_modulation(times * self.time_scale), times[:, None]

    def _predict(self, x: Tensor, mods: Tensor, guided: bool, cfg: float) -> Tensor:
        if not guided:
            return self.run(x, mods)
        out = self.run(torch.cat([x, x], 0), mods)
        c, u = out.chunk(2, 0)
        return u + cfg * (c - u)

    @torch.jit.export
    def sample_scheduled(
        self,
        z_c: Tensor,
        z_u: Tensor | None,
        noise: Tensor,
        cfg: float,
        step_mods: Tensor,
        coef: Tensor,
    ) -> Tensor:
        """Denoise ``noise`` [R, token_dim] given ``z_c`` [R, D] (and ``z_u`` for guidance)."""
        guided = z_u is not None
        z = torch.cat([z_c, z_u], 0) if z_u is not None else z_c
        mz = self.cond_modulation(z)
        x = noise
        if self.is_eps:
            for i in range(coef.shape[0]):
                eps = self._predict(x, mz + step_mods[i : i + 1], guided, cfg)
                x0 = (x - coef[i, 1] * eps) / coef[i, 0]
                if self.x0_clip > 0.0:  # keep eps consistent with the clipped x0
                    x0 = x0.clamp(-self.x0_clip, self.x0_clip)
                    eps = (x - coef[i, 0] * x0) / coef[i, 1]
                x = coef[i, 2] * x0 + coef[i, 3] * eps
            return x
        for i in range(coef.shape[0] - 1):
            dt = coef[i + 1, 0] - coef[i, 0]
            v = self._predict(x, mz + step_mods[i : i + 1], guided, cfg)
            if self.heun:
                xp = x + dt * v
                v2 = self._predict(xp, mz + step_mods[i + 1 : i + 2], guided, cfg)
                x = x + dt * 0.5 * (v + v2)
            else:
                x = x + dt * v
        return x

    def sample(
        self, z_c: Tensor, z_u: Tensor | None, noise: Tensor, cfg: float = 1.0, steps: int = 10
    ) -> Tensor:
        """Eager convenience: compute the schedule, then sample."""
        mods, coef = self.schedule(steps)
        return self.sample_scheduled(z_c, z_u, noise, cfg, mods, coef)


class DiTBlock(nn.Module):
    """AdaLN-Zero transformer block over a token's patches: attention, then an MLP."""

    def __init__(self, width: int, heads: int, mlp_ratio: int = 4):
        super().__init__()
        self.heads = heads
        self.norm1 = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.qkv = nn.Linear(width, 3 * width)
        self.proj = nn.Linear(width, width)
        self.norm2 = nn.LayerNorm(width, elementwise_affine=False, eps=1e-6)
        self.fc1 = nn.Linear(width, mlp_ratio * width)
        self.fc2 = nn.Linear(mlp_ratio * width, width)

    def attend(self, x: Tensor) -> Tensor:
        r, n, w = x.shape
        qkv = self.qkv(x).view(r, n, 3, self.heads, w // self.heads).permute(2, 0, 3, 1, 4)
        y = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2])
        return self.proj(y.transpose(1, 2).reshape(r, n, w))

    def forward(self, x: Tensor, mods: Tensor) -> Tensor:
        """``x`` [R, P, W]; ``mods`` [R, 6, W]: shift, scale, gate of attention and MLP."""
        m = mods.unsqueeze(2)  # [R, 6, 1, W]: broadcast over the patches
        x = x + m[:, 2] * self.attend(modulate(self.norm1(x), m[:, 0], m[:, 1]))
        h = self.fc2(
            F.gelu(self.fc1(modulate(self.norm2(x), m[:, 3], m[:, 4])), approximate="tanh")
        )
        return x + m[:, 5] * h


class DiTHead(DiffusionHead):
    """``DiffusionHead`` with a DiT over ``patches`` pieces of the token as its network."""

    def __init__(self, token_dim: int, cond_dim: int, patches: int = 8, heads: int = 4, **kw):
        self._shape = (patches, heads)  # read by _build, which the base __init__ calls
        super().__init__(token_dim, cond_dim, **kw)

    def _build(self, token_dim: int, width: int, depth: int) -> int:
        patches, heads = self._shape
        if token_dim % patches:
            raise ValueError(f"token_dim {token_dim} not divisible into {patches} patches")
        if width % heads:
            raise ValueError(f"head width {width} not divisible by {heads} attention heads")
        self.patches = patches
        self.x_in = nn.Linear(token_dim // patches, width)
        self.pos = nn.Parameter(torch.randn(patches, width) * 0.02)
        self.blocks = nn.ModuleList([DiTBlock(width, heads) for _ in range(depth)])
        self.out = nn.Linear(width, token_dim // patches)
        return (6 * depth + 2) * width

    def run(self, x: Tensor, mods: Tensor) -> Tensor:
        r, w = x.shape[0], self.width
        h = self.x_in(x.view(r, self.patches, -1)) + self.pos
        o = 0
        for blk in self.blocks:
            h = blk(h, mods[:, o : o + 6 * w].view(r, 6, w))
            o += 6 * w
        shift, scale = mods[:, o : o + w].unsqueeze(1), mods[:, o + w : o + 2 * w].unsqueeze(1)
        return self.out(modulate(self.final_norm(h), shift, scale)).reshape(r, self.token_dim)
