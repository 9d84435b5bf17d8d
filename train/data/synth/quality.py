"""Checks that a motion is physically plausible: planted feet don't slide, nothing goes under
the floor, bones keep their lengths, knees and elbows bend the right way and not too far."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from sim.human_features import bone_lengths
from sim.human_skeleton import BONE_LENGTHS, FOOT_LEFT, FOOT_RIGHT

FEET = (*FOOT_LEFT, *FOOT_RIGHT)  # left ankle, left toe, right ankle, right toe


@dataclass
class Quality:
    slide_cm: float  # mean horizontal foot-joint motion per contact frame (cm)
    slide_max_cm: float  # worst single contact frame (cm)
    contact_frames: int  # foot-joint frames labelled in contact
    min_height_m: float  # lowest joint over the clip (negative: under the floor)
    bone_err_m: float  # worst bone length error against the standard skeleton
    knee_max_deg: float  # largest knee flexion
    elbow_max_deg: float  # largest elbow flexion
    hyperextension_m: float  # worst backward bend of a knee (m the knee falls behind)

    def as_dict(self) -> dict:
        return asdict(self)


def foot_sliding(joints: np.ndarray, contacts: np.ndarray) -> tuple[float, float, int]:
    """Horizontal motion of foot joints over rows labelled in contact (HumanML3D alignment:
    row t is the step from frame t to t+1). Returns (mean cm, max cm, contact count)."""
    c = np.asarray(contacts)[: len(joints) - 1] > 0.5
    step = np.linalg.norm((joints[1:, FEET] - joints[:-1, FEET])[..., [0, 2]], axis=-1)[: len(c)]
    if not c.any():
        return 0.0, 0.0, 0
    moved = step[c] * 100.0
    return float(moved.mean()), float(moved.max()), int(c.sum())


def limb_angle(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Flexion at b (deg; 0 = straight) for the chain a-b-c."""
    u, v = b - a, c - b
    cos = (u * v).sum(-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def hyperextension(joints: np.ndarray) -> float:
    """How far (m) a knee falls behind its hip-ankle line, against the pelvis's forward
    direction (knees bend forward: a positive value is a knee bent backwards)."""
    across = joints[:, 1] - joints[:, 2]
    fwd = np.cross(across, joints[:, 3] - joints[:, 0])
    fwd /= np.maximum(np.linalg.norm(fwd, axis=-1, keepdims=True), 1e-9)
    worst = 0.0
    for hip, knee, ankle in ((1, 4, 7), (2, 5, 8)):
        h, k, a = joints[:, hip], joints[:, knee], joints[:, ankle]
        line = a - h
        s = ((k - h) * line).sum(-1) / np.maximum((line**2).sum(-1), 1e-9)
        off = k - (h + s[:, None] * line)
        worst = max(worst, float(np.max(-(off * fwd).sum(-1))))
    return worst


def assess(joints: np.ndarray, contacts: np.ndarray) -> Quality:
    mean, mx, count = foot_sliding(joints, contacts)
    bones = bone_lengths(joints)[:, 1:] - BONE_LENGTHS[1:]
    knees = max(
        limb_angle(joints[:, h], joints[:, k], joints[:, a]).max()
        for h, k, a in ((1, 4, 7), (2, 5, 8))
    )
    elbows = max(
        limb_angle(joints[:, s], joints[:, e], joints[:, w]).max()
        for s, e, w in ((16, 18, 20), (17, 19, 21))
    )
    return Quality(
        mean,
        mx,
        count,
        float(joints[..., 1].min()),
        float(np.abs(bones).max()),
        float(knees),
        float(elbows),
        hyperextension(joints),
    )
