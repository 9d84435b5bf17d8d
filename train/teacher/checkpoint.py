"""Checkpoints of a teacher run: written atomically, the newest named by ``latest.json``.

``ckpt_<it>.pt`` holds what all ranks share (networks with their normalizers, optimizer, lr,
stage, kept clips, curriculum); ``ckpt_<it>.rank<r>.pt`` what each rank owns (its environments'
full state, its RNGs), so ``--resume`` continues exactly where the run stopped.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from train.atomic import atomic_json, atomic_save  # noqa: F401  (re-exported)

LATEST = "latest.json"


def shared_path(ckpt_dir: Path, it: int) -> Path:
    return ckpt_dir / f"ckpt_{it:06d}.pt"


def rank_path(ckpt_dir: Path, it: int, rank: int) -> Path:
    return ckpt_dir / f"ckpt_{it:06d}.rank{rank}.pt"


def save_rank(ckpt_dir: Path, it: int, rank: int, state: dict) -> None:
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    atomic_save(state, rank_path(ckpt_dir, it, rank))


def save_shared(ckpt_dir: Path, it: int, state: dict, world: int, keep: int) -> Path:
    """Rank 0, after every rank saved its part: the shared file, then the pointer."""
    p = shared_path(ckpt_dir, it)
    atomic_save(state, p)
    atomic_json({"iteration": it, "file": p.name, "world": world}, ckpt_dir / LATEST)
    _prune(ckpt_dir, keep)
    return p


def _prune(ckpt_dir: Path, keep: int) -> None:
    its = sorted(int(p.stem.split("_")[1]) for p in ckpt_dir.glob("ckpt_*.pt") if "." not in p.stem)
    for it in its[:-keep]:
        for p in ckpt_dir.glob(f"ckpt_{it:06d}*.pt"):
            p.unlink(missing_ok=True)


def latest(ckpt_dir: Path) -> dict | None:
    p = ckpt_dir / LATEST
    return json.loads(p.read_text()) if p.is_file() else None


def load(ckpt_dir: Path, rank: int) -> tuple[dict, dict]:
    """(shared, this rank's) state of the newest checkpoint."""
    info = latest(ckpt_dir)
    if info is None:
        raise FileNotFoundError(f"{ckpt_dir}: no checkpoint to resume from")
    it = int(info["iteration"])
    shared = torch.load(shared_path(ckpt_dir, it), weights_only=False)
    mine = torch.load(rank_path(ckpt_dir, it, rank), weights_only=False)
    return shared, mine


def teacher_file(path: str | Path) -> Path:
    """The file a ``--teacher`` path names: itself, or a run folder's ``teacher.pt``, else its
    newest checkpoint."""
    p = Path(path)
    if p.is_dir():
        info = latest(p / "checkpoints")
        if (p / "teacher.pt").is_file():
            return p / "teacher.pt"
        if info is not None:
            return p / "checkpoints" / info["file"]
        raise FileNotFoundError(f"{path}: no teacher.pt and no checkpoint")
    return p


def load_teacher(path: str | Path):
    """The teacher networks (normalizers included) from ``teacher.pt``, a shared checkpoint
    file, or a run folder (its ``teacher.pt``, else its newest checkpoint); for DAgger
    labelling and evaluation. Returns ``(policy, env_config_dict_or_None)``."""
    from policies.config import TeacherConfig
    from policies.teacher import TeacherActorCritic

    file = teacher_file(path)
    blob = torch.load(file, weights_only=False)
    if "state_dict" in blob:  # teacher.pt
        net, state, env = blob["net"], blob["state_dict"], blob.get("env")
    elif "policy" in blob and "config" in blob:  # shared checkpoint
        net, state, env = blob["config"]["net"], blob["policy"], blob["config"]["env"]
    else:
        raise ValueError(
            f"{file}: not a teacher (no 'state_dict', no 'policy'; keys {sorted(blob)}); a "
            "rank's environment state ckpt_N.rankR.pt? give ckpt_N.pt or the run folder"
        )
    policy = TeacherActorCritic(TeacherConfig.model_validate(net))
    policy.load_state_dict(state)
    policy.eval()
    return policy, env


def teacher_excluded_families(path: str | Path) -> list[str]:
    """The motion families the teacher was trained without (``exclude_families``)."""
    blob = torch.load(teacher_file(path), weights_only=False)
    own = blob if "state_dict" in blob else blob["config"]
    return list(own.get("exclude_families", []))
