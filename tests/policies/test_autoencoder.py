"""Causal motion autoencoder: shapes, causality, loss weighting, and a real-clip overfit."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from policies.autoencoder import DecoderExport, MotionAutoencoder
from policies.config import AutoencoderConfig
from rgd.config import preset

CLIP = "data/humanml3d_example/new_joint_vecs/012314.npy"


def _ae(feature_dim=263, **kw) -> MotionAutoencoder:
    return MotionAutoencoder(AutoencoderConfig(feature_dim=feature_dim, width=32, depth=2, **kw))


@pytest.mark.parametrize("feature_dim", [263, 272])
@pytest.mark.parametrize("variational", [False, True])
def test_shapes_and_losses(feature_dim, variational, seeded):
    ae = _ae(feature_dim, variational=variational)
    x = torch.randn(2, 24, feature_dim)
    z = ae.encode(x)
    assert z.shape == (2, 6, 64) and z.dtype == torch.float32
    assert ae.decode(z).shape == (2, 24, feature_dim)
    out = ae.loss(x, generator=seeded)
    assert set(out) == {"loss", "recon", "velocity", "kl"}
    assert torch.isfinite(out["loss"])
    assert (out["kl"] > 0) == variational
    out["loss"].backward()
    assert all(p.grad is not None for p in ae.parameters())


def test_length_must_be_a_multiple_of_the_downsampling():
    with pytest.raises(ValueError, match="multiple of 4"):
        _ae().encode(torch.randn(1, 10, 263))


@pytest.mark.parametrize("t", [0, 3, 5])
def test_encoder_is_causal(t):
    """Latent j depends only on frames <= 4j + 3: changing frames after 4t+3 keeps <= t."""
    ae = _ae().eval()
    x = torch.randn(1, 32, 263)
    y = x.clone()
    y[:, 4 * t + 4 :] += torch.randn_like(y[:, 4 * t + 4 :])
    with torch.no_grad():
        zx, zy = ae.encode(x), ae.encode(y)
    assert torch.equal(zx[:, : t + 1], zy[:, : t + 1])
    assert not torch.allclose(zx[:, t + 1 :], zy[:, t + 1 :])


@pytest.mark.parametrize("t", [1, 4])
def test_decoder_is_causal(t):
    """Frames of token j decode from tokens <= j."""
    ae = _ae().eval()
    z = torch.randn(1, 8, 64)
    w = z.clone()
    w[:, t:] += 1.0
    with torch.no_grad():
        fx, fw = ae.decode(z), ae.decode(w)
    assert torch.equal(fx[:, : 4 * t], fw[:, : 4 * t])
    assert not torch.allclose(fx[:, 4 * t :], fw[:, 4 * t :])


@pytest.mark.parametrize(("feature_dim", "root"), [(263, 4), (272, 8)])
def test_root_channels_weigh_more(feature_dim, root):
    w = _ae(feature_dim, root_weight=3.0).channel_weight
    assert torch.allclose(w[:root], 3.0 * w[root])
    assert torch.allclose(w[root:], w[root])
    assert torch.isclose(w.mean(), torch.tensor(1.0))


def test_normalization_round_trip_and_decoder_export():
    ae = _ae().eval()
    mean, std = torch.randn(263), torch.rand(263) + 0.5
    ae.set_feature_stats(mean, std)
    ae.set_latent_stats(torch.randn(64), torch.rand(64) + 0.5)
    raw = torch.randn(1, 8, 263)
    assert torch.allclose(ae.denormalize(ae.normalize(raw)), raw, atol=1e-5)
    z = torch.randn(1, 2, 64)
    with torch.no_grad():
        want = ae.denormalize(ae.decode(z))
        assert torch.allclose(DecoderExport(ae)(z), want, atol=1e-6)


def _overfit(shared_dir, steps: int, variational: bool) -> tuple[float, float]:
    """(MAE before, MAE after) training on the first 160 frames, in normalized units."""
    x = np.load(shared_dir / CLIP)[:160]
    mean = np.load(shared_dir / "data/humanml3d_example/Mean.npy")
    std = np.load(shared_dir / "data/humanml3d_example/Std.npy")
    torch.manual_seed(0)
    cfg = preset("net.autoencoder", "quick", variational=variational, kl_weight=1e-6)
    ae = MotionAutoencoder(cfg)
    ae.set_feature_stats(torch.tensor(mean), torch.tensor(std))
    xn = ae.normalize(torch.tensor(x, dtype=torch.float32))[None]

    def mae() -> float:
        ae.eval()
        with torch.no_grad():
            return float((ae(xn) - xn).abs().mean())

    before = mae()
    ae.train()
    opt = torch.optim.Adam(ae.parameters(), lr=2e-3)
    g = torch.Generator().manual_seed(0)
    for _ in range(steps):
        loss = ae.loss(xn, generator=g)["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    return before, mae()


def test_overfits_the_real_clip(shared_dir):
    """The quick AE reconstructs 8 s of the real HumanML3D clip (normalized) after 150 steps."""
    before, after = _overfit(shared_dir, 150, variational=False)
    assert after < 0.3 * before, (before, after)


@pytest.mark.slow
def test_vae_overfits_the_real_clip_closely(shared_dir):
    before, after = _overfit(shared_dir, 800, variational=True)
    assert after < 0.1 * before, (before, after)
