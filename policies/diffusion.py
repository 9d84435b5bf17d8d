"""Noise schedules and fixed-step samplers shared by the diffusion head and the student.

Two families, both with a *fixed* number of sampling steps so latency is known in advance:

* DDPM (discrete steps ``0..T-1``, ``x_t = sqrt(a_t) x0 + sqrt(1 - a_t) eps``) trained to
  predict ``eps`` (generator head) or ``x0`` (student), sampled with deterministic DDIM
  (eta = 0) on evenly spaced steps from ``T-1`` down to ``0``.
* SiT linear path (``x_t = (1 - t) x0 + t eps``, ``t`` in [0, 1]) trained to predict the
  velocity ``eps - x0``, sampled with Euler or Heun from ``t = 1`` to ``0``.

Step embeddings of SiT times use ``1000 t`` so both families share one embedder.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

SIT_TIME_SCALE = 1000.0


def alphas_cumprod(num_steps: int, schedule: str = "cosine") -> Tensor:
    """Cumulative signal fractions ``a_t`` for ``t = 0..T-1`` (float32, decreasing)."""
    if schedule == "cosine":  # Nichol & Dhariwal 2021
        s = 0.008
        x = np.linspace(0, num_steps, num_steps + 1, dtype=np.float64)
        f = np.cos(((x / num_steps) + s) / (1 + s) * math.pi / 2) ** 2
        betas = np.clip(1 - f[1:] / f[:-1], 0.0, 0.999)
    elif schedule == "linear":  # DDPM, scaled to T
        scale = 1000.0 / num_steps
        betas = np.linspace(scale * 1e-4, scale * 0.02, num_steps, dtype=np.float64)
    else:
        raise ValueError(f"unknown noise schedule {schedule!r}")
    return torch.tensor(np.cumprod(1.0 - betas), dtype=torch.float32)


def ddim_timesteps(num_train: int, steps: int) -> Tensor:
    """``steps`` evenly spaced training steps from ``T-1`` down to ``0`` (one step: ``T-1``)."""
    if steps < 1 or steps > num_train:
        raise ValueError("DDIM steps outside [1, num_train]")
    return torch.linspace(float(num_train - 1), 0.0, steps).round().to(torch.long)


def ddim_alphas(ac: Tensor, timesteps: Tensor) -> tuple[Tensor, Tensor]:
    """``(a_t, a_next)`` per DDIM step; after the last step ``a_next = 1`` (clean data)."""
    a_t = ac[timesteps]
    a_n = torch.cat([a_t[1:], torch.ones(1, dtype=a_t.dtype, device=a_t.device)])
    return a_t, a_n


def ddim_x0_coefficients(ac: Tensor, timesteps: Tensor) -> tuple[Tensor, Tensor]:
    """Per-step ``(c_x, c_0)`` so that ``x_next = c_x * x_t + c_0 * x0_hat`` (eta = 0).

    From ``eps_hat = (x_t - sqrt(a_t) x0_hat) / sqrt(1 - a_t)`` and
    ``x_next = sqrt(a_n) x0_hat + sqrt(1 - a_n) eps_hat``.
    """
    a_t, a_n = ddim_alphas(ac.to(torch.float64), timesteps)
    r = torch.sqrt(1.0 - a_n) / torch.sqrt(1.0 - a_t)
    return r.float(), (torch.sqrt(a_n) - r * torch.sqrt(a_t)).float()


def q_sample(x0: Tensor, t: Tensor, noise: Tensor, ac: Tensor) -> Tensor:
    """Forward process sample ``x_t`` for integer steps ``t`` [B]."""
    a = ac[t].view(-1, *([1] * (x0.dim() - 1)))
    return a.sqrt() * x0 + (1.0 - a).sqrt() * noise


def sit_interpolate(x0: Tensor, t: Tensor, noise: Tensor) -> tuple[Tensor, Tensor]:
    """SiT linear path point ``x_t`` and its velocity target for times ``t`` [B] in [0, 1]."""
    tt = t.view(-1, *([1] * (x0.dim() - 1)))
    return (1.0 - tt) * x0 + tt * noise, noise - x0


def sit_times(steps: int) -> Tensor:
    """``steps + 1`` times from 1 (noise) to 0 (data)."""
    return torch.linspace(1.0, 0.0, steps + 1)
