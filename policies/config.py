"""Configs of the networks in ``policies/`` (sizes, objectives, samplers), with presets.

Presets are registered under the kinds ``net.autoencoder``, ``net.generator``, ``net.teacher``
and ``net.student`` (``rgd.config.preset("net.student", "default")``), so they never collide
with the training configs of the same components:

* ``quick``: tiny, for CI and smoke runs (seconds on a laptop core).
* ``default``: what trains on 2 CPU cores within a session, and what the latency goals are
  measured at.
* ``paper``: the paper's and MARDM's sizes (a 16-block, 1792-wide diffusion head; a 1024-wide
  transformer; a 4x256 student; [512, 256, 128] MoE experts).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from policies.observation import (
    ACTION_DIM,
    HISTORY_DIM,
    LATENT_DIM,
    PRIVILEGED_DIM,
    PROPRIO_DIM,
    REFERENCE_DIM,
)
from rgd.config import RgdConfig, register_preset

# HumanML3D (263) and MotionMillion / MotionStreamer (272) layouts: how many leading values
# describe the root (263: angular velocity, xz velocity, height; 272: xz velocity, 6D rotation
# velocity). Reconstruction weighs them more because every later frame integrates them.
ROOT_DIMS_BY_FEATURES: dict[int, int] = {263: 4, 272: 8}
TEXT_DIM = 384  # MiniLM-L6 hidden size

Activation = Literal["relu", "silu", "gelu", "elu"]


class AutoencoderConfig(RgdConfig):
    """Causal 1-D convolutional motion autoencoder: 20 fps features -> 5 Hz 64-d latents."""

    feature_dim: int = Field(
        263, ge=1, description="Motion features per frame (263 HumanML3D, 272 MotionMillion)."
    )
    latent_dim: int = Field(LATENT_DIM, ge=1, description="Values per latent token.")
    width: int = Field(512, ge=8, description="Convolution channels.")
    depth: int = Field(3, ge=1, le=8, description="Residual blocks per resolution level.")
    down_levels: int = Field(
        2, ge=0, le=4, description="Stride-2 downsamplings (2 -> 4x: 20 fps -> 5 tokens/s)."
    )
    kernel_size: int = Field(3, ge=2, le=9, description="Kernel of the residual convolutions.")
    dilation_growth: int = Field(3, ge=1, le=4, description="Dilation ratio between blocks.")
    activation: Activation = Field("relu", description="Nonlinearity.")
    variational: bool = Field(False, description="VAE (Gaussian posterior, KL term) or plain AE.")
    kl_weight: float = Field(1e-4, ge=0.0, description="KL weight (VAE only).")
    root_weight: float = Field(
        2.0, ge=0.0, description="Extra loss weight of the root channels (x the others)."
    )
    root_dims: int | None = Field(
        None, ge=0, description="Root channels at the start of a frame (None: by feature_dim)."
    )
    velocity_weight: float = Field(
        0.5, ge=0.0, description="Weight of the frame-to-frame difference loss."
    )

    @property
    def downsample(self) -> int:
        return 2**self.down_levels

    @property
    def resolved_root_dims(self) -> int:
        if self.root_dims is not None:
            return self.root_dims
        return ROOT_DIMS_BY_FEATURES.get(self.feature_dim, 0)


class GeneratorConfig(RgdConfig):
    """Causal masked-autoregressive transformer over latent tokens with a diffusion head."""

    token_dim: int = Field(LATENT_DIM, ge=1, description="Values per latent token.")
    text_dim: int = Field(TEXT_DIM, ge=1, description="Sentence encoder width.")
    max_tokens: int = Field(50, ge=2, le=512, description="Longest sequence [tokens] (5/s).")
    width: int = Field(256, ge=16, description="Transformer width.")
    depth: int = Field(4, ge=1, le=48, description="Transformer blocks.")
    heads: int = Field(4, ge=1, description="Attention heads.")
    ff_mult: float = Field(4.0, gt=0.0, description="Feed-forward width / width.")
    dropout: float = Field(0.1, ge=0.0, lt=1.0, description="Dropout in the transformer.")
    cross_attention: bool = Field(
        False, description="Also cross-attend to the encoder's token states (not only AdaLN)."
    )
    cond_drop_prob: float = Field(
        0.1, ge=0.0, lt=1.0, description="Text condition dropout at training (for CFG)."
    )
    word_drop_prob: float = Field(
        0.0,
        ge=0.0,
        lt=1.0,
        description="Share of the encoder's token states hidden from cross-attention at "
        "training (at least one kept), so no single word decides the motion; 0: off.",
    )
    prefix_mask_prob: float = Field(
        0.5,
        ge=0.0,
        le=1.0,
        description="Share of training masks that mask a suffix (the streaming order) "
        "instead of random positions.",
    )
    head_kind: Literal["mlp", "dit"] = Field(
        "mlp",
        description="Diffusion head network: MAR's residual AdaLN MLP, or a small DiT over "
        "patches of the token (the paper's Table 5).",
    )
    head_patches: int = Field(8, ge=1, le=64, description="DiT head: patches per token.")
    head_heads: int = Field(4, ge=1, le=32, description="DiT head: attention heads.")
    head_depth: int = Field(16, ge=1, le=64, description="Residual AdaLN blocks in the head.")
    head_width: int = Field(192, ge=16, description="Diffusion head width.")
    head_batch_mul: int = Field(
        4, ge=1, le=16, description="Noise draws per token in the diffusion loss."
    )
    objective: Literal["ddpm_eps", "sit_velocity"] = Field(
        "sit_velocity",
        description="Head objective: DDPM epsilon or SiT velocity (linear path). SiT is the "
        "default: MARDM's best variant, and with few fixed steps it does not amplify the head's "
        "errors the way eps-DDIM does at high noise.",
    )
    train_timesteps: int = Field(1000, ge=10, description="DDPM training steps.")
    noise_schedule: Literal["cosine", "linear"] = Field(
        "linear",
        description="DDPM betas. Linear keeps eps-DDIM stable from T-1: the cosine schedule's "
        "a_(T-1) ~ 2e-9 amplifies eps errors ~2e4x in the first x0 estimate.",
    )
    length_hidden: int = Field(256, ge=8, description="Hidden width of the length predictor.")
    # sampling (recorded in the manifest; fixed step counts keep latency predictable)
    sampler: Literal["ddim", "euler", "heun"] = Field(
        "euler", description="Head sampler (ddim for ddpm_eps; euler or heun for sit_velocity)."
    )
    sampling_steps: int = Field(10, ge=1, le=1000, description="Head sampler steps per token.")
    cfg_scale: float = Field(3.0, ge=0.0, description="Classifier-free guidance (1: none).")
    temperature: float = Field(1.0, gt=0.0, le=2.0, description="Initial noise scale.")
    x0_clip: float = Field(
        5.0, ge=0.0, description="Clip DDIM's x0 estimate to +-this [latent std] (0: off)."
    )
    order: Literal["temporal", "iterative"] = Field(
        "temporal", description="Unmasking order of generate(): streaming or iterative."
    )
    iterative_steps: int = Field(8, ge=1, description="Unmasking iterations (iterative order).")
    first_chunk_tokens: int = Field(1, ge=1, description="Tokens finalized by the first chunk.")
    chunk_tokens: int = Field(2, ge=1, description="Tokens finalized per later chunk.")

    @model_validator(mode="after")
    def _check(self):
        if self.width % self.heads:
            raise ValueError(f"width {self.width} not divisible by heads {self.heads}")
        if self.head_kind == "dit" and self.token_dim % self.head_patches:
            raise ValueError(
                f"token_dim {self.token_dim} not divisible into {self.head_patches} patches"
            )
        if self.head_kind == "dit" and self.head_width % self.head_heads:
            raise ValueError(
                f"head_width {self.head_width} not divisible by head_heads {self.head_heads}"
            )
        ok = {"ddpm_eps": ("ddim",), "sit_velocity": ("euler", "heun")}[self.objective]
        if self.sampler not in ok:
            raise ValueError(f"sampler {self.sampler!r} does not fit objective {self.objective!r}")
        return self


class TeacherConfig(RgdConfig):
    """PPO actor-critic with a Mixture-of-Experts actor and observation normalization."""

    proprio_history: int = Field(
        5, ge=1, le=10, description="Proprioception steps the teacher sees (shorter than 10)."
    )
    privileged_dim: int = Field(PRIVILEGED_DIM, ge=0, description="Privileged values.")
    reference_dim: int = Field(REFERENCE_DIM, ge=0, description="Reference target values.")
    critic_extra_dim: int = Field(0, ge=0, description="Extra critic-only observation values.")
    action_dim: int = Field(ACTION_DIM, ge=1, description="Actions.")
    num_experts: int = Field(5, ge=1, le=32, description="Experts in the actor.")
    actor_hidden: tuple[int, ...] = Field((512, 256, 128), description="Expert MLP widths.")
    gate_hidden: tuple[int, ...] = Field((256, 128), description="Gate MLP widths.")
    critic_hidden: tuple[int, ...] = Field((512, 256, 128), description="Critic MLP widths.")
    activation: Activation = Field("elu", description="Nonlinearity.")
    init_std: float = Field(1.0, gt=0.0, description="Initial action standard deviation.")
    normalize_obs: bool = Field(True, description="Running observation normalization.")
    obs_clip: float = Field(10.0, gt=0.0, description="Clip normalized observations [std].")

    @property
    def obs_dim(self) -> int:
        return self.proprio_history * PROPRIO_DIM + self.privileged_dim + self.reference_dim

    @property
    def critic_obs_dim(self) -> int:
        return self.obs_dim + self.critic_extra_dim


class StudentConfig(RgdConfig):
    """Student policy: AdaLN-MLP diffusion denoiser (x0-prediction, DDIM) or a baseline."""

    kind: Literal["diffusion", "mlp", "explicit"] = Field(
        "diffusion",
        description="diffusion: latent-conditioned denoiser; mlp: [history, latent] -> action; "
        "explicit: denoiser conditioned on reference targets instead of the latent.",
    )
    history_dim: int = Field(HISTORY_DIM, ge=1, description="Proprioception history values.")
    action_dim: int = Field(ACTION_DIM, ge=1, description="Actions.")
    width: int = Field(256, ge=8, description="Backbone width.")
    depth: int = Field(4, ge=1, le=16, description="Backbone layers.")
    cond_width: int = Field(
        128,
        ge=8,
        description="Condition embedding width (128 keeps the per-tick modulation product "
        "inside a core's L2 cache: 0.56 vs 0.64 ms at 256).",
    )
    cond_depth: int = Field(
        1,
        ge=1,
        le=8,
        description="SiLU + linear layers of the condition encoder after its input projection "
        "(1: one, the paper-size student; more gives the state a deeper path to the action).",
    )
    action_horizon: int = Field(
        1,
        ge=1,
        le=16,
        description="Ticks of actions the student predicts at once: the one executed and the "
        "teacher's labels of the next ones along the rollout (diffusion-policy action chunks, "
        "receding horizon 1: only the first is executed). 1: the action alone.",
    )
    ensemble_decay: float | None = Field(
        None,
        ge=-10.0,
        le=10.0,
        description="Temporal ensembling of the action chunks (needs action_horizon > 1): each "
        "tick executes the mean of every chunk's prediction for it, one made k ticks ago "
        "weighing exp(-decay * k) (0: the plain mean; ACT's weighting is negative). None: "
        "the newest chunk's first action alone.",
    )
    freq_dim: int = Field(128, ge=8, description="Sinusoidal step-embedding size.")
    train_timesteps: int = Field(100, ge=2, description="Diffusion training steps.")
    noise_schedule: Literal["cosine", "linear"] = Field("cosine", description="Betas.")
    ddim_steps: int = Field(10, ge=1, description="DDIM steps at run time (manifest).")
    loss_timesteps: Literal["all", "sampler"] = Field(
        "all",
        description="Diffusion steps the x0 loss draws from: all train_timesteps (the paper), "
        "or only the ddim_steps ones the run-time sampler visits (few-step training).",
    )

    @property
    def cond_dim(self) -> int:
        return REFERENCE_DIM if self.kind == "explicit" else LATENT_DIM

    @property
    def out_dim(self) -> int:
        """Values the network predicts: ``action_horizon`` actions, the executed one first."""
        return self.action_dim * self.action_horizon

    @model_validator(mode="after")
    def _check(self):
        if self.ddim_steps > self.train_timesteps:
            raise ValueError("ddim_steps cannot exceed train_timesteps")
        if self.ensemble_decay is not None and self.action_horizon == 1:
            raise ValueError("ensemble_decay needs action_horizon > 1 (chunks to ensemble)")
        return self


# ---- presets -------------------------------------------------------------------------------


@register_preset("net.autoencoder", "quick")
def _ae_quick() -> AutoencoderConfig:
    return AutoencoderConfig(width=64, depth=1)


@register_preset("net.autoencoder", "default")
def _ae_default() -> AutoencoderConfig:
    return AutoencoderConfig(width=256, depth=2)


@register_preset("net.autoencoder", "paper")
def _ae_paper() -> AutoencoderConfig:
    return AutoencoderConfig(width=512, depth=3)


@register_preset("net.generator", "quick")
def _gen_quick() -> GeneratorConfig:
    return GeneratorConfig(
        max_tokens=40,
        width=64,
        depth=2,
        heads=2,
        head_depth=4,
        head_width=64,
        length_hidden=64,
        sampling_steps=4,
    )


@register_preset("net.generator", "default")
def _gen_default() -> GeneratorConfig:
    return GeneratorConfig()


@register_preset("net.generator", "paper")
def _gen_paper() -> GeneratorConfig:
    # MARDM-SiT-XL: 1024-wide transformer (16 heads, ff 4096, dropout 0.2), 16 x 1792 head,
    # guidance 4.5, condition dropout 0.1; sampled here with 25 fixed Heun steps
    return GeneratorConfig(
        max_tokens=50,
        width=1024,
        depth=1,
        heads=16,
        ff_mult=4.0,
        dropout=0.2,
        head_depth=16,
        head_width=1792,
        sampler="heun",
        sampling_steps=25,
        cfg_scale=4.5,
        length_hidden=512,
    )


@register_preset("net.teacher", "quick")
def _teacher_quick() -> TeacherConfig:
    return TeacherConfig(actor_hidden=(64, 32), gate_hidden=(32,), critic_hidden=(64, 32))


@register_preset("net.teacher", "default")
def _teacher_default() -> TeacherConfig:
    return TeacherConfig()


@register_preset("net.teacher", "paper")
def _teacher_paper() -> TeacherConfig:
    return TeacherConfig()


@register_preset("net.student", "quick")
def _student_quick() -> StudentConfig:
    return StudentConfig(width=64, depth=2, cond_width=64, freq_dim=32)


@register_preset("net.student", "default")
def _student_default() -> StudentConfig:
    return StudentConfig()


@register_preset("net.student", "paper")
def _student_paper() -> StudentConfig:
    return StudentConfig(cond_width=256)
