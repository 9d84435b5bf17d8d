"""Configs of ``rgd train teacher`` with the presets ``train.teacher``/{quick,default,paper}.

* ``paper``: the paper's PPO (gamma 0.99, clip 0.2, entropy 0.005, grad norm 1, 5 epochs,
  4 mini-batches, value coefficient 1, AdamW at a fixed 1e-4) and the paper-sized MoE.
* ``default``: what learns on 2 CPU cores within a session: the same objective, a smaller
  MoE (5 experts of [128, 128, 64]: the PPO update of [256, 128, 64] experts cost as much CPU
  as the physics of its samples), residual actions in mjlab's per-joint unit (0.25 effort /
  kp), one mini-batch per pass (2 048 samples; with four of 512 the KL-adaptive lr sat at its
  1e-5 floor), a KL-adaptive actor lr (from 1e-4), the critic on a fixed 3e-4 and no value
  clipping (value clipping at 0.2 holds the critic back for hundreds of iterations when
  returns are tens).
* ``quick``: seconds, for CI and smoke runs.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from policies.config import TeacherConfig
from rgd.config import RgdConfig, register_preset
from sim.config import LatencyWindow
from train.data.heldout import ExcludeFamilies
from train.envs.config import CASConfig, TerminationConfig, TrackingEnvConfig
from train.envs.observations import CRITIC_EXTRA_DIM


class PPOConfig(RgdConfig):
    """Proximal policy optimization with GAE."""

    steps_per_env: int = Field(24, ge=1, le=1000, description="Rollout length per iteration.")
    gamma: float = Field(0.99, gt=0.0, le=1.0, description="Discount.")
    lam: float = Field(0.95, ge=0.0, le=1.0, description="GAE lambda.")
    clip: float = Field(0.2, gt=0.0, description="Policy ratio clip.")
    value_clip: bool = Field(True, description="Clip value updates to +-clip around the old.")
    entropy_coef: float = Field(0.005, ge=0.0, description="Entropy bonus.")
    max_std: float | None = Field(
        None,
        gt=0.0,
        description="Upper bound on the actor's action std (in action units), applied after "
        "every update; None leaves the learnt std free (the entropy bonus tends to grow it).",
    )
    value_coef: float = Field(1.0, ge=0.0, description="Value loss coefficient.")
    max_grad_norm: float = Field(1.0, gt=0.0, description="Gradient norm clip.")
    separate_grad_clip: bool = Field(
        True, description="Clip the actor's and the critic's gradient norms separately."
    )
    epochs: int = Field(5, ge=1, le=100, description="Passes over each rollout.")
    minibatches: int = Field(4, ge=1, le=1024, description="Mini-batches per pass.")
    lr: float = Field(1e-4, gt=0.0, description="(Initial) learning rate.")
    critic_lr: float | None = Field(
        None, gt=0.0, description="Fixed critic learning rate (None: the same as the actor's)."
    )
    weight_decay: float = Field(0.01, ge=0.0, description="AdamW weight decay.")
    schedule: Literal["fixed", "adaptive"] = Field(
        "fixed", description="fixed lr, or adapted to keep the KL near desired_kl."
    )
    desired_kl: float = Field(0.01, gt=0.0, description="adaptive: target KL per update.")
    lr_bounds: tuple[float, float] = Field((1e-5, 1e-3), description="adaptive: actor lr range.")
    normalize_advantages: bool = Field(True, description="Standardize advantages per rollout.")


class FilterConfig(RgdConfig):
    """The error-based motion filter after the first policy: a clip is dropped when
    ``alpha * E_key + beta * E_dof > threshold`` (lower-body key points [m], lower-body
    joints [rad], measured by tracking it from its first frame without randomization)."""

    enabled: bool = Field(True, description="Filter before the general teacher.")
    alpha: float = Field(1.0, ge=0.0, description="Weight of E_key [1/m].")
    beta: float = Field(1.0, ge=0.0, description="Weight of E_dof [1/rad].")
    threshold: float = Field(0.6, gt=0.0, description="Drop clips with e above this.")


GAIT_FAMILIES = ("walk_forward", "walk_backward", "walk_circle", "sidestep", "march", "run")


class SlowCopiesConfig(RgdConfig):
    """Slowed copies of hard clips in the training set: each clip of ``families`` added
    again at each playback speed (a slowed gait steps at the same height, over more time;
    T14 ran it on unbalanced references only, without a result). Evaluation tracks the
    clips as recorded."""

    speeds: tuple[Annotated[float, Field(gt=0.0, lt=1.0)], ...] = Field(
        (), description="Playback speeds of the added copies, each in (0, 1); empty: no copies."
    )
    families: tuple[str, ...] = Field(GAIT_FAMILIES, description="Families that get copies.")


class TeacherTrainConfig(RgdConfig):
    """``rgd train teacher``: a first policy on all clips, the error-based filter, then the
    general teacher on the kept clips (warm-started from the first)."""

    data: str = Field("data/rgd", description="Data folder (rgd data build's OUT).")
    out: str = Field("runs/teacher", description="Run folder.")
    train_split: str = Field("train", description="Split list the teacher trains on.")
    eval_split: str = Field(
        "val",
        description="Held-out split of the in-training evaluations, which pick best_teacher.pt: "
        "val, so that the test clips that score the pick stay unseen by the choice.",
    )
    max_clips: int | None = Field(None, ge=1, description="Use at most this many clips.")
    exclude_families: ExcludeFamilies = ()
    slow_copies: SlowCopiesConfig = Field(
        default_factory=SlowCopiesConfig, description="Slowed copies of the gait clips."
    )
    env: TrackingEnvConfig = Field(default_factory=TrackingEnvConfig, description="Env.")
    net: TeacherConfig = Field(
        default_factory=lambda: TeacherConfig(critic_extra_dim=CRITIC_EXTRA_DIM),
        description="Actor-critic.",
    )
    ppo: PPOConfig = Field(default_factory=PPOConfig, description="PPO.")
    filter: FilterConfig = Field(default_factory=FilterConfig, description="Motion filter.")
    warmup_steps: int = Field(
        24, ge=0, description="Steps of the initial policy that seed the obs normalizer."
    )
    stage1_iters: int = Field(1000, ge=1, description="Iterations of the first policy.")
    stage2_iters: int = Field(1000, ge=0, description="Iterations of the general teacher.")
    eval_every: int = Field(100, ge=0, description="Held-out evaluation period (0: never).")
    eval_clips: int = Field(32, ge=1, description="Held-out clips evaluated.")
    eval_latency_ms: LatencyWindow | None = Field(
        None,
        description="Command latency of the held-out evaluation [ms], MIN:MAX (default: rgd "
        "sim's, 18:30).",
    )
    eval_physics: Literal["run", "sim"] = Field(
        "run",
        description="Physics of the held-out evaluation (and so of best_teacher.pt's pick): "
        "run: the training env's own; sim: rgd sim's (2 ms timestep, 500 Hz PD), what rgd "
        "eval teacher reports.",
    )
    save_every: int = Field(50, ge=1, description="Checkpoint period [iterations].")
    keep_checkpoints: int = Field(3, ge=1, description="Checkpoints kept (older pruned).")
    keep_evaluated: bool = Field(
        False,
        description="Keep the networks of every held-out evaluation as "
        "RUN/evaluated/teacher_<iteration>.pt (teacher.pt's format, never pruned; 2.7 MB at "
        "the default size), so any point of the learning curve can be evaluated or "
        "distilled later.",
    )
    seed: int = Field(0, ge=0, description="Seed (networks, sampling, environments).")
    torch_threads: int = Field(1, ge=1, le=64, description="Torch intra-op threads per rank.")
    init_from: str | None = Field(
        None,
        description="Teacher run or checkpoint whose policy (weights, learnt action std and "
        "observation normalization) starts this run; the optimizer, curricula, CAS and stages "
        "start fresh (a warm start with other settings, unlike --resume).",
    )
    batch_schedule: tuple[tuple[int, int], ...] = Field(
        (),
        description="Environments per rank that grow during the run: [[ITERATION, NUM_ENVS], "
        "...], iterations ascending from 1. From ITERATION on, NUM_ENVS envs per rank, started "
        "as a warm start in place: this run's best_teacher.pt (batch_from_best) with a fresh "
        "optimizer, CAS and curricula, what the chain of --init-from runs T24r -> B8 -> B16 "
        "did in three commands. Empty: env.num_envs throughout.",
    )
    batch_from_best: bool = Field(
        True,
        description="At each batch_schedule step, continue from best_teacher.pt (the best "
        "held-out evaluation so far), not from the last networks.",
    )

    @property
    def total_iters(self) -> int:
        return self.stage1_iters + self.stage2_iters

    def num_envs_at(self, iteration: int) -> int:
        """Environments per rank of the iteration after ``iteration`` (``batch_schedule``)."""
        n = self.env.num_envs
        for at, envs in self.batch_schedule:
            if iteration >= at:
                n = envs
        return n

    @model_validator(mode="after")
    def _check(self):
        if self.net.proprio_history != self.env.proprio_history:
            raise ValueError("net.proprio_history must equal env.proprio_history")
        if self.net.critic_extra_dim != CRITIC_EXTRA_DIM:
            raise ValueError(f"net.critic_extra_dim must be {CRITIC_EXTRA_DIM}")
        its = [at for at, _ in self.batch_schedule]
        if its and (its[0] < 1 or any(b <= a for a, b in zip(its, its[1:], strict=False))):
            raise ValueError(f"batch_schedule: iterations {its} must ascend from 1")
        bad = [n for _, n in self.batch_schedule if not 1 <= n <= 8192]
        if bad:
            raise ValueError(f"batch_schedule: env counts {bad} must be in [1, 8192]")
        return self


def _net(**kw) -> TeacherConfig:
    return TeacherConfig(critic_extra_dim=CRITIC_EXTRA_DIM, **kw)


@register_preset("train.teacher", "quick")
def _quick() -> TeacherTrainConfig:
    return TeacherTrainConfig(
        out="runs/teacher-quick",
        max_clips=4,
        env=TrackingEnvConfig(num_envs=8, nthread=2),
        net=_net(actor_hidden=(64, 32), gate_hidden=(32,), critic_hidden=(64, 32), init_std=0.3),
        ppo=PPOConfig(steps_per_env=16, lr=3e-4, value_clip=False),
        warmup_steps=16,
        stage1_iters=3,
        stage2_iters=2,
        eval_every=5,
        eval_clips=2,
        save_every=2,
    )


@register_preset("train.teacher", "default")
def _default() -> TeacherTrainConfig:
    # per rank: run it as 2 torchrun ranks x 32 envs x 1 physics thread on 2 cores
    return TeacherTrainConfig(
        out="runs/teacher",
        env=TrackingEnvConfig(
            num_envs=32,
            nthread=2,
            action_scale="effort",
            cas=CASConfig(intervals=10, span=3, gamma=0.8, p=0.005),
            termination=TerminationConfig(schedule="adaptive"),
        ),
        net=_net(
            actor_hidden=(128, 128, 64),
            gate_hidden=(64,),
            critic_hidden=(256, 128, 64),
            init_std=0.3,
        ),  # fmt: skip
        # lr 3e-4 gave KL ~0.1 and 55% clipped ratios per update with 4 mini-batches; with
        # one the KL-adaptive lr holds near 1.2e-4 (KL 0.017), the critic on its own 3e-4
        ppo=PPOConfig(
            steps_per_env=32,
            minibatches=1,
            lr=1e-4,
            schedule="adaptive",
            desired_kl=0.01,
            lr_bounds=(1e-5, 3e-4),
            critic_lr=3e-4,
            value_clip=False,
        ),  # fmt: skip
        warmup_steps=32,
        stage1_iters=1500,
        stage2_iters=3000,
        eval_every=100,
        eval_clips=32,
        save_every=25,
    )


@register_preset("train.teacher", "paper")
def _paper() -> TeacherTrainConfig:
    return TeacherTrainConfig(
        out="runs/teacher-paper",
        env=TrackingEnvConfig(num_envs=256),
        net=_net(),
        ppo=PPOConfig(lr=1e-4, schedule="fixed", epochs=5, minibatches=4),
        stage1_iters=10000,
        stage2_iters=20000,
    )
