"""Config of ``rgd eval tracking`` with the presets ``eval.tracking``/{quick,default,paper}."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from rgd.config import RgdConfig, register_preset
from rgd.protocol import DEFAULT_LCM_URL
from sim.config import LatencyWindow
from train.data.heldout import OnlyFamilies


class EvalTrackingConfig(RgdConfig):
    """Track held-out clips with a student artifact and measure success, E_mpjpe, E_mpkpe."""

    artifacts: str = Field("artifacts/default", description="Artifact directory.")
    data: str | None = Field(
        None, description="Data folder (default: the one the student was trained on)."
    )
    split: str = Field("test", description="Split list of the clips tracked ('all': every clip).")
    families: OnlyFamilies = ()
    clips: int | None = Field(None, ge=1, description="Track at most this many clips.")
    through_lcm: bool = Field(
        False, description="Through rgd sim + rgd serve over LCM (else in-process)."
    )
    latents: Literal["generate", "encode"] = Field(
        "generate",
        description="In-process latents: from the caption through the artifact's generator "
        "(as deployment), or encoded from the clip (needs --autoencoder).",
    )
    autoencoder: str | None = Field(None, description="Autoencoder run for latents=encode.")
    reference: Literal["clip", "pipeline"] = Field(
        "clip",
        description="In-process, explicit-reference students: track the clip's own reference "
        "(clip), or the one the explicit pipeline makes from the caption (pipeline: generate, "
        "decode, retarget, as `rgd serve --pipeline explicit`; through LCM it always is).",
    )
    retarget: Literal["fast", "phc"] = Field(
        "fast", description="Explicit pipeline: retargeting setting (fast or phc)."
    )
    start: Literal["clip", "stand"] = Field(
        "clip",
        description="In-process start: the clip's first frame, or standing still at home "
        "(the reference then moved to where the robot stands), as every motion starts "
        "through LCM.",
    )
    json_path: str | None = Field(None, description="Write the results to this JSON.")
    video_dir: str | None = Field(None, description="MP4s of the best and worst clip here.")
    seed: int = Field(
        0,
        ge=0,
        description="Generation seed: clip k is generated at seed + k, in-process and "
        "through LCM (its prompt carries the seed), so both see the same motion.",
    )
    sim_seed: int | None = Field(
        None,
        ge=0,
        description="In-process: seed of the simulator's own draws (each command's latency), "
        "apart from the generation seed; default: --seed. Other values show which clips sit "
        "at the edge, as the live draws through LCM do.",
    )
    ensemble: float | Literal["manifest", "off"] = Field(
        "manifest",
        description="In-process: temporal ensembling of an action-chunk student's chunks: "
        "manifest (what rgd serve runs), off (each chunk's first action), or a decay (a "
        "chunk made k ticks ago weighs exp(-decay * k)).",
    )
    max_envs: int = Field(64, ge=1, le=4096, description="In-process: envs per wave.")
    lcm_url: str = Field(DEFAULT_LCM_URL, description="LCM URL (through-LCM).")
    gantry: bool = Field(False, description="Through-LCM: hang the robot on the gantry.")
    log_dir: str | None = Field(None, description="Through-LCM: keep the session logs here.")
    timeout_s: float = Field(
        120.0, gt=0.0, description="Through-LCM: give up on a start-up or prompt after this."
    )

    @model_validator(mode="after")
    def _check(self):
        if self.latents == "encode" and self.autoencoder is None and not self.through_lcm:
            raise ValueError("latents 'encode' needs --autoencoder")
        if self.start == "stand" and self.through_lcm:
            raise ValueError("--start applies in-process; through LCM every motion starts standing")
        if self.sim_seed is not None and self.through_lcm:
            raise ValueError("--sim-seed applies in-process; through LCM rgd sim draws live")
        if self.ensemble != "manifest" and self.through_lcm:
            raise ValueError(
                "--ensemble applies in-process; through LCM rgd serve runs the manifest's"
            )
        return self


@register_preset("eval.tracking", "quick")
def _quick() -> EvalTrackingConfig:
    return EvalTrackingConfig(clips=2)


@register_preset("eval.tracking", "default")
def _default() -> EvalTrackingConfig:
    return EvalTrackingConfig(clips=32)


@register_preset("eval.tracking", "paper")
def _paper() -> EvalTrackingConfig:
    return EvalTrackingConfig(clips=None)


class EvalTeacherConfig(RgdConfig):
    """Track held-out clips with a teacher checkpoint (privileged, the reference given)."""

    teacher: str = Field(
        "runs/teacher", description="Teacher run folder, its teacher.pt or a checkpoint file."
    )
    data: str | None = Field(
        None, description="Data folder (default: the one in the run's config.json)."
    )
    split: str = Field("test", description="Split list of the clips tracked ('all': every clip).")
    families: OnlyFamilies = ()
    clips: int | None = Field(None, ge=1, description="Track at most this many clips.")
    physics: Literal["sim", "run"] = Field(
        "sim",
        description="sim: rgd sim's physics (2 ms timestep, 500 Hz PD), the robot the daemon "
        "drives; run: the physics the teacher trained with (its env.sim).",
    )
    latency_ms: LatencyWindow | None = Field(
        None,
        description="Command latency window [ms], MIN:MAX (default: rgd sim's, 18:30); 0: "
        "none, to see what the delay costs a teacher.",
    )
    json_path: str | None = Field(None, description="Write the results to this JSON.")
    video_dir: str | None = Field(None, description="MP4s of the best and worst clip here.")


@register_preset("eval.teacher", "quick")
def _teacher_quick() -> EvalTeacherConfig:
    return EvalTeacherConfig(clips=2)


@register_preset("eval.teacher", "default")
def _teacher_default() -> EvalTeacherConfig:
    return EvalTeacherConfig(clips=32)


@register_preset("eval.teacher", "paper")
def _teacher_paper() -> EvalTeacherConfig:
    return EvalTeacherConfig(clips=None)
