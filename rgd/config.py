"""Typed, frozen configuration shared by every rgd command.

Each component defines a ``RgdConfig`` subclass next to the code it configures: fields carry
units and ranges, and their descriptions become the CLI help. Presets (``quick``, ``default``,
``paper``) are Python objects registered here, and every run saves its resolved config.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict

C = TypeVar("C", bound="RgdConfig")


class RgdConfig(BaseModel):
    """Base for all configs: immutable, unknown keys rejected, validated on assignment."""

    model_config = ConfigDict(frozen=True, extra="forbid", validate_default=True)

    def save(self, path: str | Path) -> Path:
        """Write the resolved config as JSON (the record that makes a run reproducible)."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(self.model_dump(mode="json"), indent=2, sort_keys=True) + "\n")
        return p

    @classmethod
    def load(cls: type[C], path: str | Path) -> C:
        return cls.model_validate(json.loads(Path(path).read_text()))

    @classmethod
    def help(cls, name: str) -> str:
        """The field's description, for the CLI."""
        return cls.model_fields[name].description or ""


_PRESETS: dict[tuple[str, str], Callable[[], RgdConfig]] = {}
PRESET_NAMES = ("quick", "default", "paper")


def register_preset(kind: str, name: str) -> Callable[[Callable[[], C]], Callable[[], C]]:
    """Register a factory returning the ``name`` preset of config ``kind`` (e.g. "teacher")."""

    def deco(fn: Callable[[], C]) -> Callable[[], C]:
        if (kind, name) in _PRESETS:
            raise ValueError(f"preset {kind}/{name} registered twice")
        _PRESETS[(kind, name)] = fn
        return fn

    return deco


def preset(kind: str, name: str, **overrides: Any) -> RgdConfig:
    """The preset, with field overrides applied (and validated)."""
    try:
        base = _PRESETS[(kind, name)]()
    except KeyError:
        known = sorted(n for k, n in _PRESETS if k == kind)
        raise KeyError(f"no preset {name!r} for {kind!r}; known: {known}") from None
    if not overrides:
        return base
    return type(base).model_validate({**base.model_dump(), **overrides})


def presets_for(kind: str) -> list[str]:
    return sorted(n for k, n in _PRESETS if k == kind)
