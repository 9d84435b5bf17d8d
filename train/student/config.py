"""Configs of ``rgd train student`` with the presets ``train.student``/{quick,default,paper}.

* ``paper``: the paper's student (4 x 256 AdaLN-MLP denoiser, x0-prediction), many envs, a
  large aggregated buffer.
* ``default``: what DAgger can do on 2 CPU cores within a session: 32 envs, the default
  student, a 60k-sample buffer, beta annealed from 1 to 0 over the first 100 iterations,
  episodes that go on through rgd serve's settle phase (2 s on the idle latent): a student
  trained without it fell after most motions on a generator's idle latent it never saw.
* ``quick``: seconds, for CI and smoke runs (the quick student sizes).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from policies.config import StudentConfig
from policies.manifest import MANIFEST_FILE
from rgd.config import RgdConfig, register_preset
from rgd.daemon.config import ServeConfig
from train.data.heldout import ExcludeFamilies
from train.envs.config import FamilyWeights

_SERVE = ServeConfig.model_fields  # the idle latent as rgd serve makes it, by default
SETTLE_S = _SERVE["settle_max_s"].default  # default/paper: episodes as long as serve's settle


class DaggerConfig(RgdConfig):
    """DAgger: roll out ``beta * teacher + (1 - beta) * student`` (per env and step), label
    every visited state with the teacher's action, aggregate, regress."""

    steps_per_env: int = Field(24, ge=1, le=1000, description="Rollout length per iteration.")
    beta_start: float = Field(1.0, ge=0.0, le=1.0, description="Teacher share at iteration 0.")
    beta_end: float = Field(0.0, ge=0.0, le=1.0, description="Teacher share after the anneal.")
    beta_anneal_iters: int = Field(
        100, ge=1, description="Iterations from beta_start to beta_end (linear)."
    )
    buffer_size: int = Field(
        60_000, ge=1, description="Aggregated samples kept (oldest dropped first)."
    )
    updates_per_iter: int = Field(32, ge=1, description="Gradient steps per iteration.")
    batch_size: int = Field(512, ge=1, description="Samples per gradient step.")
    lr: float = Field(3e-4, gt=0.0, description="AdamW learning rate.")
    weight_decay: float = Field(0.0, ge=0.0, description="AdamW weight decay.")
    max_grad_norm: float = Field(1.0, gt=0.0, description="Gradient norm clip.")
    termination_m: float = Field(
        0.5, gt=0.0, le=10.0, description="End an episode at this mean key-body deviation [m]."
    )
    norm_std_floor: float = Field(
        0.05, ge=0.0, description="Floor of the input normalizers' std (set from rollout 1)."
    )
    noise: Literal["zero", "gaussian"] = Field(
        "zero", description="DDIM start noise of the student's rollout actions (as rgd serve)."
    )
    settle_s: float = Field(
        0.0,
        ge=0.0,
        le=5.0,
        description="Each episode goes on this long [s] past its clip's end, as rgd serve's "
        "settle phase does: the teacher labels holding the last frame, the latent student sees "
        "the idle prompt's latent (settle_latent=idle). 0: episodes end with the clip.",
    )
    stand_start_prob: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="Share of episodes that start at the clip's first frame from a robot "
        "standing still at home, as every motion starts under rgd serve (the rest: a "
        "reference state drawn by CAS) [-].",
    )


class StudentTrainConfig(RgdConfig):
    """``rgd train student``: DAgger from a trained teacher on the tracking environment."""

    teacher: str = Field("runs/teacher", description="Teacher run folder or checkpoint file.")
    data: str = Field("data/rgd", description="Data folder (rgd data build's OUT).")
    autoencoder: str | None = Field(
        None, description="Autoencoder run (its model.pt), for latents encoded from the clips."
    )
    generator: str | None = Field(
        None,
        description="Generator run, or an artifact folder whose generator.ts is used as "
        "shipped (e.g. artifacts/default): latents generated from the captions.",
    )
    latents: Literal["encode", "generate", "both"] = Field(
        "encode",
        description="Latents of a clip: encoded from it, generated from its captions (needs "
        "--generator), or both (one variant drawn per episode).",
    )
    generated_variants: int = Field(
        2, ge=1, le=16, description="Generated latent sequences per clip (captions x seeds)."
    )
    idle_prompt: str = Field(
        _SERVE["idle_prompt"].default,
        description="The daemon's idle prompt (the settle phase's latent).",
    )
    idle_duration_s: float = Field(
        _SERVE["idle_duration_s"].default,
        gt=0.0,
        le=30.0,
        description="Length of the idle latent [s] (rgd serve's).",
    )
    idle_variants: int = Field(
        4, ge=1, le=16, description="Idle latents generated (seeds seed..seed+N-1)."
    )
    out: str = Field("runs/student", description="Run folder.")
    train_split: str = Field("train", description="Split list the student trains on.")
    max_clips: int | None = Field(None, ge=1, description="Use at most this many clips.")
    exclude_families: ExcludeFamilies = ()
    clip_family_weights: FamilyWeights | None = Field(
        None,
        description="Weight per motion family of the clips DAgger draws (as the teacher's "
        "env.clip_family_weights). None: the teacher's own; {}: none (each clip by "
        "clip_weighting alone). Each named family must have clips in the student's selection "
        "[-].",
    )
    family_teachers: dict[str, str] = Field(
        {},
        description="A teacher file per motion family: the states of that family's clips are "
        "labelled by it, the others' by --teacher (specialists distilled into one student, "
        "e.g. a gait fine-tune for the gait families). Each family must have clips in the "
        "student's selection; each teacher must share --teacher's action mode and "
        "observation sizes. {}: --teacher labels every clip.",
    )
    num_envs: int = Field(32, ge=1, le=8192, description="Environments.")
    nthread: int = Field(2, ge=1, le=64, description="Physics threads.")
    domain_randomization: bool = Field(True, description="Randomize as the teacher's env did.")
    net: StudentConfig = Field(default_factory=StudentConfig, description="Student network.")
    dagger: DaggerConfig = Field(default_factory=DaggerConfig, description="DAgger.")
    iterations: int = Field(400, ge=1, description="DAgger iterations.")
    save_every: int = Field(25, ge=1, description="Checkpoint period [iterations].")
    keep_checkpoints: int = Field(2, ge=1, description="Checkpoints kept (older pruned).")
    seed: int = Field(0, ge=0, description="Seed (networks, sampling, environments).")
    torch_threads: int = Field(1, ge=1, le=64, description="Torch intra-op threads.")
    export: bool = Field(True, description="Export RUN/artifact at the end.")

    @model_validator(mode="after")
    def _check(self):
        if self.latents != "encode" and self.generator is None:
            raise ValueError(f"latents {self.latents!r} needs a generator run")
        return self

    @property
    def needs_idle_latent(self) -> bool:
        """A latent student with a settle phase (an explicit one holds its last reference)."""
        return self.net.kind != "explicit" and self.dagger.settle_s > 0

    @property
    def needs_autoencoder(self) -> bool:
        """Latents encoded from the clips (an explicit-reference student reads none)."""
        return self.net.kind != "explicit" and self.latents != "generate"

    @property
    def generator_artifact(self) -> bool:
        """``generator`` names an artifact folder (used as shipped), not a generator run."""
        return self.generator is not None and is_artifact_dir(self.generator)


def is_artifact_dir(path: str | Path) -> bool:
    return (Path(path) / MANIFEST_FILE).is_file()


def _quick_net() -> StudentConfig:
    return StudentConfig(width=64, depth=2, cond_width=64, freq_dim=32)


@register_preset("train.student", "quick")
def _quick() -> StudentTrainConfig:
    return StudentTrainConfig(
        out="runs/student-quick",
        max_clips=4,
        num_envs=8,
        net=_quick_net(),
        dagger=DaggerConfig(
            steps_per_env=16,
            beta_anneal_iters=4,
            buffer_size=4096,
            updates_per_iter=16,
            batch_size=128,
            lr=1e-3,
        ),
        iterations=6,
        save_every=3,
    )


@register_preset("train.student", "default")
def _default() -> StudentTrainConfig:
    """The shipped student's recipe (artifacts/default): 2 DDIM steps, trained and run, track
    as well as 10 with commands half as jerky (docs/results.md, 2a-jerk)."""
    return StudentTrainConfig(
        out="runs/student", net=StudentConfig(ddim_steps=2), dagger=DaggerConfig(settle_s=SETTLE_S)
    )


@register_preset("train.student", "paper")
def _paper() -> StudentTrainConfig:
    return StudentTrainConfig(
        out="runs/student-paper",
        num_envs=256,
        net=StudentConfig(cond_width=256),
        dagger=DaggerConfig(
            steps_per_env=24,
            beta_anneal_iters=500,
            buffer_size=1_000_000,
            updates_per_iter=64,
            batch_size=4096,
            lr=1e-4,
            settle_s=SETTLE_S,
        ),
        iterations=5000,
        save_every=100,
    )
