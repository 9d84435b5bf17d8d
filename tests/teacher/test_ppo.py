"""PPO pieces: GAE against a hand computation; the update moves towards better actions."""

from __future__ import annotations

import pytest
import torch

from policies.config import TeacherConfig
from policies.teacher import TeacherActorCritic
from train.teacher.config import PPOConfig
from train.teacher.dist import Dist
from train.teacher.ppo import PPO, Rollout, gae


def test_gae_hand_computed():
    # one env, 3 steps, episode ends after step 1; gamma 0.5, lambda 0.5
    r = torch.tensor([[1.0], [2.0], [3.0]])
    v = torch.tensor([[0.5], [1.0], [1.5]])
    d = torch.tensor([[0.0], [1.0], [0.0]])
    last = torch.tensor([2.0])
    adv, ret = gae(r, v, d, last, gamma=0.5, lam=0.5)
    d2 = 3.0 + 0.5 * 2.0 - 1.5  # 2.5
    d1 = 2.0 - 1.0  # done: no bootstrap -> 1.0
    d0 = 1.0 + 0.5 * 1.0 - 0.5  # 1.0
    a0 = d0 + 0.25 * d1  # 1.25
    assert adv[:, 0].tolist() == pytest.approx([a0, d1, d2])
    assert ret[:, 0].tolist() == pytest.approx([a0 + 0.5, d1 + 1.0, d2 + 1.5])


def _net(**kw) -> TeacherActorCritic:
    return TeacherActorCritic(
        TeacherConfig(
            proprio_history=1,
            actor_hidden=(16,),
            gate_hidden=(8,),
            critic_hidden=(16,),
            num_experts=2,
            **kw,
        )  # fmt: skip
    )


def _rollout(net: TeacherActorCritic, t: int, n: int, advantage=None) -> Rollout:
    """A (t, n) rollout sampled from ``net``; ``advantage(actions)`` gives the advantages
    (and rewards; returns are value + advantage), zero when None."""
    obs = torch.randn(t, n, net.cfg.obs_dim)
    with torch.no_grad():  # the actor takes [B, obs]
        d = net.distribution(obs.reshape(t * n, -1))
        act = d.sample().reshape(t, n, -1)
        logp = d.log_prob(act.reshape(t * n, -1)).sum(-1).reshape(t, n)
        val = net.value(obs.reshape(t * n, -1)).reshape(t, n)
        mean, std = d.mean.reshape(t, n, -1), d.stddev.reshape(t, n, -1)
    adv = torch.zeros(t, n) if advantage is None else advantage(act)
    return Rollout(obs=obs, critic_obs=obs, actions=act, log_prob=logp, mean=mean, std=std,
                   values=val, rewards=adv, dones=torch.zeros(t, n), advantages=adv,
                   returns=val + adv)  # fmt: skip


def test_update_raises_the_probability_of_advantaged_actions():
    torch.manual_seed(0)
    net = _net()
    ppo = PPO(net, PPOConfig(epochs=5, minibatches=2, lr=1e-3, entropy_coef=0.0), Dist())

    def closer_to_one(act):
        adv = -((act - torch.ones(23)) ** 2).sum(-1)
        return adv - adv.mean()

    roll = _rollout(net, 8, 16, closer_to_one)
    flat = roll.obs.reshape(8 * 16, -1)
    with torch.no_grad():
        before = float(net.action_mean(flat).mean())
    stats = ppo.update(roll)
    with torch.no_grad():
        after = float(net.action_mean(flat).mean())
    assert after > before
    assert stats["ppo/kl"] > 0 and 0 <= stats["ppo/clip_frac"] <= 1


def test_max_std_bounds_the_learnt_std_against_the_entropy_bonus():
    net = _net(init_std=0.5)
    cfg = dict(epochs=3, minibatches=1, lr=1e-1, entropy_coef=10.0)
    ppo = PPO(net, PPOConfig(**cfg, max_std=0.2), Dist())
    ppo.bound_std()
    std = lambda: net.log_std.detach().exp()  # noqa: E731
    assert float(std().max()) == pytest.approx(0.2)
    roll = _rollout(net, 4, 8)
    stats = ppo.update(roll)  # a large entropy bonus pushes every std up
    assert float(std().max()) == pytest.approx(0.2)
    assert stats["policy/std"] == pytest.approx(0.2)
    PPO(net, PPOConfig(**cfg), Dist()).update(roll)
    assert float(std().min()) > 0.2
