"""Configs of ``rgd eval pipeline`` and ``rgd eval ablations`` (presets ``eval.pipeline`` and
``eval.ablations``: ``quick`` and ``default``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from rgd.config import RgdConfig, register_preset
from rgd.protocol import DEFAULT_LCM_URL


class EvalPipelineConfig(RgdConfig):
    """Latent (implicit) vs explicit pipeline: time cost per stage and tracking metrics."""

    latent_artifacts: str | None = Field(
        None, description="Artifact with a latent-conditioned student (quick: made here)."
    )
    explicit_artifacts: str | None = Field(
        None, description="Artifact with an explicit-reference student (quick: made here)."
    )
    data: str | None = Field(
        None, description="Data folder whose clips give the prompts (quick: a tiny one made here)."
    )
    split: str = Field("test", description="Split the prompts (captions, durations) come from.")
    prompts: int = Field(8, ge=1, le=1000, description="Prompts (clips) per pipeline.")
    through_lcm: bool = Field(
        True, description="Also run both pipelines through rgd sim + rgd serve over LCM."
    )
    retarget: Literal["fast", "phc"] = Field(
        "fast", description="Retargeting setting of the explicit pipeline."
    )
    quick: bool = Field(
        False, description="Quick mode: untrained artifacts and data where none are given."
    )
    work_dir: str | None = Field(
        None, description="Where quick artifacts, data and session logs go (default: a temp dir)."
    )
    json_path: str | None = Field(None, description="Write the results to this JSON.")
    markdown: str | None = Field(None, description="Write the Markdown table to this file.")
    seed: int = Field(0, ge=0, description="Generation seed (prompt k uses seed + k).")
    lcm_url: str = Field(DEFAULT_LCM_URL, description="LCM URL (through LCM).")
    gantry: bool = Field(False, description="Through LCM: hang the robot on the sim's gantry.")
    timeout_s: float = Field(240.0, gt=0.0, description="Through LCM: start-up/prompt timeout.")


class EvalAblationsConfig(RgdConfig):
    """The ablations: student kind, held-out families, DDIM steps, CAS, experts."""

    diffusion_artifacts: tuple[str, ...] = Field(
        (),
        description="Artifacts with the diffusion student, one per training seed "
        "(comma-separated; several give means over seeds and a permutation test; quick: "
        "one made here).",
    )
    mlp_artifacts: tuple[str, ...] = Field(
        (),
        description="Artifacts with the MLP student, same generator, one per training seed "
        "(comma-separated; quick: one made here).",
    )

    @field_validator("diffusion_artifacts", "mlp_artifacts", mode="before")
    @classmethod
    def _comma_separated(cls, v):
        """One path or a comma-separated list (as the CLI and older saved configs give it)."""
        if v is None:
            return ()
        if isinstance(v, str):
            return tuple(p.strip() for p in v.split(",") if p.strip())
        return v

    data: str | None = Field(None, description="Data folder (quick: a tiny one made here).")
    split: str = Field("test", description="Split the students are evaluated on.")
    clips: int | None = Field(None, ge=1, description="Evaluate at most this many clips.")
    start: Literal["clip", "stand"] = Field(
        "clip",
        description="Where each tracked motion starts: the clip's first frame, or standing "
        "still at home, as every motion starts under rgd serve (rgd eval tracking --start).",
    )
    heldout_families: tuple[str, ...] = Field(
        ("backflip", "kung_fu", "dance_sway", "spin"),
        description="Families counted as held out (the generator and student must have been "
        "trained without them for the generalization table to mean that).",
    )
    heldout_split: str | None = Field(
        None,
        description="Split the held-out families are tracked on (default: --split); 'all': "
        "every clip of theirs, which a student trained with --exclude-families never saw.",
    )
    ddim_steps: tuple[int, ...] = Field(
        (1, 2, 5, 10), description="DDIM step counts of the curve (within the artifact's tables)."
    )
    latency_iters: int = Field(500, ge=20, description="Student calls per DDIM step count.")
    teacher_preset: str = Field("quick", description="Teacher preset of the CAS/expert runs.")
    teacher_iters: int | None = Field(
        None, ge=1, description="Iterations of each teacher run (default: the preset's)."
    )
    cas: bool = Field(True, description="Run the teacher with and without CAS.")
    experts: tuple[int, ...] = Field(
        (1, 3, 5, 7), description="Expert counts of the teacher runs (empty: not run)."
    )
    head: bool = Field(
        False, description="Compare the generator's diffusion heads, MLP vs DiT (two trainings)."
    )
    language_run: str | None = Field(
        None,
        description="Head comparison: a `rgd train all-language` folder whose autoencoder, "
        "evaluator and generator config are reused (unset: quick ones made here).",
    )
    head_steps: int = Field(1000, ge=1, description="Head comparison: steps per generator.")
    dit_depth: int = Field(4, ge=1, le=64, description="Head comparison: DiT blocks.")
    head_replications: int = Field(
        3, ge=1, description="Head comparison: evaluation replications per generator."
    )
    head_threads: int = Field(2, ge=1, le=64, description="Head comparison: torch threads.")
    quick: bool = Field(
        False, description="Quick mode: untrained artifacts and data where none are given."
    )
    work_dir: str | None = Field(None, description="Artifacts, data and runs (default: temp dir).")
    json_path: str | None = Field(None, description="Write the results to this JSON.")
    markdown: str | None = Field(None, description="Write the Markdown tables to this file.")
    plot: str | None = Field(None, description="PNG of the DDIM-steps curve.")
    seed: int = Field(0, ge=0, description="Seed.")


@register_preset("eval.pipeline", "quick")
def _pipeline_quick() -> EvalPipelineConfig:
    return EvalPipelineConfig(quick=True, prompts=2, gantry=True)


@register_preset("eval.pipeline", "default")
def _pipeline_default() -> EvalPipelineConfig:
    return EvalPipelineConfig()


@register_preset("eval.ablations", "quick")
def _ablations_quick() -> EvalAblationsConfig:
    return EvalAblationsConfig(quick=True, clips=4, latency_iters=200, experts=(1, 3, 5, 7))


@register_preset("eval.ablations", "default")
def _ablations_default() -> EvalAblationsConfig:
    return EvalAblationsConfig(teacher_preset="default")
