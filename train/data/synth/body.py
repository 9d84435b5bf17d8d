"""The body model rgd-synth poses: HumanML3D's 22-joint skeleton with the dataset's bone lengths.

A pose is the pelvis frame (position, rotation), local rotations of the spine, neck and collars
(forward kinematics), and four limb targets solved by two-bone inverse kinematics: each wrist
relative to its shoulder in the chest frame, each toe in the world with the foot's yaw and
pitch. Bone lengths hold exactly by construction; knees and elbows bend toward a pole
direction, so they never hyper-extend or bend backwards. Coordinates: metres, Y up, the body
faces +Z, its left is +X (HumanML3D's convention).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.human_skeleton import BONE_LENGTHS, NUM_JOINTS

# rest bone directions (not HumanML3D's RAW_OFFSETS, which are only IK references): a natural
# upright trunk with a slight S-curve; limbs are placed by IK, so their rest directions don't matter
_REST_DIRS = {
    1: (0.58, -0.80, -0.15),
    2: (-0.58, -0.80, -0.15),
    3: (0.0, 0.956, -0.293),
    6: (0.0, 1.0, 0.08),
    9: (0.0, 1.0, 0.1),
    12: (0.0, 0.96, 0.1),
    15: (0.0, 0.87, 0.49),
    13: (0.45, 0.88, -0.05),
    14: (-0.45, 0.88, -0.05),
    16: (0.95, 0.15, -0.1),
    17: (-0.95, 0.15, -0.1),
}


def _rest_offsets() -> np.ndarray:
    off = np.zeros((NUM_JOINTS, 3))
    for j, d in _REST_DIRS.items():
        v = np.asarray(d, dtype=np.float64)
        off[j] = v / np.linalg.norm(v) * BONE_LENGTHS[j]
    return off


OFFSETS = _rest_offsets()
SIDES = {"left": 1.0, "right": -1.0}
THIGH = {"left": BONE_LENGTHS[4], "right": BONE_LENGTHS[5]}
SHIN = {"left": BONE_LENGTHS[7], "right": BONE_LENGTHS[8]}
FOOT = {"left": BONE_LENGTHS[10], "right": BONE_LENGTHS[11]}
UPPER_ARM = {"left": BONE_LENGTHS[18], "right": BONE_LENGTHS[19]}
FOREARM = {"left": BONE_LENGTHS[20], "right": BONE_LENGTHS[21]}
LEG = {s: THIGH[s] + SHIN[s] for s in SIDES}
ARM = {s: UPPER_ARM[s] + FOREARM[s] for s in SIDES}
ANKLE_HEIGHT = (
    0.05  # m above the toe joint when the foot is flat (as in HumanML3D's standing frames)
)
FLAT_PITCH = {s: float(np.arcsin(ANKLE_HEIGHT / FOOT[s])) for s in SIDES}
LEG_IDS = {"left": (1, 4, 7, 10), "right": (2, 5, 8, 11)}  # hip, knee, ankle, toe
ARM_IDS = {"left": (13, 16, 18, 20), "right": (14, 17, 19, 21)}  # collar, shoulder, elbow, wrist
# shoulder joint in the chest (spine3) frame, collars at rest
SHOULDER_IN_CHEST = {"left": OFFSETS[13] + OFFSETS[16], "right": OFFSETS[14] + OFFSETS[17]}


# --------------------------------------------------------------------------- rotations


def rot_x(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack([o, z, z, z, c, -s, z, s, c], -1).reshape(a.shape + (3, 3))


def rot_y(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack([c, z, s, z, o, z, -s, z, c], -1).reshape(a.shape + (3, 3))


def rot_z(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack([c, -s, z, s, c, z, z, z, o], -1).reshape(a.shape + (3, 3))


def trunk_rot(bend: np.ndarray, lean: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """Body-frame rotation: ``bend`` forward (rad, +: chest goes forward/down), ``lean`` to
    the left (+: top goes toward +X), ``twist`` to the left (+: front turns toward +X)."""
    return rot_y(twist) @ rot_z(-np.asarray(lean)) @ rot_x(bend)


def mv(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Batched matrix @ vector."""
    return np.einsum("...ij,...j->...i", r, v)


def heading_dir(yaw: np.ndarray) -> np.ndarray:
    """Unit horizontal direction of a yaw angle (0: +Z, +pi/2: +X, i.e. turning left)."""
    yaw = np.asarray(yaw, dtype=np.float64)
    return np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], -1)


def left_dir(yaw: np.ndarray) -> np.ndarray:
    """The body's left (+X at yaw 0) for a heading ``yaw``."""
    yaw = np.asarray(yaw, dtype=np.float64)
    return np.stack([np.cos(yaw), np.zeros_like(yaw), -np.sin(yaw)], -1)


# --------------------------------------------------------------------------- two-bone IK


def two_bone_ik(
    root: np.ndarray, target: np.ndarray, l1: float, l2: float, pole: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Middle and end joint for a two-bone limb from ``root`` toward ``target``.

    The limb bends toward ``pole`` (a direction). Targets out of reach are clamped to 0.999 of
    the full length (the end then falls short, which ``assemble`` reports). Returns
    (middle, end, shortfall in m).
    """
    d = target - root
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    u = d / np.maximum(dist, 1e-9)
    lo, hi = abs(l1 - l2) + 1e-4, (l1 + l2) * 0.999
    r = np.clip(dist, lo, hi)
    cos_a = np.clip((l1**2 + r**2 - l2**2) / (2 * l1 * r), -1.0, 1.0)
    p = pole - (pole * u).sum(-1, keepdims=True) * u
    pn = np.linalg.norm(p, axis=-1, keepdims=True)
    alt = np.cross(u, np.array([1.0, 0.0, 0.0]))
    p = np.where(
        pn > 1e-6,
        p / np.maximum(pn, 1e-9),
        alt / np.maximum(np.linalg.norm(alt, axis=-1, keepdims=True), 1e-9),
    )
    mid = root + l1 * (cos_a * u + np.sqrt(1 - cos_a**2) * p)
    end = root + r * u
    return mid, end, (dist - r)[..., 0]


# --------------------------------------------------------------------------- a pose track


@dataclass
class Limb:
    """Per-frame target of one limb.

    Arms: ``target`` is the wrist relative to the shoulder joint, in the chest frame, and
    ``pole`` the elbow's bend direction in the chest frame. Legs: ``target`` is the toe in the
    world, ``yaw``/``pitch`` the foot's heading and toe-down angle, ``pole`` the knee's bend
    direction in the world; ``planted`` (T, 2) marks frames where the ankle / toe are on the
    ground and still (the contact labels).
    """

    target: np.ndarray
    pole: np.ndarray
    yaw: np.ndarray | None = None
    pitch: np.ndarray | None = None
    planted: np.ndarray | None = None


@dataclass
class Track:
    """Everything that poses the body over T frames (20 fps)."""

    pelvis_pos: np.ndarray  # (T, 3) world
    pelvis_rot: np.ndarray  # (T, 3, 3) world
    spine: np.ndarray  # (T, 3, 3, 3) local rotations of spine1, spine2, spine3
    neck: np.ndarray  # (T, 3, 3) local rotation of the neck (carries the head)
    arms: dict[str, Limb]
    legs: dict[str, Limb]

    @property
    def frames(self) -> int:
        return len(self.pelvis_pos)


def foot_vector(side: str, yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Ankle -> toe vector of a foot with heading ``yaw`` and toe-down ``pitch``."""
    h = heading_dir(yaw)
    v = np.cos(pitch)[..., None] * h
    v[..., 1] = -np.sin(pitch)
    return v * FOOT[side]


def assemble(track: Track) -> tuple[np.ndarray, float]:
    """Forward + inverse kinematics: the track -> (T, 22, 3) joints, worst IK shortfall (m)."""
    t = track.frames
    j = np.zeros((t, NUM_JOINTS, 3))
    rp = track.pelvis_rot
    j[:, 0] = track.pelvis_pos
    for k in (1, 2, 3):
        j[:, k] = j[:, 0] + mv(rp, np.broadcast_to(OFFSETS[k], (t, 3)))
    r3 = rp @ track.spine[:, 0]
    j[:, 6] = j[:, 3] + mv(r3, np.broadcast_to(OFFSETS[6], (t, 3)))
    r6 = r3 @ track.spine[:, 1]
    j[:, 9] = j[:, 6] + mv(r6, np.broadcast_to(OFFSETS[9], (t, 3)))
    chest = r6 @ track.spine[:, 2]
    for k in (12, 13, 14):
        j[:, k] = j[:, 9] + mv(chest, np.broadcast_to(OFFSETS[k], (t, 3)))
    j[:, 15] = j[:, 12] + mv(chest @ track.neck, np.broadcast_to(OFFSETS[15], (t, 3)))
    short = 0.0
    for side, (collar, sh, el, wr) in ARM_IDS.items():
        j[:, sh] = j[:, collar] + mv(chest, np.broadcast_to(OFFSETS[sh], (t, 3)))
        arm = track.arms[side]
        goal = j[:, sh] + mv(chest, arm.target)
        mid, end, s = two_bone_ik(
            j[:, sh], goal, UPPER_ARM[side], FOREARM[side], mv(chest, arm.pole)
        )
        j[:, el], j[:, wr] = mid, end
        short = max(short, float(s.max()))
    for side, (hip, knee, ankle, toe) in LEG_IDS.items():
        leg = track.legs[side]
        ankle_goal = leg.target - foot_vector(side, leg.yaw, leg.pitch)
        mid, end, s = two_bone_ik(j[:, hip], ankle_goal, THIGH[side], SHIN[side], leg.pole)
        j[:, knee], j[:, ankle] = mid, end
        j[:, toe] = end + foot_vector(side, leg.yaw, leg.pitch)
        short = max(short, float(s.max()))
    return j, short


def hip_positions(pelvis_pos: np.ndarray, pelvis_rot: np.ndarray) -> dict[str, np.ndarray]:
    """World hip joints for a pelvis track (to keep planted feet within reach)."""
    t = len(pelvis_pos)
    return {
        s: pelvis_pos + mv(pelvis_rot, np.broadcast_to(OFFSETS[LEG_IDS[s][0]], (t, 3)))
        for s in SIDES
    }
