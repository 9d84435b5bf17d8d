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


def test_update_raises_the_probability_of_advantaged_actions():
    torch.manual_seed(0)
    net = TeacherActorCritic(
        TeacherConfig(
            proprio_history=1,
            actor_hidden=(16,),
            gate_hidden=(8,),
            critic_hidden=(16,),
            num_experts=2,
        )  # fmt: skip
    )
    cfg = PPOConfig(epochs=5, minibatches=2, lr=1e-3, entropy_coef=0.0)
    ppo = PPO(net, cfg, Dist())
    t, n = 8, 16
    obs = torch.randn(t, n, net.cfg.obs_dim)
    with torch.no_grad():  # the actor takes [B, obs]
        d = net.distribution(obs.reshape(t * n, -1))
        act = d.sample().reshape(t, n, -1)
        logp = d.log_prob(act.reshape(t * n, -1)).sum(-1).reshape(t, n)
        val = net.value(obs.reshape(t * n, -1)).reshape(t, n)
        mean, std = d.mean.reshape(t, n, -1), d.stddev.reshape(t, n, -1)
    target = torch.ones(23)
    adv = -((act - target) ** 2).sum(-1)  # closer to +1 is better
    adv = adv - adv.mean()
    roll = Rollout(obs=obs, critic_obs=obs, actions=act, log_prob=logp, mean=mean,
                   std=std, values=val, rewards=adv, dones=torch.zeros(t, n),
                   advantages=adv, returns=val + adv)  # fmt: skip
    flat = obs.reshape(t * n, -1)
    with torch.no_grad():
        before = float(net.action_mean(flat).mean())
    stats = ppo.update(roll)
    with torch.no_grad():
        after = float(net.action_mean(flat).mean())
    assert after > before
    assert stats["ppo/kl"] > 0 and 0 <= stats["ppo/clip_frac"] <= 1


def test_max_std_bounds_the_learnt_std_against_the_entropy_bonus():
    net = TeacherActorCritic(
        TeacherConfig(
            proprio_history=1,
            actor_hidden=(8,),
            gate_hidden=(4,),
            critic_hidden=(8,),
            num_experts=2,
            init_std=0.5,
        )  # fmt: skip
    )
    ppo = PPO(net, PPOConfig(epochs=3, minibatches=1, lr=1e-1, entropy_coef=10.0, max_std=0.2),
              Dist())  # fmt: skip
    ppo.bound_std()
    assert float(net.log_std.detach().exp().max()) == pytest.approx(0.2)
    t, n = 4, 8
    obs = torch.randn(t, n, net.cfg.obs_dim)
    with torch.no_grad():
        d = net.distribution(obs.reshape(t * n, -1))
        act = d.sample()
        mean, std = d.mean.reshape(t, n, -1), d.stddev.reshape(t, n, -1)
        logp = d.log_prob(act).sum(-1).reshape(t, n)
        val = net.value(obs.reshape(t * n, -1)).reshape(t, n)
    z = torch.zeros(t, n)
    roll = Rollout(obs=obs, critic_obs=obs, actions=act.reshape(t, n, -1), log_prob=logp,
                   mean=mean, std=std, values=val, rewards=z, dones=z, advantages=z,
                   returns=val)  # fmt: skip
    stats = ppo.update(roll)  # a large entropy bonus pushes every std up
    assert float(net.log_std.detach().exp().max()) == pytest.approx(0.2)
    assert stats["policy/std"] == pytest.approx(0.2)
    free = PPO(net, PPOConfig(epochs=3, minibatches=1, lr=1e-1, entropy_coef=10.0), Dist())
    free.update(roll)
    assert float(net.log_std.detach().exp().min()) > 0.2
