"""HumanML3D's 22-joint skeleton (SMPL body joints): names, kinematic chain and conventions.

HumanML3D coordinates: metres, Y up, the motion starts facing +Z, SMPL "left" joints at +X.
Features are at 20 fps. These constants follow the HumanML3D repository (MIT licence).
"""

from __future__ import annotations

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist",
)  # fmt: skip
NUM_JOINTS = 22
FPS = 20.0

# chains from the root outwards: right leg, left leg, spine/head, right arm, left arm
KINEMATIC_CHAIN: tuple[tuple[int, ...], ...] = (
    (0, 2, 5, 8, 11),
    (0, 1, 4, 7, 10),
    (0, 3, 6, 9, 12, 15),
    (9, 14, 17, 19, 21),
    (9, 13, 16, 18, 20),
)

# unit bone directions of the rest pose, per joint (from its parent)
RAW_OFFSETS = np.array(
    [
        [0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, -1, 0], [0, 1, 0],
        [0, -1, 0], [0, -1, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1], [0, 1, 0], [1, 0, 0],
        [-1, 0, 0], [0, 0, 1], [0, -1, 0], [0, -1, 0], [0, -1, 0], [0, -1, 0], [0, -1, 0],
        [0, -1, 0],
    ],
    dtype=np.float64,
)  # fmt: skip


def _parents() -> tuple[int, ...]:
    parents = [-1] * NUM_JOINTS
    for chain in KINEMATIC_CHAIN:
        for a, b in zip(chain[:-1], chain[1:], strict=True):
            parents[b] = a
    return tuple(parents)


PARENTS: tuple[int, ...] = _parents()

# feet (ankle, toe) for contact detection; hips and shoulders to find the facing direction
FOOT_RIGHT = (8, 11)
FOOT_LEFT = (7, 10)
FACE_JOINTS = (2, 1, 17, 16)  # right hip, left hip, right shoulder, left shoulder
LEG_LENGTH_JOINTS = (5, 8)  # a shin, used to scale skeletons

# left <-> right joint pairs, for mirroring
MIRROR: tuple[int, ...] = tuple(
    JOINT_NAMES.index(n.replace("left_", "#").replace("right_", "left_").replace("#", "right_"))
    for n in JOINT_NAMES
)

# Bone lengths (m) of HumanML3D's standard skeleton, per joint (to its parent; 0 for the root):
# every HumanML3D motion is re-posed onto these, so they are read off any real clip (here
# ``new_joints/012314.npy`` of the dataset; a test checks them against it).
BONE_LENGTHS = np.array(
    [
        0.0, 0.103074, 0.109883, 0.131568, 0.393623, 0.390188, 0.143190, 0.432433, 0.425643,
        0.057365, 0.143382, 0.149419, 0.219360, 0.137487, 0.143383, 0.103039, 0.131614,
        0.122984, 0.256840, 0.263092, 0.266012, 0.269876,
    ],
    dtype=np.float64,
)  # fmt: skip
