"""Skeleton scaling: human key points -> targets in G1 proportions.

Each limb keeps the human's bone directions with the G1's segment lengths (per-bone ratios);
the pelvis, hips and shoulders are placed from the human body frames with the G1's own
(rigid) offsets, so the targets are reachable by the G1's kinematics up to limb bending.
Planted feet are then held still and flat on the ground for their whole contact run.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from sim import human_skeleton as sk
from sim.g1_facts import KEY_BODIES
from sim.retarget import human as hu
from sim.retarget.model import G1Dims, g1_dims

J = sk.JOINT_NAMES.index
LEG = {"hip": ("left_hip", "right_hip"), "knee": ("left_knee", "right_knee")}
ARM = {
    "shoulder": ("left_shoulder", "right_shoulder"),
    "elbow": ("left_elbow", "right_elbow"),
    "wrist": ("left_wrist", "right_wrist"),
}
BLEND_FRAMES = 6  # swing frames over which a held foot eases back to the human trajectory


@dataclass
class Targets:
    """G1-proportioned key-point targets in the robot frame (all (T, ...), at ``fps``)."""

    pelvis_pos: np.ndarray  # (T,3)
    pelvis_rot: np.ndarray  # (T,3,3)
    torso_rot: np.ndarray  # (T,3,3)
    hip: np.ndarray  # (T,2,3) left, right
    knee: np.ndarray
    ankle: np.ndarray
    foot_rot: np.ndarray  # (T,2,3,3)
    shoulder: np.ndarray
    elbow: np.ndarray
    hand: np.ndarray
    contact: np.ndarray  # (T,2) bool
    fps: float
    scale: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return len(self.pelvis_pos)

    def keybody_pos(self) -> np.ndarray:
        """(T,12,3) targets in ``sim.g1_facts.KEY_BODIES`` order."""
        by = {
            "hip_roll_link": self.hip, "knee_link": self.knee, "ankle_roll_link": self.ankle,
            "shoulder_roll_link": self.shoulder, "elbow_link": self.elbow,
            "wrist_roll_rubber_hand": self.hand,
        }  # fmt: skip
        cols = []
        for name in KEY_BODIES:
            side = 0 if name.startswith("left_") else 1
            cols.append(by[name.split("_", 1)[1]][:, side])
        return np.stack(cols, axis=1)


def _bone(j: np.ndarray, a: int, b: int) -> float:
    return float(np.median(np.linalg.norm(j[:, b] - j[:, a], axis=-1)))


def _limb(j: np.ndarray, start: np.ndarray, chain: list[int], lengths: list[float]):
    """Rebuild a chain from ``start`` along the human bone directions with G1 lengths."""
    out, p = [], start
    for (a, b), length in zip(zip(chain[:-1], chain[1:], strict=True), lengths, strict=True):
        d = j[:, b] - j[:, a]
        p = p + d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9) * length
        out.append(p)
    return out


def _rot_z(yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    r = np.zeros((*np.shape(yaw), 3, 3))
    r[..., 0, 0], r[..., 0, 1], r[..., 1, 0], r[..., 1, 1], r[..., 2, 2] = c, -s, s, c, 1.0
    return r


def _rot_y(pitch: float) -> np.ndarray:
    c, s = np.cos(pitch), np.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def foot_frames(ankle: np.ndarray, toe: np.ndarray, knee: np.ndarray) -> np.ndarray:
    """(T,3,3) foot orientation from the human leg: x along ankle->toe, y normal to the plane
    of shin and foot (so the foot turns with the leg, even upside down in a flip)."""
    x = hu.unit(toe - ankle)
    y = hu.unit(np.cross(knee - ankle, x))
    return np.stack([x, y, np.cross(x, y)], axis=-1)


def _hold_offsets(value: np.ndarray, contact: np.ndarray, held) -> np.ndarray:
    """Offsets that replace ``value`` by ``held(run_values)`` on each contact run and ease
    back to zero over ``BLEND_FRAMES`` swing frames on either side."""
    t = len(value)
    off = np.zeros_like(value)
    rs = hu.runs(contact)
    for a, b in rs:
        off[a:b] = held(value[a:b]) - value[a:b]
    for a, b in rs:
        for k in range(1, BLEND_FRAMES + 1):
            w = 1.0 - k / (BLEND_FRAMES + 1)
            for i, ref in ((a - k, a), (b - 1 + k, b - 1)):
                if 0 <= i < t and not contact[i]:
                    off[i] += w * off[ref]
    return off


def _flatten(rot: np.ndarray, contact: np.ndarray) -> np.ndarray:
    """Planted: flat on the ground at the run's mean heading; eased in and out over
    ``BLEND_FRAMES`` swing frames (rotation-vector interpolation)."""
    head = rot[:, :, 0]
    yaw = np.unwrap(np.arctan2(head[:, 1], head[:, 0]))
    out = rot.copy()
    for a, b in hu.runs(contact):
        flat = _rot_z(np.mean(yaw[a:b]))
        out[a:b] = flat
        for k in range(1, BLEND_FRAMES + 1):
            w = 1.0 - k / (BLEND_FRAMES + 1)
            for i in (a - k, b - 1 + k):
                if 0 <= i < len(rot) and not contact[i]:
                    d = Rotation.from_matrix(rot[i].T @ flat).as_rotvec()
                    out[i] = rot[i] @ Rotation.from_rotvec(w * d).as_matrix()
    return out


def _feet(ankle, toe, knee, contact, a_g1: float):
    """Hold planted ankles (mean xy, flat height) and build foot orientations: the human
    foot frame with its rest pitch removed (a flat human foot points ~20 deg down from ankle
    to toe, the G1's sole is flat), and flat while planted."""
    ankle = ankle.copy()
    rot = np.zeros((*ankle.shape[:2], 3, 3))
    for k in range(2):
        c = contact[:, k]
        f = foot_frames(ankle[:, k], toe[:, k], knee[:, k])
        pitch = np.arcsin(np.clip(-f[:, 2, 0], -1.0, 1.0))  # toe below ankle: positive
        rest = np.median(pitch[c]) if c.any() else np.median(pitch)
        rot[:, k] = _flatten(f @ _rot_y(-rest), c)
        ankle[:, k] += _hold_offsets(ankle[:, k], c, lambda v: np.r_[v[:, :2].mean(axis=0), a_g1])
    return ankle, rot


def scale_to_g1(j: np.ndarray, contact: np.ndarray, fps: float, dims: G1Dims | None = None):
    """(T,22,3) human joints in the robot frame (with ``contact`` (T,2)) -> ``Targets``."""
    g = dims or g1_dims()
    floor = hu.ground_height(j)
    a_h = hu.standing_ankle_height(j, floor)
    thigh = np.mean([_bone(j, J(h), J(k)) for h, k in zip(*LEG.values(), strict=True)])
    shin = np.mean([_bone(j, J(k), a) for k, a in zip(LEG["knee"], hu.ANKLES, strict=True)])
    s_leg = (g.thigh + g.shin) / (thigh + shin)
    pelvis_rot, torso_rot = hu.body_frames(j)
    hip_mid_h = 0.5 * (j[:, hu.L_HIP] + j[:, hu.R_HIP])
    origin = hip_mid_h[0, :2]
    hip_mid = np.empty_like(hip_mid_h)
    hip_mid[:, :2] = origin + s_leg * (hip_mid_h[:, :2] - origin)
    hip_mid[:, 2] = s_leg * (hip_mid_h[:, 2] - floor - a_h) + g.ankle_height
    mid_off = g.hip_offset.mean(axis=0)
    pelvis_pos = hip_mid - pelvis_rot @ mid_off
    hips = pelvis_pos[:, None] + np.einsum("tij,kj->tki", pelvis_rot, g.hip_offset)
    legs = [
        _limb(j, hips[:, k], [J(LEG["hip"][k]), J(LEG["knee"][k]), hu.ANKLES[k], hu.TOES[k]],
              [g.thigh, g.shin, g.foot])
        for k in range(2)
    ]  # fmt: skip
    knee = np.stack([lg[0] for lg in legs], axis=1)
    ankle_raw = np.stack([lg[1] for lg in legs], axis=1)
    toe = np.stack([lg[2] for lg in legs], axis=1)
    ankle, foot_rot = _feet(ankle_raw, toe, knee, contact, g.ankle_height)
    knee = knee + 0.5 * (ankle - ankle_raw)
    torso = pelvis_pos + pelvis_rot @ g.torso_offset
    shoulders = torso[:, None] + np.einsum("tij,kj->tki", torso_rot, g.shoulder_offset)
    arms = [
        _limb(j, shoulders[:, k], [J(n[k]) for n in ARM.values()], [g.upper_arm, g.forearm])
        for k in range(2)
    ]
    return Targets(
        pelvis_pos=pelvis_pos,
        pelvis_rot=pelvis_rot,
        torso_rot=torso_rot,
        hip=hips,
        knee=knee,
        ankle=ankle,
        foot_rot=foot_rot,
        shoulder=shoulders,
        elbow=np.stack([a[0] for a in arms], axis=1),
        hand=np.stack([a[1] for a in arms], axis=1),
        contact=contact.copy(),
        fps=fps,
        scale={"leg": float(s_leg), "human_ankle_height": a_h, "floor": floor},
    )
