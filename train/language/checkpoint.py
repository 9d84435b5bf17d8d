"""Checkpoints of a language run: atomic files, the newest named by ``latest.json``.

A checkpoint holds everything the next step depends on (weights, optimizer moments, EMA
weights, the step, the resolved config); batches and noise are functions of (seed, step), so
nothing else is needed to resume to the same state.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from train.atomic import atomic_json, atomic_save  # noqa: F401  (re-exported)
from train.language.config import RESUMABLE_FIELDS

LATEST = "latest.json"
CKPT_DIR = "checkpoints"


class ConfigMismatch(ValueError):
    """A checkpoint made with another config; the message names every differing field."""


def ckpt_path(run_dir: Path, step: int) -> Path:
    return run_dir / CKPT_DIR / f"ckpt_{step:07d}.pt"


def save_checkpoint(run_dir: Path, step: int, state: dict, keep: int) -> Path:
    """Write the checkpoint, then point ``latest.json`` at it, then prune old ones."""
    p = atomic_save(state, ckpt_path(run_dir, step))
    atomic_json({"step": step, "file": p.name}, run_dir / CKPT_DIR / LATEST)
    old = sorted((run_dir / CKPT_DIR).glob("ckpt_*.pt"))[:-keep]
    for q in old:
        q.unlink(missing_ok=True)
    return p


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The checkpoint ``latest.json`` names (None if there is none)."""
    ptr = run_dir / CKPT_DIR / LATEST
    if not ptr.is_file():
        return None
    p = run_dir / CKPT_DIR / json.loads(ptr.read_text())["file"]
    return p if p.is_file() else None


def load_checkpoint(path: Path, device: torch.device) -> dict:
    return torch.load(path, map_location=device, weights_only=False)


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def config_differences(saved: dict, current: dict) -> list[str]:
    """``field: checkpoint value != this run's value`` for every field that matters."""
    a, b = _flat(saved), _flat(current)
    out = []
    for k in sorted(set(a) | set(b)):
        if k.split(".")[0] in RESUMABLE_FIELDS:
            continue
        va, vb = a.get(k, "<absent>"), b.get(k, "<absent>")
        if isinstance(va, list):
            va = tuple(va)
        if isinstance(vb, list):
            vb = tuple(vb)
        if va != vb:
            out.append(f"{k}: {va!r} in the checkpoint, {vb!r} now")
    return out


def check_resumable(path: Path, saved: dict, current: dict) -> None:
    diffs = config_differences(saved, current)
    if diffs:
        raise ConfigMismatch(
            f"{path}: made with another config, refusing to resume ({'; '.join(diffs)})"
        )
