"""Schedules, fixed-step samplers and the diffusion head (determinism, CFG, objectives)."""

from __future__ import annotations

import math

import pytest
import torch

from policies.diffusion import (
    alphas_cumprod,
    ddim_timesteps,
    ddim_x0_coefficients,
    q_sample,
    sit_interpolate,
    sit_times,
)
from policies.diffusion_head import DiffusionHead
from policies.layers import randomize_zero_init_

SAMPLERS = [("ddpm_eps", False), ("sit_velocity", False), ("sit_velocity", True)]


@pytest.mark.parametrize("schedule", ["cosine", "linear"])
def test_alphas_cumprod_decrease_in_unit_interval(schedule):
    ac = alphas_cumprod(1000, schedule)
    assert ac.shape == (1000,)
    assert torch.all(ac[1:] < ac[:-1]) and 0 < ac[-1] < ac[0] < 1


def test_ddim_timesteps():
    assert ddim_timesteps(1000, 1).tolist() == [999]
    ts = ddim_timesteps(100, 10)
    assert ts[0] == 99 and ts[-1] == 0 and len(set(ts.tolist())) == 10
    with pytest.raises(ValueError):
        ddim_timesteps(10, 11)


def test_ddim_with_a_perfect_x0_predictor_returns_x0():
    """DDIM (eta = 0) with x0-prediction recovers x0 from any noise when x0 is predicted."""
    ac = alphas_cumprod(100)
    x0, noise = torch.randn(4, 23), torch.randn(4, 23)
    for steps in (1, 2, 5, 10):
        ts = ddim_timesteps(100, steps)
        cx, c0 = ddim_x0_coefficients(ac, ts)
        assert cx[-1] == 0.0 and c0[-1] == pytest.approx(1.0)
        x = noise
        for i in range(steps):
            x = cx[i] * x + c0[i] * x0
        assert torch.allclose(x, x0, atol=1e-6)
        # intermediate iterates lie on the forward process of x0 with the start's implied eps
        a0 = ac[ts[0]]
        eps = (noise - a0.sqrt() * x0) / (1 - a0).sqrt()
        x = noise
        for i in range(steps - 1):
            x = cx[i] * x + c0[i] * x0
            assert torch.allclose(x, q_sample(x0, ts[i + 1].expand(4), eps, ac), atol=1e-5)


def test_sit_path():
    x0, e = torch.randn(3, 8), torch.randn(3, 8)
    xt, v = sit_interpolate(x0, torch.tensor([0.0, 0.5, 1.0]), e)
    assert torch.allclose(xt[0], x0[0]) and torch.allclose(xt[2], e[2])
    assert torch.allclose(v, e - x0)
    assert sit_times(4).tolist() == [1.0, 0.75, 0.5, 0.25, 0.0]


def _head(objective: str, heun: bool = False, **kw) -> DiffusionHead:
    h = DiffusionHead(16, 12, width=32, depth=3, objective=objective, train_timesteps=100, **kw)
    h.heun = heun
    return randomize_zero_init_(h, std=0.1).eval()


@pytest.mark.parametrize(("objective", "heun"), SAMPLERS)
def test_samplers_are_deterministic_for_fixed_noise(objective, heun):
    head = _head(objective, heun)
    z, noise = torch.randn(5, 12), torch.randn(5, 16)
    with torch.no_grad():
        a = head.sample(z, None, noise, 1.0, 6)
        b = head.sample(z, None, noise.clone(), 1.0, 6)
        c = head.sample(z, None, torch.randn(5, 16), 1.0, 6)
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)


@pytest.mark.parametrize(("objective", "heun"), SAMPLERS)
def test_cfg_scale_one_equals_conditional(objective, heun):
    head = _head(objective, heun)
    z_c, z_u, noise = torch.randn(4, 12), torch.randn(4, 12), torch.randn(4, 16)
    with torch.no_grad():
        cond = head.sample(z_c, None, noise, 1.0, 5)
        guided1 = head.sample(z_c, z_u, noise, 1.0, 5)
        guided3 = head.sample(z_c, z_u, noise, 3.0, 5)
        same = head.sample(z_c, z_c.clone(), noise, 3.0, 5)
    assert torch.allclose(guided1, cond, atol=1e-5)
    assert not torch.allclose(guided3, cond, atol=1e-3)
    # both halves share one noisy sample: with identical halves guidance changes nothing
    assert torch.allclose(same, cond, atol=1e-5)


def test_cfg_is_applied_to_the_prediction_with_shared_noise():
    """One DDIM step by hand: both halves see the same x_T; the guided eps moves it."""
    head = _head("ddpm_eps")
    z_c, z_u, x = torch.randn(2, 12), torch.randn(2, 12), torch.randn(2, 16)
    s = 2.5
    mods, coef = head.schedule(1)
    with torch.no_grad():
        got = head.sample_scheduled(z_c, z_u, x, s, mods, coef)
        t = torch.full((2,), 99.0)
        ec, eu = head.forward(x, t, z_c), head.forward(x, t, z_u)
    eps = eu + s * (ec - eu)
    a = float(head.ac[99])
    x0 = (x - math.sqrt(1 - a) * eps) / math.sqrt(a)  # one step: the sample is x0_hat
    assert torch.allclose(got, x0, atol=1e-4, rtol=1e-4)


def test_x0_clip_bounds_ddim_estimates():
    head = _head("ddpm_eps", x0_clip=2.0)
    with torch.no_grad():
        out = head.sample(torch.randn(8, 12), None, torch.randn(8, 16) * 3, 1.0, 4)
    assert out.abs().max() <= 2.0 + 1e-5


@pytest.mark.parametrize("objective", ["ddpm_eps", "sit_velocity"])
def test_head_loss_trains(objective, seeded):
    """The head learns to denoise two different tokens from two conditions (with the
    generator's defaults: 1000 linear DDPM steps, x0 clipped to +-5, 20 sampler steps)."""
    head = DiffusionHead(8, 4, width=64, depth=2, objective=objective, x0_clip=5.0)
    z = torch.eye(4)[:2]
    x0 = torch.randn(2, 8, generator=seeded)
    opt = torch.optim.Adam(head.parameters(), lr=3e-3)
    losses = []
    for _ in range(300):
        loss = head.loss(x0, z, seeded).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert sum(losses[-30:]) / 30 < 0.5 * sum(losses[:30]) / 30
    head.heun = objective == "sit_velocity"
    with torch.no_grad():
        out = head.eval().sample(z, None, torch.randn(2, 8, generator=seeded), 1.0, 20)
    assert (out - x0).abs().mean() < 0.5 * x0.abs().mean()
