"""Configs of the data-building side of retargeting: the stability filter and the batch
processing of a HumanML3D-format folder (the retargeter's own ``RetargetConfig`` is
``sim.retarget.config``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from rgd.config import RgdConfig
from sim.retarget.config import RetargetConfig


class StabilityConfig(RgdConfig):
    """The motion filter: CoM vs CoP (support polygon of the planted feet) on the ground."""

    threshold: float = Field(
        0.15,
        gt=0.0,
        le=2.0,
        description="A frame is stable when the ground distance CoM-CoP is below this [m]. "
        "The G1's hips are 0.23 m apart, so in ordinary single support (walking, running) "
        "its CoM projects ~0.1 m beside the stance sole; 0.15 m keeps that and drops leaning "
        "out of the support.",
    )
    max_unstable_frames: int = Field(
        100, ge=1, le=100000, description="Longest allowed unstable run [frames @ 50 Hz]."
    )
    point: Literal["com", "zmp"] = Field(
        "com",
        description="Project the centre of mass (com) or the zero-moment point of the "
        "kinematic motion (zmp, includes CoM acceleration) onto the ground.",
    )
    sole_height: float = Field(
        0.03,
        gt=0.0,
        le=0.2,
        description="Foot sole points below this height make up the support polygon [m].",
    )
    zmp_smooth: float = Field(
        2.0, ge=0.0, le=20.0, description="zmp: Gaussian smoothing of the CoM [frames]."
    )


class ProcessConfig(RgdConfig):
    """Retargeting and filtering of every clip of a HumanML3D-format folder."""

    retarget: RetargetConfig = Field(default_factory=RetargetConfig, description="Retargeting.")
    stability: StabilityConfig = Field(
        default_factory=StabilityConfig, description="The stability filter."
    )
    setting: Literal["fast", "phc"] = Field("fast", description="Retargeting setting.")
    workers: int = Field(2, ge=1, le=64, description="Worker processes for retargeting.")
    min_frames: int = Field(
        40, ge=2, le=10000, description="Clips with fewer frames are rejected [frames @ 20 fps]."
    )
    max_clips: int | None = Field(
        None, ge=1, description="Process at most this many clips (in name order; for trials)."
    )
