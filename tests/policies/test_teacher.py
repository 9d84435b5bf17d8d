"""MoE teacher actor-critic: gate, mixture, distribution, critic, normalization."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from policies.config import TeacherConfig
from policies.teacher import RunningNormalizer, TeacherActorCritic
from rgd.config import preset


@pytest.fixture
def teacher():
    torch.manual_seed(0)
    return TeacherActorCritic(preset("net.teacher", "quick"))


def test_paper_sizes():
    cfg = preset("net.teacher", "paper")
    t = TeacherActorCritic(cfg)
    assert cfg.num_experts == 5 and len(t.actor.experts) == 5
    widths = [m.out_features for m in t.actor.experts[0] if isinstance(m, torch.nn.Linear)]
    assert widths == [512, 256, 128, 23]
    assert [m.out_features for m in t.critic if isinstance(m, torch.nn.Linear)] == [
        512,
        256,
        128,
        1,
    ]
    assert cfg.obs_dim == 5 * 75 + 62 + 69


def test_gate_sums_to_one_and_action_is_the_weighted_sum(teacher):
    obs = torch.randn(16, teacher.cfg.obs_dim) * 3
    mean, probs, acts = teacher.actor(teacher._obs(obs))
    assert probs.shape == (16, 5) and acts.shape == (16, 5, 23)
    assert torch.allclose(probs.sum(-1), torch.ones(16), atol=1e-6) and torch.all(probs >= 0)
    manual = sum(
        probs[:, i : i + 1] * teacher.actor.experts[i](teacher._obs(obs)) for i in range(5)
    )
    assert torch.allclose(mean, manual, atol=1e-6)
    assert torch.allclose(teacher(obs), mean)


def test_distribution_uses_the_learned_log_std(teacher):
    obs = torch.randn(4, teacher.cfg.obs_dim)
    with torch.no_grad():
        teacher.log_std.fill_(np.log(0.3))
    d = teacher.distribution(obs)
    assert torch.allclose(d.stddev, torch.full((4, 23), 0.3))
    a, logp = teacher.act(obs)
    lp, ent, v = teacher.evaluate(obs, a)
    assert torch.allclose(lp, logp) and ent.shape == (4,) and v.shape == (4,)
    (lp.sum() + v.sum()).backward()
    assert teacher.log_std.grad is not None


def test_running_normalizer_matches_numpy():
    rn = RunningNormalizer(3)
    rng = np.random.default_rng(0)
    batches = [rng.normal(5, 2, size=(n, 3)) for n in (7, 100, 33)]
    for b in batches:
        rn.update(torch.tensor(b, dtype=torch.float32))
    allx = np.concatenate(batches)
    assert np.allclose(rn.mean.numpy(), allx.mean(0), atol=1e-4)
    assert np.allclose(rn.var.numpy(), allx.var(0), atol=1e-3)
    z = rn(torch.tensor(allx, dtype=torch.float32)).numpy()
    assert np.allclose(z.mean(0), 0, atol=1e-3) and np.allclose(z.std(0), 1, atol=1e-3)


def test_normalization_lives_in_the_module(teacher):
    obs = torch.randn(64, teacher.cfg.obs_dim) * 10 + 4
    before = teacher(obs)
    teacher.update_normalization(obs)
    after = teacher(obs)
    assert not torch.allclose(before, after)
    state = teacher.state_dict()
    assert "obs_norm.mean" in state and "critic_norm.var" in state
    other = TeacherActorCritic(teacher.cfg)
    other.load_state_dict(state)
    assert torch.allclose(other(obs), after)


def test_normalization_can_be_disabled():
    t = TeacherActorCritic(
        TeacherConfig(normalize_obs=False, actor_hidden=(8,), gate_hidden=(8,), critic_hidden=(8,))
    )
    obs = torch.randn(5, t.cfg.obs_dim)
    t.update_normalization(obs)
    assert float(t.obs_norm.count) == 0
