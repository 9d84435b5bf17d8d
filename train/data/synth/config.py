"""Configuration of an rgd-synth build, with its presets."""

from __future__ import annotations

from pydantic import Field, field_validator

from rgd.config import RgdConfig, register_preset


class SynthConfig(RgdConfig):
    """How many clips of which families to generate, how to split them, how to build."""

    seed: int = Field(
        0, ge=0, description="Seed: the same seed gives the same library, clip for clip."
    )
    clips_per_family: int = Field(
        160, ge=1, le=100_000, description="Clips generated per family, before mirroring (count)."
    )
    mirror: bool = Field(
        True, description="Also write each clip mirrored left-right, with mirrored captions."
    )
    families: tuple[str, ...] = Field(
        (), description="Families to build (names); empty: all of them."
    )
    captions_per_clip: int = Field(
        4, ge=3, le=10, description="Captions written per clip (count, >= 3)."
    )
    groups: int = Field(
        10,
        ge=3,
        le=100,
        description="Parameter groups per family (ranges of its main parameter); "
        "splits are made of whole groups.",
    )
    val_groups: int = Field(
        1, ge=1, description="Groups per family held out for validation (count)."
    )
    test_groups: int = Field(
        1, ge=1, description="Groups per family held out for testing, unseen in training (count)."
    )
    workers: int = Field(
        2, ge=1, le=64, description="Worker processes for the build (count; 1: no pool)."
    )

    @field_validator("families")
    @classmethod
    def _known(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        from train.data.synth.families import FAMILIES

        unknown = [f for f in v if f not in FAMILIES]
        if unknown:
            raise ValueError(f"unknown families {unknown}; known: {sorted(FAMILIES)}")
        return v

    def family_names(self) -> list[str]:
        from train.data.synth.families import FAMILIES

        return list(self.families) if self.families else list(FAMILIES)

    def group_count(self) -> int:
        """Groups actually used: no more than there are clips, at least one per split."""
        return max(self.val_groups + self.test_groups + 1, min(self.groups, self.clips_per_family))


@register_preset("synth", "quick")
def _quick() -> SynthConfig:
    return SynthConfig(clips_per_family=5)


@register_preset("synth", "default")
def _default() -> SynthConfig:
    return SynthConfig(clips_per_family=160)
