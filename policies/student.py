"""The deployable student: a diffusion denoiser over the 23 actions, and its baselines.

``DiffusionStudent``: an MLP backbone (``depth`` x ``width``, the paper's 4 x 256) denoises a
noisy action; the condition (the 750-value history and the 64-value latent, or the 69-value
reference targets for the explicit baseline) passes through a projection and ``cond_depth``
SiLU + linear layers; it and the diffusion step enter every layer by AdaLN, and the final
layer sees the condition again. It predicts ``x0`` (the action) and is
sampled with deterministic DDIM. Modulations are split into a condition part and a step part,
``mod = A(silu(c)) + B(silu(e(t)))``, so at run time the condition part is computed once per
control tick and the step part is a table (``policies.student_fast``).

``MLPStudent``: the plain baseline, ``[history, latent] -> action``.

With ``action_horizon`` H > 1 both predict H actions at once (the loss sees the teacher's
labels of the next H - 1 ticks too, as diffusion policy predicts action sequences);
``sample`` returns the first, the one executed, so the run-time contract stays one action.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from policies.config import StudentConfig
from policies.diffusion import alphas_cumprod, ddim_timesteps, ddim_x0_coefficients, q_sample
from policies.layers import Normalizer, TimestepEmbedder, mlp, modulate


class DiffusionStudent(nn.Module):
    """x0-predicting AdaLN-MLP denoiser; ``sample`` runs DDIM with ``steps`` steps."""

    def __init__(self, cfg: StudentConfig):
        super().__init__()
        self.cfg = cfg
        w, c = cfg.width, cfg.cond_width
        self.width, self.depth, self.action_dim = w, cfg.depth, cfg.action_dim
        self.out_dim = cfg.out_dim
        self.history_dim, self.cond_dim = cfg.history_dim, cfg.cond_dim
        self.train_timesteps = cfg.train_timesteps
        self.history_norm = Normalizer(cfg.history_dim)
        self.cond_norm = Normalizer(cfg.cond_dim)
        self.history_embed = nn.Linear(cfg.history_dim, c)
        self.cond_embed = nn.Linear(cfg.cond_dim, c)
        self.cond_mlp = nn.Sequential(
            *[m for _ in range(cfg.cond_depth) for m in (nn.SiLU(), nn.Linear(c, c))]
        )
        self.t_embed = TimestepEmbedder(c, cfg.freq_dim)
        self.n_mod = (3 * cfg.depth + 2) * w
        self.mod_c = nn.Linear(c, self.n_mod)
        self.mod_t = nn.Linear(c, self.n_mod, bias=False)
        self.x_in = nn.Linear(cfg.out_dim, w)
        self.layers = nn.ModuleList([nn.Linear(w, w) for _ in range(cfg.depth)])
        self.out = nn.Linear(w, cfg.out_dim)
        self.out_c = nn.Linear(c, cfg.out_dim, bias=False)  # the final layer sees c
        self.out_t = nn.Linear(c, cfg.out_dim, bias=False)
        self.register_buffer("ac", alphas_cumprod(cfg.train_timesteps, cfg.noise_schedule))
        for m in (self.mod_c, self.mod_t):
            nn.init.zeros_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)

    def condition(self, history: Tensor, cond: Tensor) -> Tensor:
        """Per-tick condition embedding ``c`` [B, cond_width] (before the SiLU)."""
        h = self.history_embed(self.history_norm(history)) + self.cond_embed(self.cond_norm(cond))
        return self.cond_mlp(h)

    def denoise(self, x_t: Tensor, t: Tensor, c: Tensor) -> Tensor:
        """x0 prediction [B, H * A] for noisy actions at integer steps ``t`` [B] and condition c."""
        sc, st = F.silu(c), F.silu(self.t_embed(t.float()))
        mods = self.mod_c(sc) + self.mod_t(st)
        w = self.width
        h = self.x_in(x_t)
        o = 0
        for lin in self.layers:
            shift, scale, gate = (
                mods[:, o : o + w],
                mods[:, o + w : o + 2 * w],
                mods[:, o + 2 * w : o + 3 * w],
            )
            y = F.layer_norm(h, (w,), eps=1e-6)
            h = h + gate * F.silu(lin(modulate(y, shift, scale)))
            o += 3 * w
        y = modulate(
            F.layer_norm(h, (w,), eps=1e-6), mods[:, o : o + w], mods[:, o + w : o + 2 * w]
        )
        return self.out(y) + self.out_c(sc) + self.out_t(st)

    def forward(self, x_t: Tensor, t: Tensor, history: Tensor, cond: Tensor) -> Tensor:
        return self.denoise(x_t, t, self.condition(history, cond))

    def loss(
        self,
        action: Tensor,
        history: Tensor,
        cond: Tensor,
        generator: torch.Generator | None = None,
        weight: Tensor | None = None,
    ) -> Tensor:
        """DAgger regression on the x0 prediction: ``|| a - a_hat(x_t, t) ||^2``, ``t`` drawn
        from all training steps or only the sampler's (``loss_timesteps``); ``action`` is
        [B, H * A], the label chunk."""
        b = action.shape[0]
        if self.cfg.loss_timesteps == "sampler":
            ts = ddim_timesteps(self.train_timesteps, self.cfg.ddim_steps)
            t = ts[torch.randint(0, len(ts), (b,), generator=generator)].to(action.device)
        else:
            t = torch.randint(0, self.train_timesteps, (b,), generator=generator)
            t = t.to(action.device)
        noise = torch.randn(action.shape, generator=generator, device=action.device)
        pred = self.forward(q_sample(action, t, noise, self.ac), t, history, cond)
        err = (pred - action).pow(2).mean(-1)
        return err.mean() if weight is None else (err * weight).sum() / weight.sum()

    @torch.no_grad()
    def sample(self, history: Tensor, cond: Tensor, noise: Tensor, steps: int) -> Tensor:
        """The executed action [B, A] of ``sample_chunk``."""
        return self.sample_chunk(history, cond, noise, steps)[:, : self.action_dim]

    @torch.no_grad()
    def sample_chunk(self, history: Tensor, cond: Tensor, noise: Tensor, steps: int) -> Tensor:
        """Deterministic DDIM (eta = 0) in ``steps`` steps from ``noise``: [B, A] for the
        executed action (the later ones start from zero) or [B, H * A]; [B, H * A] out."""
        c = self.condition(history, cond)
        ts = ddim_timesteps(self.train_timesteps, steps)
        cx, c0 = ddim_x0_coefficients(self.ac, ts)
        x = pad_noise(noise, self.out_dim)
        for i in range(len(ts)):
            x0 = self.denoise(x, ts[i].expand(x.shape[0]), c)
            x = cx[i] * x + c0[i] * x0
        return x


class MLPStudent(nn.Module):
    """Baseline: ``[norm(history), norm(latent)] -> action`` with an MLP; no diffusion."""

    def __init__(self, cfg: StudentConfig):
        super().__init__()
        self.cfg = cfg
        self.history_dim, self.cond_dim, self.action_dim = (
            cfg.history_dim,
            cfg.cond_dim,
            cfg.action_dim,
        )
        self.history_norm = Normalizer(cfg.history_dim)
        self.cond_norm = Normalizer(cfg.cond_dim)
        self.out_dim = cfg.out_dim
        self.net = mlp(cfg.history_dim + cfg.cond_dim, [cfg.width] * cfg.depth, cfg.out_dim, "elu")

    def forward(self, history: Tensor, cond: Tensor) -> Tensor:
        return self.net(torch.cat([self.history_norm(history), self.cond_norm(cond)], -1))

    def loss(
        self,
        action: Tensor,
        history: Tensor,
        cond: Tensor,
        generator: torch.Generator | None = None,
        weight: Tensor | None = None,
    ) -> Tensor:
        err = (self.forward(history, cond) - action).pow(2).mean(-1)
        return err.mean() if weight is None else (err * weight).sum() / weight.sum()

    @torch.no_grad()
    def sample(self, history: Tensor, cond: Tensor, noise: Tensor, steps: int) -> Tensor:
        return self.forward(history, cond)[:, : self.action_dim]


def pad_noise(noise: Tensor, out_dim: int) -> Tensor:
    """``noise`` for the executed action, zeros (DDIM's default start) for the later ones."""
    if noise.shape[1] == out_dim:
        return noise
    return torch.cat([noise, noise.new_zeros([noise.shape[0], out_dim - noise.shape[1]])], 1)


def build_student(cfg: StudentConfig) -> nn.Module:
    """The student of ``cfg.kind`` (explicit = the diffusion student on reference targets)."""
    return MLPStudent(cfg) if cfg.kind == "mlp" else DiffusionStudent(cfg)
