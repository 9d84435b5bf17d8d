"""The human side of retargeting: HumanML3D coordinates -> robot frame, resampling to 50 Hz,
foot contacts and body frames derived from the 22 joint positions.

HumanML3D: metres, Y up, facing +Z at the start, the person's left at +X. Robot (G1/MuJoCo):
Z up, facing +X, left at +Y. The map (x, y, z) -> (z, x, y) is a proper rotation (det +1).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from sim import human_skeleton as sk

H2R = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

L_HIP, R_HIP = sk.JOINT_NAMES.index("left_hip"), sk.JOINT_NAMES.index("right_hip")
L_SHO, R_SHO = sk.JOINT_NAMES.index("left_shoulder"), sk.JOINT_NAMES.index("right_shoulder")
NECK, PELVIS = sk.JOINT_NAMES.index("neck"), 0
ANKLES = (sk.FOOT_LEFT[0], sk.FOOT_RIGHT[0])
TOES = (sk.FOOT_LEFT[1], sk.FOOT_RIGHT[1])


class HumanMotionError(ValueError):
    """Joint positions that cannot be retargeted (the message says why)."""


def check_joints(joints: np.ndarray, min_frames: int = 2) -> np.ndarray:
    j = np.asarray(joints, dtype=np.float64)
    if j.ndim != 3 or j.shape[1:] != (sk.NUM_JOINTS, 3):
        raise HumanMotionError(f"joints have shape {j.shape}, expected (T, 22, 3)")
    if not np.isfinite(j).all():
        raise HumanMotionError("joints contain NaN or inf")
    if len(j) < min_frames:
        raise HumanMotionError(f"{len(j)} frames, need at least {min_frames}")
    return j


def to_robot_frame(joints: np.ndarray) -> np.ndarray:
    """(T,22,3) HumanML3D coordinates -> robot frame (Z up, +X forward)."""
    return np.asarray(joints, dtype=np.float64) @ H2R.T


def resample(x: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """Cubic resampling along axis 0 over the clip's duration (first to last frame)."""
    t_in = np.arange(len(x)) / fps_in
    n_out = int(np.floor(t_in[-1] * fps_out + 1e-9)) + 1
    t_out = np.arange(n_out) / fps_out
    if len(x) < 4:
        flat = x.reshape(len(x), -1)
        cols = [np.interp(t_out, t_in, flat[:, k]) for k in range(flat.shape[1])]
        return np.stack(cols, axis=1).reshape(n_out, *x.shape[1:])
    return CubicSpline(t_in, x, axis=0)(t_out)


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def frame_from(up: np.ndarray, left: np.ndarray) -> np.ndarray:
    """(T,3,3) rotations with columns forward, left, up; ``up`` is kept exactly."""
    z = unit(up)
    y = unit(left - (left * z).sum(-1, keepdims=True) * z)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


def body_frames(j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pelvis and torso frames (robot coordinates). Both share the trunk axis pelvis->neck,
    because the G1's torso only yaws relative to its pelvis; their yaws come from the hips
    and the shoulders."""
    up = j[:, NECK] - j[:, PELVIS]
    pelvis = frame_from(up, j[:, L_HIP] - j[:, R_HIP])
    torso = frame_from(up, j[:, L_SHO] - j[:, R_SHO])
    return pelvis, torso


def ground_height(j: np.ndarray) -> float:
    """The floor under the clip: HumanML3D puts it at the lowest foot point (0)."""
    return float(j[:, [*ANKLES, *TOES], 2].min())


def standing_ankle_height(j: np.ndarray, floor: float) -> float:
    """Ankle height above the floor with the foot flat (low percentile over the clip)."""
    h = np.percentile(j[:, list(ANKLES), 2] - floor, 10)
    return float(np.clip(h, 0.03, 0.15))


def foot_contacts(
    j: np.ndarray, fps: float, speed: float, height: float, min_frames: int
) -> np.ndarray:
    """(T,2) planted feet (left, right): ankle near its standing height and the foot slow."""
    floor = ground_height(j)
    a_h = standing_ankle_height(j, floor)
    out = np.zeros((len(j), 2), dtype=bool)
    for k, (a, t) in enumerate(zip(ANKLES, TOES, strict=True)):
        low = (j[:, a, 2] - floor < a_h + height) | (j[:, t, 2] - floor < height)
        v = np.zeros(len(j))
        if len(j) > 1:
            d = np.linalg.norm(np.diff(j[:, [a, t]], axis=0), axis=-1).max(axis=1) * fps
            v[1:] = d
            v[0] = d[0]
            v[:-1] = np.maximum(v[:-1], d)  # a frame is slow if it and its neighbours are
        out[:, k] = drop_short_runs(low & (v < speed), min_frames)
    return out


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of True as half-open (start, end) pairs."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def drop_short_runs(mask: np.ndarray, min_len: int) -> np.ndarray:
    out = np.asarray(mask, bool).copy()
    for a, b in runs(out):
        if b - a < min_len:
            out[a:b] = False
    return out
