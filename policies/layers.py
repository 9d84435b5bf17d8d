"""Small building blocks shared by the networks (all TorchScript-compatible)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn


def activation(name: str) -> nn.Module:
    return {"relu": nn.ReLU, "silu": nn.SiLU, "gelu": nn.GELU, "elu": nn.ELU}[name]()


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int, act: str = "elu") -> nn.Sequential:
    """Linear layers with ``act`` between them (none after the last)."""
    dims = [in_dim, *hidden]
    layers: list[nn.Module] = []
    for a, b in zip(dims[:-1], dims[1:], strict=True):
        layers += [nn.Linear(a, b), activation(act)]
    layers.append(nn.Linear(dims[-1], out_dim))
    return nn.Sequential(*layers)


def timestep_embedding(t: Tensor, dim: int, max_period: float = 10000.0) -> Tensor:
    """Sinusoidal embedding of (possibly fractional) steps ``t`` [B] -> [B, dim]."""
    half = dim // 2
    freqs = torch.exp(
        -math.log(max_period) * torch.arange(half, dtype=torch.float32, device=t.device) / half
    )
    args = t.to(torch.float32)[:, None] * freqs[None]
    emb = torch.cat([torch.cos(args), torch.sin(args)], dim=-1)
    if dim % 2:
        emb = torch.cat([emb, torch.zeros_like(emb[:, :1])], dim=-1)
    return emb


class TimestepEmbedder(nn.Module):
    """Diffusion step -> vector: sinusoid, then a two-layer MLP (as in DiT/MAR)."""

    def __init__(self, hidden: int, freq_dim: int = 256):
        super().__init__()
        self.freq_dim = freq_dim
        self.mlp = nn.Sequential(nn.Linear(freq_dim, hidden), nn.SiLU(), nn.Linear(hidden, hidden))

    def forward(self, t: Tensor) -> Tensor:
        return self.mlp(timestep_embedding(t, self.freq_dim))


def modulate(x: Tensor, shift: Tensor, scale: Tensor) -> Tensor:
    return x * (1.0 + scale) + shift


class Normalizer(nn.Module):
    """Fixed affine input normalization ``(x - mean) / std``; stats are set from data."""

    def __init__(self, dim: int, eps: float = 1e-6):
        super().__init__()
        self.eps = eps
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def set_stats(self, mean: Tensor, std: Tensor) -> None:
        self.mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.std.copy_(torch.as_tensor(std, dtype=torch.float32).clamp_min(self.eps))

    def forward(self, x: Tensor) -> Tensor:
        return (x - self.mean) / self.std


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def randomize_zero_init_(module: nn.Module, seed: int = 0, std: float = 0.02) -> nn.Module:
    """Give zero-initialized parameters small random values.

    Zero-initialized modulations and output layers make an untrained network an exact
    identity/zero map, which hides wiring errors in parity tests and makes random artifacts
    say nothing; this fills them with N(0, std) (seeded) and leaves the rest as initialized.
    """
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            if p.numel() > 1 and not torch.any(p != 0):
                p.copy_(torch.randn(p.shape, generator=g) * std)
    return module
