"""The MotionMillion layout (272-value motion vectors, from MotionStreamer), read and written.

A MotionMillion folder::

    motion_data/vector_272/NAME.npy   (T, 272) float, 30 fps (NAME may contain sub-folders)
    texts/NAME.txt                    one caption per line (a HumanML3D "#..." tail is ignored)
    mean_std/vector_272/mean.npy, std.npy
    split/version1/t2m_60_300/{train,val,test,all}.txt

One row of the 272 layout (frame t; heading = yaw of the root rotation, "no heading" = rotated
so the body faces +Z; rows 0 of the velocity parts hold zeros / identity):

=========  =====================================================================
0:2        root x/z displacement from frame t-1 to t, in frame t-1's heading frame
2:8        heading change from t-1 to t, 6D (first two rows of the 3x3 rotation)
8:74       22 joint positions, root at the x/z origin, heading removed (root y kept)
74:140     22 joint velocities: difference of those local positions, t-1 to t
140:272    22 local joint rotations, 6D (first two rows); the root's without heading
=========  =====================================================================

Positions are the source of truth here: ``mm272_to_joints`` recovers joints from them (the
way MotionStreamer's ``recover_from_local_position`` does), and ``joints_to_mm272`` writes
them; the rotations written from positions alone are swing-only estimates (HumanML3D's IK).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.human_features import joints_to_features, quat_to_matrix, swing_ik
from sim.human_skeleton import FPS, NUM_JOINTS
from train.data.humanml3d import (
    HumanML3DDataset,
    Rejection,
    as_captions,
    load_features,
    save_npy,
    save_text,
    write_clip,
    write_split,
)

MM_DIM = 8 + NUM_JOINTS * 12  # 272
MM_FPS = 30.0
MOTION_DIR = "motion_data/vector_272"
TEXT_DIR = "texts"
MEAN_STD_DIR = "mean_std/vector_272"
SPLIT_DIR = "split/version1/t2m_60_300"
MM_GROUPS = {
    "root_vel": slice(0, 2),
    "heading_vel": slice(2, 8),
    "pos": slice(8, 74),
    "vel": slice(74, 140),
    "rot": slice(140, 272),
}


def _rot_yaw(a: np.ndarray) -> np.ndarray:
    c, s, z, o = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack([c, z, s, z, o, z, -s, z, c], -1).reshape(np.shape(a) + (3, 3))


def _six(m: np.ndarray) -> np.ndarray:
    return m[..., :2, :].reshape(m.shape[:-2] + (6,))


def _from_six(d: np.ndarray) -> np.ndarray:
    """6D (two rows) -> rotation matrix, Gram-Schmidt."""
    a, b = d[..., :3], d[..., 3:6]
    x = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b - (x * b).sum(-1, keepdims=True) * x
    y = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.stack([x, y, np.cross(x, y)], axis=-2)


def joints_to_mm272(joints: np.ndarray, rotations: np.ndarray | None = None) -> np.ndarray:
    """(T, 22, 3) joints (metres, Y up, on the floor) -> (T, 272). ``rotations`` (T, 22, 3, 3):
    local joint rotations with the root's global; estimated from the positions if None."""
    j = np.asarray(joints, dtype=np.float64)
    t = len(j)
    if rotations is None:
        q = swing_ik(j, smooth_forward=True)
        q[:, 0] = q[:, 0] * [
            1,
            -1,
            -1,
            -1,
        ]  # the IK's root turns the body to +Z; its pose is the inverse
        rotations = quat_to_matrix(q)
    rot = np.array(rotations, dtype=np.float64)
    heading = -np.arctan2(rot[:, 0, 0, 2], rot[:, 0, 2, 2])
    h_rot = _rot_yaw(heading)
    pos = j - j[:1, :1] * [1, 0, 1]
    root_step = pos[1:, 0] - pos[:-1, 0]
    local = pos.copy()
    local[..., [0, 2]] -= pos[:, :1, [0, 2]]
    local = np.einsum("tij,tkj->tki", h_rot, local)
    out = np.zeros((t, MM_DIM))
    out[0, 2], out[0, 6] = 1.0, 1.0
    out[1:, 2:8] = _six(_rot_yaw(np.diff(heading)))
    out[1:, 0:2] = np.einsum("tij,tj->ti", h_rot[:-1], root_step)[:, [0, 2]]
    out[:, 8:74] = local.reshape(t, -1)
    out[1:, 74:140] = (local[1:] - local[:-1]).reshape(t - 1, -1)
    rot[:, 0] = h_rot @ rot[:, 0]
    out[:, 140:272] = _six(rot).reshape(t, -1)
    return out.astype(np.float32)


def mm272_to_joints(vec: np.ndarray) -> np.ndarray:
    """(T, 272) -> (T, 22, 3) joint positions: accumulate the heading, add it back to the
    local positions, integrate the root."""
    v = np.asarray(vec, dtype=np.float64)
    t = len(v)
    rel = _from_six(v[:, 2:8])
    heading = np.zeros((t, 3, 3))
    heading[0] = rel[0]
    for k in range(1, t):
        heading[k] = rel[k] @ heading[k - 1]
    inv = np.transpose(heading, (0, 2, 1))
    local = v[:, 8:74].reshape(t, NUM_JOINTS, 3)
    pos = np.einsum("tij,tkj->tki", inv, local)
    step = np.zeros((t, 3))
    step[:, 0], step[:, 2] = v[:, 0], v[:, 1]
    step[1:] = np.einsum("tij,tj->ti", inv[:-1], step[1:])
    root = np.cumsum(step, axis=0)
    pos[..., 0] += root[:, None, 0]
    pos[..., 2] += root[:, None, 2]
    return pos.astype(np.float32)


def resample_joints(joints: np.ndarray, src_fps: float, dst_fps: float = FPS) -> np.ndarray:
    """Linear interpolation of joint positions in time."""
    t_src = np.arange(len(joints)) / src_fps
    t_dst = np.arange(0.0, t_src[-1] + 1e-9, 1.0 / dst_fps)
    flat = joints.reshape(len(joints), -1)
    return np.stack(
        [np.interp(t_dst, t_src, flat[:, k]) for k in range(flat.shape[1])], -1
    ).reshape(len(t_dst), *joints.shape[1:])


# --------------------------------------------------------------------------- files


def read_mm_texts(path: str | Path) -> list[str]:
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    return [x.split("#")[0].strip() for x in lines if x.split("#")[0].strip()]


def write_mm_clip(root: str | Path, name: str, vec: np.ndarray, captions: Sequence[str]) -> Path:
    r = Path(root)
    save_text(r / TEXT_DIR / f"{name}.txt", "".join(c.text + "\n" for c in as_captions(captions)))
    return save_npy(r / MOTION_DIR / f"{name}.npy", np.asarray(vec, dtype=np.float32))


def write_mm_stats(root: str | Path, mean: np.ndarray, std: np.ndarray) -> None:
    save_npy(Path(root) / MEAN_STD_DIR / "mean.npy", np.asarray(mean, dtype=np.float32))
    save_npy(Path(root) / MEAN_STD_DIR / "std.npy", np.asarray(std, dtype=np.float32))


def write_mm_split(
    root: str | Path, split: str, names: Sequence[str], split_dir: str = SPLIT_DIR
) -> Path:
    return save_text(Path(root) / split_dir / f"{split}.txt", "".join(f"{n}\n" for n in names))


class MotionMillionDataset(HumanML3DDataset):
    """A split of a MotionMillion folder, validated like ``HumanML3DDataset`` (272 values)."""

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        *,
        split_dir: str = SPLIT_DIR,
        min_frames: int = 60,
        max_frames: int | None = None,
        normalize: bool = False,
    ):
        r = Path(root)
        names = [
            x.strip()
            for x in (r / split_dir / f"{split}.txt").read_text().splitlines()
            if x.strip()
        ]
        self._mm_root = r
        super().__init__(
            r,
            split,
            min_frames=min_frames,
            max_frames=max_frames,
            feature_dim=MM_DIM,
            fps=MM_FPS,
            names=names,
            motion_dir=MOTION_DIR,
        )
        stats = r / MEAN_STD_DIR
        if (stats / "mean.npy").is_file():
            self.mean, self.std = np.load(stats / "mean.npy"), np.load(stats / "std.npy")
        if normalize:
            if self.mean is None:
                raise FileNotFoundError(f"{stats}: normalize=True needs mean.npy and std.npy")
            for it in self.items:
                it.features = ((it.features - self.mean) / self.std).astype(np.float32)


# --------------------------------------------------------------------------- import into HumanML3D


@dataclass
class MMImportReport:
    out_dir: str
    imported: list[str] = field(default_factory=list)
    rejected: list[Rejection] = field(default_factory=list)


def import_motionmillion(
    src: str | Path,
    out_dir: str | Path,
    split: str = "all",
    split_dir: str = SPLIT_DIR,
    fps: float = MM_FPS,
    min_frames: int = 2,
    progress: Callable[[int, int, str], None] | None = None,
) -> MMImportReport:
    """Convert a MotionMillion split to HumanML3D clips (20 fps, 263 features) in ``out_dir``.
    Unusable clips are listed with the reason; the rest go on. Writes ``all.txt``."""
    s, out = Path(src), Path(out_dir)
    names = [
        x.strip() for x in (s / split_dir / f"{split}.txt").read_text().splitlines() if x.strip()
    ]
    rep = MMImportReport(str(out))
    for k, name in enumerate(names):
        path = s / MOTION_DIR / f"{name}.npy"
        vec, reason = load_features(path, MM_DIM, min_frames, None)
        text = s / TEXT_DIR / f"{name}.txt"
        caps = read_mm_texts(text) if vec is not None and text.is_file() else []
        if vec is not None and not caps:
            reason = "no captions"
        if vec is None or reason:
            rep.rejected.append(Rejection(name, str(path), reason or "unusable"))
        else:
            joints = resample_joints(mm272_to_joints(vec), fps)
            flat = name.replace("/", "_")
            if len(joints) < 3:
                rep.rejected.append(Rejection(name, str(path), f"{len(joints)} frames at 20 fps"))
            else:
                write_clip(
                    out,
                    flat,
                    joints_to_features(joints),
                    caps,
                    meta={"source": "motionmillion", "file": str(path)},
                )
                rep.imported.append(flat)
        if progress is not None:
            progress(k + 1, len(names), name)
    if rep.imported:
        write_split(out, "all", rep.imported)
    save_text(
        out / "motionmillion_import.json",
        json.dumps({"imported": rep.imported, "rejected": [str(r) for r in rep.rejected]}, indent=2)
        + "\n",
    )
    return rep


convert_to_humanml3d = import_motionmillion  # the name ``rgd data import motionmillion`` uses
