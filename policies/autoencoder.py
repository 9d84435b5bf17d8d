"""Causal motion autoencoder: 20 fps features [B, T, D] <-> 5 Hz latent tokens [B, T/4, 64].

Every convolution is left-padded, so latent ``j`` depends only on frames ``<= 4j + 3`` and the
frames of token ``j`` decode from tokens ``<= j``: the decoder can run while the generator is
still streaming. Encoder: conv, then per level a stride-2 causal conv and dilated residual
blocks, then a conv to the latent (mean and log-variance for the VAE). Decoder: the mirror,
with nearest-neighbour upsampling followed by causal convs.

The network works on *normalized* features (dataset mean/std, stored as buffers so the
exported decoder returns raw features) and its latents are normalized too (``latent_mean``,
``latent_std``, set from the encoded training set), which is the space the generator and the
student see.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from policies.config import AutoencoderConfig
from policies.layers import activation


class CausalConv1d(nn.Conv1d):
    """Conv1d padded on the left only; with stride ``s`` and ``T % s == 0``, output ``j``
    sees inputs ``<= s (j + 1) - 1``."""

    def __init__(self, cin: int, cout: int, kernel: int, stride: int = 1, dilation: int = 1):
        super().__init__(cin, cout, kernel, stride=stride, dilation=dilation)
        self.left = dilation * (kernel - 1) - (stride - 1)
        if self.left < 0:
            raise ValueError("kernel must be >= stride")

    def forward(self, x: Tensor) -> Tensor:
        return self._conv_forward(F.pad(x, (self.left, 0)), self.weight, self.bias)


class ResBlock(nn.Module):
    """act -> dilated causal conv -> act -> 1x1 conv, residual (T2M-GPT's ResConv1DBlock)."""

    def __init__(self, width: int, kernel: int, dilation: int, act: str):
        super().__init__()
        self.net = nn.Sequential(
            activation(act),
            CausalConv1d(width, width, kernel, dilation=dilation),
            activation(act),
            nn.Conv1d(width, width, 1),
        )

    def forward(self, x: Tensor) -> Tensor:
        return x + self.net(x)


def res_stack(cfg: AutoencoderConfig, reverse: bool = False) -> nn.Sequential:
    dil = [cfg.dilation_growth**i for i in range(cfg.depth)]
    if reverse:
        dil = dil[::-1]
    return nn.Sequential(*[ResBlock(cfg.width, cfg.kernel_size, d, cfg.activation) for d in dil])


class Encoder(nn.Module):
    def __init__(self, cfg: AutoencoderConfig, out_dim: int):
        super().__init__()
        w = cfg.width
        layers: list[nn.Module] = [CausalConv1d(cfg.feature_dim, w, 3), activation(cfg.activation)]
        for _ in range(cfg.down_levels):
            layers += [CausalConv1d(w, w, 4, stride=2), res_stack(cfg)]
        layers.append(CausalConv1d(w, out_dim, 3))
        self.net = nn.Sequential(*layers)

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x)


class Decoder(nn.Module):
    def __init__(self, cfg: AutoencoderConfig):
        super().__init__()
        w = cfg.width
        layers: list[nn.Module] = [CausalConv1d(cfg.latent_dim, w, 3), activation(cfg.activation)]
        for _ in range(cfg.down_levels):
            layers += [
                res_stack(cfg, reverse=True),
                nn.Upsample(scale_factor=2.0, mode="nearest"),
                CausalConv1d(w, w, 3),
            ]
        layers += [
            CausalConv1d(w, w, 3),
            activation(cfg.activation),
            CausalConv1d(w, cfg.feature_dim, 3),
        ]
        self.net = nn.Sequential(*layers)

    def forward(self, z: Tensor) -> Tensor:
        return self.net(z)


class MotionAutoencoder(nn.Module):
    """AE or VAE over normalized motion features; ``[B, T, D]`` in, ``[B, T/4, 64]`` latents."""

    def __init__(self, cfg: AutoencoderConfig):
        super().__init__()
        self.cfg = cfg
        self.variational = cfg.variational
        self.downsample = cfg.downsample
        self.feature_dim, self.latent_dim = cfg.feature_dim, cfg.latent_dim
        enc_out = 2 * cfg.latent_dim if cfg.variational else cfg.latent_dim
        self.encoder = Encoder(cfg, enc_out)
        self.decoder = Decoder(cfg)
        self.register_buffer("feature_mean", torch.zeros(cfg.feature_dim))
        self.register_buffer("feature_std", torch.ones(cfg.feature_dim))
        self.register_buffer("latent_mean", torch.zeros(cfg.latent_dim))
        self.register_buffer("latent_std", torch.ones(cfg.latent_dim))
        w = torch.ones(cfg.feature_dim)
        w[: cfg.resolved_root_dims] = cfg.root_weight
        self.register_buffer("channel_weight", w / w.mean())

    # ---- normalization ---------------------------------------------------------------------

    def set_feature_stats(self, mean: Tensor, std: Tensor, eps: float = 1e-6) -> None:
        self.feature_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.feature_std.copy_(torch.as_tensor(std, dtype=torch.float32).clamp_min(eps))

    def set_latent_stats(self, mean: Tensor, std: Tensor, eps: float = 1e-6) -> None:
        self.latent_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.latent_std.copy_(torch.as_tensor(std, dtype=torch.float32).clamp_min(eps))

    def normalize(self, raw: Tensor) -> Tensor:
        return (raw - self.feature_mean) / self.feature_std

    def denormalize(self, x: Tensor) -> Tensor:
        return x * self.feature_std + self.feature_mean

    # ---- encode / decode -------------------------------------------------------------------

    def _check_len(self, t: int) -> None:
        if t % self.downsample:
            raise ValueError(f"{t} frames is not a multiple of {self.downsample}; trim the clip")

    def encode_stats(self, x: Tensor) -> tuple[Tensor, Tensor | None]:
        """Raw (un-normalized latent space) posterior mean and log-variance [B, N, 64]."""
        self._check_len(x.shape[1])
        h = self.encoder(x.transpose(1, 2)).transpose(1, 2)
        if self.variational:
            mu, logvar = h.chunk(2, dim=-1)
            return mu, logvar.clamp(-30.0, 20.0)
        return h, None

    def encode(self, x: Tensor) -> Tensor:
        """Normalized latents (posterior mean) of normalized features [B, T, D]."""
        mu, _ = self.encode_stats(x)
        return (mu - self.latent_mean) / self.latent_std

    def decode(self, z: Tensor) -> Tensor:
        """Normalized features [B, 4N, D] of normalized latents [B, N, 64]."""
        h = z * self.latent_std + self.latent_mean
        return self.decoder(h.transpose(1, 2)).transpose(1, 2)

    def forward(self, x: Tensor) -> Tensor:
        return self.decode(self.encode(x))

    # ---- training --------------------------------------------------------------------------

    def loss(
        self, x: Tensor, mask: Tensor | None = None, generator: torch.Generator | None = None
    ) -> dict[str, Tensor]:
        """Reconstruction (smooth L1, root channels weighted), velocity and KL terms.

        ``x``: normalized features [B, T, D]; ``mask`` [B, T] marks valid frames.
        """
        mu, logvar = self.encode_stats(x)
        h = mu
        kl = torch.zeros((), device=x.device)
        if logvar is not None:
            std = torch.exp(0.5 * logvar)
            h = mu + std * torch.randn(mu.shape, generator=generator, device=x.device)
            kl = 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar).sum(-1).mean()
        rec = self.decoder(h.transpose(1, 2)).transpose(1, 2)
        m = torch.ones(x.shape[:2], device=x.device) if mask is None else mask.float()
        per = F.smooth_l1_loss(rec, x, reduction="none") * self.channel_weight
        recon = (per.mean(-1) * m).sum() / m.sum().clamp_min(1.0)
        dm = m[:, 1:] * m[:, :-1]
        dv = F.smooth_l1_loss(rec.diff(dim=1), x.diff(dim=1), reduction="none").mean(-1)
        vel = (dv * dm).sum() / dm.sum().clamp_min(1.0)
        total = recon + self.cfg.velocity_weight * vel + self.cfg.kl_weight * kl
        return {"loss": total, "recon": recon, "velocity": vel, "kl": kl}


class DecoderExport(nn.Module):
    """What ``decoder.ts`` holds: normalized latents [B, N, 64] -> raw features [B, 4N, D]."""

    def __init__(self, ae: MotionAutoencoder):
        super().__init__()
        self.decoder = copy.deepcopy(ae.decoder)
        self.feature_dim, self.latent_dim, self.downsample = (
            ae.feature_dim,
            ae.latent_dim,
            ae.downsample,
        )
        self.register_buffer("latent_mean", ae.latent_mean.clone())
        self.register_buffer("latent_std", ae.latent_std.clone())
        self.register_buffer("feature_mean", ae.feature_mean.clone())
        self.register_buffer("feature_std", ae.feature_std.clone())

    def forward(self, z: Tensor) -> Tensor:
        h = z * self.latent_std + self.latent_mean
        x = self.decoder(h.transpose(1, 2)).transpose(1, 2)
        return x * self.feature_std + self.feature_mean
