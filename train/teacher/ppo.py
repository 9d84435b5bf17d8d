"""PPO for the MoE teacher: rollout storage, GAE, and the clipped update.

Time-outs (a clip's end, the episode cap) are not failures: their reward is bootstrapped with
``gamma * V(s_final)`` of the state before the reset, so only early terminations cut the
return. The update is the clipped surrogate with optional value clipping, an entropy bonus,
gradient-norm clipping and AdamW; with the ``adaptive`` schedule the learning rate follows the
measured KL (x/÷ 1.5 when it leaves [desired/2, 2 desired]). Gradient norms are clipped for
the actor and the critic separately by default: early on the value loss (returns of tens)
dwarfs the surrogate, and one joint clip would then shrink the actor's step to nothing.
Across torchrun ranks gradients and KL are averaged, so every rank takes the same step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from policies.teacher import TeacherActorCritic
from train.teacher.config import PPOConfig
from train.teacher.dist import Dist


@dataclass
class Rollout:
    """One iteration's samples, (T, N, ...) tensors."""

    obs: Tensor
    critic_obs: Tensor
    actions: Tensor
    log_prob: Tensor
    mean: Tensor
    std: Tensor
    values: Tensor
    rewards: Tensor
    dones: Tensor
    advantages: Tensor | None = None
    returns: Tensor | None = None


class RolloutBuffer:
    """Preallocated storage filled step by step."""

    def __init__(self, steps: int, n: int, obs_dim: int, critic_dim: int, act_dim: int):
        z = lambda *s: torch.zeros(steps, n, *s)  # noqa: E731
        self.r = Rollout(
            obs=z(obs_dim), critic_obs=z(critic_dim), actions=z(act_dim), log_prob=z(),
            mean=z(act_dim), std=z(act_dim), values=z(), rewards=z(), dones=z(),
        )  # fmt: skip
        self.t = 0

    def add(self, **kw: Tensor) -> None:
        for k, v in kw.items():
            getattr(self.r, k)[self.t] = v
        self.t += 1

    def full(self) -> bool:
        return self.t == self.r.obs.shape[0]

    def clear(self) -> None:
        self.t = 0


def gae(
    rewards: Tensor, values: Tensor, dones: Tensor, last_value: Tensor, gamma: float, lam: float
) -> tuple[Tensor, Tensor]:
    """(advantages, returns) of (T, N) rollouts; ``dones[t]`` ends the episode after step t."""
    adv = torch.zeros_like(rewards)
    next_adv = torch.zeros_like(last_value)
    next_value = last_value
    for t in reversed(range(rewards.shape[0])):
        keep = 1.0 - dones[t]
        delta = rewards[t] + gamma * next_value * keep - values[t]
        next_adv = delta + gamma * lam * keep * next_adv
        adv[t] = next_adv
        next_value = values[t]
    return adv, adv + values


class PPO:
    """The update step; owns the optimizer and the learning rate."""

    def __init__(self, policy: TeacherActorCritic, cfg: PPOConfig, dist: Dist, seed: int = 0):
        self.policy, self.cfg, self.dist = policy, cfg, dist
        self.params = [p for p in policy.parameters() if p.requires_grad]
        critic = {id(p) for p in policy.critic.parameters()}
        self.critic_params = [p for p in self.params if id(p) in critic]
        self.actor_params = [p for p in self.params if id(p) not in critic]
        groups = [
            {"params": self.actor_params, "lr": cfg.lr, "actor": True},
            {"params": self.critic_params, "lr": cfg.critic_lr or cfg.lr, "actor": False},
        ]
        self.opt = torch.optim.AdamW(groups, weight_decay=cfg.weight_decay)
        self.lr = cfg.lr
        self.gen = torch.Generator().manual_seed(seed + 1000 * dist.rank)

    def _apply_lr(self) -> None:
        """The actor follows ``self.lr``; the critic too unless it has its own ``critic_lr``."""
        for g in self.opt.param_groups:
            if g["actor"] or not self.cfg.critic_lr:
                g["lr"] = self.lr

    def _set_lr(self, kl: float) -> None:
        c = self.cfg
        if kl > 2.0 * c.desired_kl:
            self.lr = max(c.lr_bounds[0], self.lr / 1.5)
        elif kl < 0.5 * c.desired_kl:
            self.lr = min(c.lr_bounds[1], self.lr * 1.5)
        self._apply_lr()

    def update(self, r: Rollout) -> dict[str, float]:
        c = self.cfg
        flat = lambda x: x.reshape(-1, *x.shape[2:])  # noqa: E731
        obs, cobs, act = flat(r.obs), flat(r.critic_obs), flat(r.actions)
        old_logp, old_v, ret = flat(r.log_prob), flat(r.values), flat(r.returns)
        old_mu, old_std = flat(r.mean), flat(r.std)
        adv = flat(r.advantages)
        if c.normalize_advantages:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        n = obs.shape[0]
        size = max(1, n // c.minibatches)
        sums = {"loss/surrogate": 0.0, "loss/value": 0.0, "loss/entropy": 0.0, "ppo/kl": 0.0,
                "ppo/clip_frac": 0.0, "ppo/grad_norm": 0.0}  # fmt: skip
        count = 0
        for _ in range(c.epochs):
            perm = torch.randperm(n, generator=self.gen)
            for k in range(c.minibatches):
                idx = perm[k * size : (k + 1) * size]
                stats = self._minibatch(
                    obs[idx], cobs[idx], act[idx], old_logp[idx], old_v[idx], ret[idx],
                    adv[idx], old_mu[idx], old_std[idx],
                )  # fmt: skip
                for key, v in stats.items():
                    sums[key] += v
                count += 1
        out = {k: v / count for k, v in sums.items()}
        out["ppo/lr"] = self.lr
        out["policy/std"] = float(self.policy.log_std.detach().exp().mean())
        return out

    def _minibatch(self, obs, cobs, act, old_logp, old_v, ret, adv, old_mu, old_std) -> dict:
        c = self.cfg
        dist = self.policy.distribution(obs)
        logp = dist.log_prob(act).sum(-1)
        entropy = dist.entropy().sum(-1)
        value = self.policy.value(cobs)
        with torch.no_grad():
            kl = (
                (
                    torch.log(dist.stddev / old_std)
                    + (old_std.pow(2) + (old_mu - dist.mean).pow(2)) / (2.0 * dist.stddev.pow(2))
                    - 0.5
                )
                .sum(-1)
                .mean()
            )
            kl = float(self.dist.mean(kl.detach().clone()))
        if c.schedule == "adaptive":
            self._set_lr(kl)
        ratio = torch.exp(logp - old_logp)
        surr = -torch.min(ratio * adv, ratio.clamp(1 - c.clip, 1 + c.clip) * adv).mean()
        if c.value_clip:
            v_clip = old_v + (value - old_v).clamp(-c.clip, c.clip)
            v_loss = torch.max((value - ret).pow(2), (v_clip - ret).pow(2)).mean()
        else:
            v_loss = (value - ret).pow(2).mean()
        loss = surr + c.value_coef * v_loss - c.entropy_coef * entropy.mean()
        self.opt.zero_grad(set_to_none=False)
        loss.backward()
        self.dist.average_gradients(self.params)
        gn = torch.nn.utils.clip_grad_norm_(self.actor_params, c.max_grad_norm)
        if c.separate_grad_clip:
            torch.nn.utils.clip_grad_norm_(self.critic_params, c.max_grad_norm)
        else:
            gn = torch.nn.utils.clip_grad_norm_(self.params, c.max_grad_norm)
        self.opt.step()
        self.bound_std()
        return {
            "loss/surrogate": float(surr.detach()), "loss/value": float(v_loss.detach()),
            "loss/entropy": float(entropy.detach().mean()), "ppo/kl": kl,
            "ppo/clip_frac": float(((ratio - 1).abs() > c.clip).float().mean()),
            "ppo/grad_norm": float(gn),
        }  # fmt: skip

    def bound_std(self) -> None:
        """Clamp the learnt log-std to ``max_std``: the same on every rank, so weights agree."""
        if self.cfg.max_std is not None:
            with torch.no_grad():
                self.policy.log_std.clamp_(max=math.log(self.cfg.max_std))

    def state_dict(self) -> dict:
        return {"opt": self.opt.state_dict(), "lr": self.lr, "gen": self.gen.get_state()}

    def load_state_dict(self, s: dict) -> None:
        self.opt.load_state_dict(s["opt"])
        self.lr = float(s["lr"])
        self._apply_lr()
        self.gen.set_state(s["gen"])
