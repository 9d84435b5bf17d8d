"""The privileged teacher: PPO actor-critic with a Mixture-of-Experts actor.

Actor: ``num_experts`` MLPs [512, 256, 128] and a gate MLP over the same (normalized)
observation; the action mean is ``sum_i p_i a_i`` with ``p = softmax(gate)``, and a learned,
state-independent log-std gives the Gaussian PPO samples from. Critic: MLP [512, 256, 128].
Observations are normalized inside the module by running statistics, updated only when the
training loop asks (``update_normalization``), so a saved teacher carries its normalization.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn
from torch.distributions import Normal

from policies.config import TeacherConfig
from policies.layers import mlp


class RunningNormalizer(nn.Module):
    """Per-feature running mean/variance (Chan et al. parallel update), clipped output."""

    def __init__(self, dim: int, clip: float = 10.0, eps: float = 1e-8):
        super().__init__()
        self.clip, self.eps = clip, eps
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: Tensor) -> None:
        x = x.reshape(-1, x.shape[-1]).to(torch.float64)
        n = float(x.shape[0])
        if n == 0:
            return
        m, v = x.mean(0), x.var(0, unbiased=False)
        c = float(self.count)
        tot = c + n
        delta = m - self.mean.double()
        new_mean = self.mean.double() + delta * (n / tot)
        m2 = self.var.double() * c + v * n + delta.pow(2) * (c * n / tot)
        self.mean.copy_(new_mean.float())
        self.var.copy_((m2 / tot).float())
        self.count.fill_(tot)

    def forward(self, x: Tensor) -> Tensor:
        return ((x - self.mean) / torch.sqrt(self.var + self.eps)).clamp(-self.clip, self.clip)


class MoEActor(nn.Module):
    """Experts and gate on the same input; returns the mixed mean and the gate probabilities."""

    def __init__(self, cfg: TeacherConfig):
        super().__init__()
        self.experts = nn.ModuleList(
            [
                mlp(cfg.obs_dim, cfg.actor_hidden, cfg.action_dim, cfg.activation)
                for _ in range(cfg.num_experts)
            ]
        )
        self.gate = mlp(cfg.obs_dim, cfg.gate_hidden, cfg.num_experts, cfg.activation)

    def forward(self, obs: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(mean [B, A], gate probabilities [B, E], expert actions [B, E, A])."""
        acts = torch.stack([e(obs) for e in self.experts], dim=1)
        probs = torch.softmax(self.gate(obs), dim=-1)
        return (probs[..., None] * acts).sum(1), probs, acts


class TeacherActorCritic(nn.Module):
    """MoE actor, MLP critic, learned log-std and observation normalizers."""

    def __init__(self, cfg: TeacherConfig):
        super().__init__()
        self.cfg = cfg
        self.obs_norm = RunningNormalizer(cfg.obs_dim, cfg.obs_clip)
        self.critic_norm = RunningNormalizer(cfg.critic_obs_dim, cfg.obs_clip)
        self.normalize = cfg.normalize_obs
        self.actor = MoEActor(cfg)
        self.critic = mlp(cfg.critic_obs_dim, cfg.critic_hidden, 1, cfg.activation)
        self.log_std = nn.Parameter(torch.full((cfg.action_dim,), math.log(cfg.init_std)))

    def _obs(self, obs: Tensor) -> Tensor:
        return self.obs_norm(obs) if self.normalize else obs

    def update_normalization(self, obs: Tensor, critic_obs: Tensor | None = None) -> None:
        if not self.normalize:
            return
        self.obs_norm.update(obs)
        self.critic_norm.update(obs if critic_obs is None else critic_obs)

    def action_mean(self, obs: Tensor) -> Tensor:
        return self.actor(self._obs(obs))[0]

    def gate_probs(self, obs: Tensor) -> Tensor:
        return self.actor(self._obs(obs))[1]

    def distribution(self, obs: Tensor) -> Normal:
        mean = self.action_mean(obs)
        return Normal(mean, self.log_std.exp().expand_as(mean))

    def act(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """Sampled action and its log-probability (summed over joints)."""
        d = self.distribution(obs)
        a = d.sample()
        return a, d.log_prob(a).sum(-1)

    def evaluate(
        self, obs: Tensor, actions: Tensor, critic_obs: Tensor | None = None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """(log-prob [B], entropy [B], value [B]) for PPO's update."""
        d = self.distribution(obs)
        return (
            d.log_prob(actions).sum(-1),
            d.entropy().sum(-1),
            self.value(critic_obs if critic_obs is not None else obs),
        )

    def value(self, critic_obs: Tensor) -> Tensor:
        x = self.critic_norm(critic_obs) if self.normalize else critic_obs
        return self.critic(x).squeeze(-1)

    def forward(self, obs: Tensor) -> Tensor:
        """Deterministic action (the mean), e.g. to label DAgger states."""
        return self.action_mean(obs)
