"""HumanML3D's 263-value motion features <-> 22-joint positions.

Layout of one feature row (frame t, 20 fps), as HumanML3D's ``motion_representation``:

====================  =======  ======================================================
group                 slice    meaning
====================  =======  ======================================================
root_rot_vel          0        half-angle yaw velocity of the root (rad/frame, /2)
root_lin_vel          1:3      root x/z displacement to the next frame, root frame (m)
root_y                3        root height (m)
ric                   4:67     21 joints relative to the root, heading removed (m)
rot                   67:193   21 joint rotations, 6D (first two matrix columns)
local_vel             193:259  22 joint displacements to the next frame, heading removed
foot_contact          259:263  left ankle, left toe, right ankle, right toe (0/1)
====================  =======  ======================================================

A motion of T joint frames gives T-1 feature rows (velocities need the next frame), and
``features_to_joints`` gives back one joint frame per feature row, the way HumanML3D's
``new_joints`` were made. The rotations come from HumanML3D's swing-only inverse kinematics
on the ``RAW_OFFSETS`` directions, quirks included (the first frame's root rotation is the
identity; the chain to the arms starts from the root rotation; its facing vector mixes the
hips and shoulders with HumanML3D's index order), so recomputed features match real data.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from sim.human_skeleton import (
    BONE_LENGTHS,
    FOOT_LEFT,
    FOOT_RIGHT,
    KINEMATIC_CHAIN,
    LEG_LENGTH_JOINTS,
    NUM_JOINTS,
    PARENTS,
    RAW_OFFSETS,
)

FEATURE_DIM = 4 + (NUM_JOINTS - 1) * 9 + NUM_JOINTS * 3 + 4  # 263
FEATURE_GROUPS: dict[str, slice] = {
    "root_rot_vel": slice(0, 1),
    "root_lin_vel": slice(1, 3),
    "root_y": slice(3, 4),
    "ric": slice(4, 4 + 63),
    "rot": slice(67, 67 + 126),
    "local_vel": slice(193, 193 + 66),
    "foot_contact": slice(259, 263),
}
FEET_THRESHOLD = (
    0.002  # HumanML3D: squared displacement (m^2 per frame) below which a foot joint rests
)
SMOOTH_SIGMA = (
    20.0  # frames; HumanML3D smooths the facing direction before taking the root rotation
)
_FACE_PROCESS = (2, 1, 17, 16)  # r_hip, l_hip, r_shoulder, l_shoulder: the initial facing
_FACE_IK = (1, 2, 17, 16)  # what HumanML3D's IK uses as (r_hip, l_hip, r_sh, l_sh), verbatim order


# ---------------------------------------------------------------- quaternions (w, x, y, z)


def qmul(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Hamilton product q*r (apply r first, then q)."""
    w1, x1, y1, z1 = np.moveaxis(q, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(r, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def qinv(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def qrot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v by unit quaternions q (broadcasting over leading axes)."""
    u = q[..., 1:]
    uv = np.cross(u, v)
    return v + 2.0 * (q[..., :1] * uv + np.cross(u, uv))


def qbetween(v0: np.ndarray, v1: np.ndarray) -> np.ndarray:
    """The shortest-arc rotation taking direction v0 to v1 (HumanML3D's ``qbetween``)."""
    v = np.cross(v0, v1)
    w = np.sqrt((v0**2).sum(-1, keepdims=True) * (v1**2).sum(-1, keepdims=True))
    w = w + (v0 * v1).sum(-1, keepdims=True)
    q = np.concatenate([w, v], axis=-1)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    # opposite vectors: any half turn about an axis orthogonal to v0; use the vertical one
    bad = n[..., 0] < 1e-9
    if np.any(bad):
        q = q.copy()
        q[bad] = np.array([0.0, 0.0, 1.0, 0.0])
        n = np.linalg.norm(q, axis=-1, keepdims=True)
    return q / n


def continuous(q: np.ndarray) -> np.ndarray:
    """Flip signs along time so consecutive quaternions lie in the same hemisphere.

    HumanML3D's shortest-arc root rotation flips sign when the heading passes 180 degrees, and
    its yaw velocity (the arcsine of one component of q[t] * q[t-1]^-1) then has the wrong
    sign for that frame, twisting the rest of the recovered clip. Same rotations, continuous
    signs: identical features wherever HumanML3D was right, the correct velocity where not.
    """
    q = q.copy()
    flip = np.cumsum((q[1:] * q[:-1]).sum(-1) < 0) % 2 == 1
    q[1:][flip] *= -1
    return q


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) -> rotation matrices (..., 3, 3)."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    ).reshape(q.shape[:-1] + (3, 3))  # fmt: skip


def quat_to_cont6d(q: np.ndarray) -> np.ndarray:
    """6D rotation: the first two columns of the rotation matrix (HumanML3D's choice)."""
    m = quat_to_matrix(q)
    return np.concatenate([m[..., 0], m[..., 1]], axis=-1)


def yaw_quat(angle: np.ndarray) -> np.ndarray:
    """Rotation about +Y by ``angle`` (rad)."""
    a = np.asarray(angle, dtype=np.float64)
    z = np.zeros_like(a)
    return np.stack([np.cos(a / 2), z, np.sin(a / 2), z], axis=-1)


# --------------------------------------------------------------------------- skeleton


def target_offsets() -> np.ndarray:
    """HumanML3D's standard skeleton: unit rest directions times the dataset's bone lengths."""
    return RAW_OFFSETS * BONE_LENGTHS[:, None]


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    """(T, 22, 3) -> (T, 22) distance of each joint to its parent (0 for the root)."""
    parents = np.array([max(p, 0) for p in PARENTS])
    return np.linalg.norm(joints - joints[:, parents], axis=-1)


def _facing_forward(joints: np.ndarray, face: tuple[int, int, int, int]) -> np.ndarray:
    r_hip, l_hip, r_sh, l_sh = face
    across = (joints[:, r_hip] - joints[:, l_hip]) + (joints[:, r_sh] - joints[:, l_sh])
    across = across / np.linalg.norm(across, axis=-1, keepdims=True)
    return np.cross(np.array([0.0, 1.0, 0.0]), across)


def swing_ik(joints: np.ndarray, smooth_forward: bool = False) -> np.ndarray:
    """HumanML3D's inverse kinematics: (T, 22, 3) positions -> (T, 22, 4) local rotations.

    The root rotation turns the (optionally smoothed) facing direction to +Z, and is the
    identity on the first frame; every other joint gets the shortest-arc rotation that takes
    its rest direction to its bone, relative to the accumulated rotation along its chain.
    """
    forward = _facing_forward(joints, _FACE_IK)
    if smooth_forward:
        forward = gaussian_filter1d(forward, SMOOTH_SIGMA, axis=0, mode="nearest")
    forward = forward / np.linalg.norm(forward, axis=-1, keepdims=True)
    root_quat = qbetween(forward, np.broadcast_to([0.0, 0.0, 1.0], forward.shape))
    root_quat[0] = [1.0, 0.0, 0.0, 0.0]
    quat = np.zeros(joints.shape[:-1] + (4,))
    quat[:, 0] = root_quat
    for chain in KINEMATIC_CHAIN:
        r = root_quat
        for a, b in zip(chain[:-1], chain[1:], strict=True):
            u = np.broadcast_to(RAW_OFFSETS[b], (len(joints), 3))
            v = joints[:, b] - joints[:, a]
            v = v / np.linalg.norm(v, axis=-1, keepdims=True)
            r_loc = qmul(qinv(r), qbetween(u, v))
            quat[:, b] = r_loc
            r = qmul(r, r_loc)
    return quat


def forward_kinematics(quat: np.ndarray, root_pos: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(T, 22, 4) rotations along the chains + (T, 3) root -> (T, 22, 3) positions."""
    out = np.zeros(quat.shape[:-1] + (3,))
    out[:, 0] = root_pos
    for chain in KINEMATIC_CHAIN:
        r = quat[:, 0]
        for a, b in zip(chain[:-1], chain[1:], strict=True):
            r = qmul(r, quat[:, b])
            out[:, b] = qrot(r, np.broadcast_to(offsets[b], root_pos.shape)) + out[:, a]
    return out


def uniform_skeleton(joints: np.ndarray, offsets: np.ndarray | None = None) -> np.ndarray:
    """Re-pose the motion on the standard skeleton: same bone directions, standard lengths,
    root path scaled by the ratio of shin+ankle lengths (HumanML3D's ``uniform_skeleton``)."""
    tgt = target_offsets() if offsets is None else offsets
    src_len = bone_lengths(joints[:1])[0]
    a, b = LEG_LENGTH_JOINTS[0], LEG_LENGTH_JOINTS[1]
    src_leg = np.abs(RAW_OFFSETS[a] * src_len[a]).max() + np.abs(RAW_OFFSETS[b] * src_len[b]).max()
    tgt_leg = np.abs(tgt[a]).max() + np.abs(tgt[b]).max()
    quat = swing_ik(joints, smooth_forward=False)
    return forward_kinematics(quat, joints[:, 0] * (tgt_leg / src_leg), tgt)


# --------------------------------------------------------------------------- joints -> features


def place_on_ground(joints: np.ndarray) -> np.ndarray:
    """Floor at the lowest joint of the clip, root at the x/z origin on the first frame, and
    the first frame facing +Z (from hips and shoulders), as HumanML3D does."""
    j = joints.copy()
    j[..., 1] -= j[..., 1].min()
    j = j - j[0, 0] * np.array([1.0, 0.0, 1.0])
    fwd = _facing_forward(j[:1], _FACE_PROCESS)[0]
    fwd = fwd / np.linalg.norm(fwd)
    q = qbetween(fwd[None], np.array([[0.0, 0.0, 1.0]]))[0]
    return qrot(np.broadcast_to(q, j.shape[:-1] + (4,)), j)


def foot_contacts(joints: np.ndarray, threshold: float = FEET_THRESHOLD) -> np.ndarray:
    """HumanML3D's contact rule: a foot joint rests when its squared displacement to the
    next frame is below ``threshold``. (T, 22, 3) -> (T-1, 4) left ankle/toe, right ankle/toe."""
    feet = list(FOOT_LEFT) + list(FOOT_RIGHT)
    d2 = ((joints[1:, feet] - joints[:-1, feet]) ** 2).sum(-1)
    return (d2 < threshold).astype(np.float32)


def joints_to_features(
    joints: np.ndarray,
    contacts: np.ndarray | None = None,
    *,
    uniform: bool = True,
    ground: bool = True,
    feet_threshold: float = FEET_THRESHOLD,
) -> np.ndarray:
    """(T, 22, 3) positions at 20 fps (metres, Y up) -> (T-1, 263) HumanML3D features.

    ``uniform`` re-poses onto the standard skeleton and ``ground`` puts the clip on the floor
    facing +Z (both as HumanML3D's processing does). ``contacts`` (T-1, 4), when the source
    knows them (rgd-synth does), replace HumanML3D's velocity rule.
    """
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (NUM_JOINTS, 3) or len(joints) < 2:
        raise ValueError(f"joints must be (T>=2, {NUM_JOINTS}, 3), got {joints.shape}")
    if uniform:
        joints = uniform_skeleton(joints)
    if ground:
        joints = place_on_ground(joints)
    feet = foot_contacts(joints, feet_threshold) if contacts is None else np.asarray(contacts)
    if feet.shape != (len(joints) - 1, 4):
        raise ValueError(f"contacts must be ({len(joints) - 1}, 4), got {feet.shape}")

    quat = swing_ik(joints, smooth_forward=True)
    r_rot = continuous(quat[:, 0])
    root_vel = qrot(r_rot[1:], joints[1:, 0] - joints[:-1, 0])
    r_vel = qmul(r_rot[1:], qinv(r_rot[:-1]))

    local = joints.copy()
    local[..., 0] -= local[:, :1, 0]
    local[..., 2] -= local[:, :1, 2]
    local = qrot(np.repeat(r_rot[:, None], NUM_JOINTS, axis=1), local)
    vel = qrot(np.repeat(r_rot[:-1, None], NUM_JOINTS, axis=1), joints[1:] - joints[:-1])

    n = len(joints) - 1
    return np.concatenate(
        [
            np.arcsin(np.clip(r_vel[:, 2:3], -1.0, 1.0)),
            root_vel[:, [0, 2]],
            local[:-1, 0, 1:2],
            local[:-1, 1:].reshape(n, -1),
            quat_to_cont6d(quat[:-1, 1:]).reshape(n, -1),
            vel.reshape(n, -1),
            feet,
        ],
        axis=-1,
    ).astype(np.float32)


# --------------------------------------------------------------------------- features -> joints


def recover_root(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the root: (T, D) features -> (T, 4) yaw quaternions, (T, 3) root positions."""
    f = np.asarray(features, dtype=np.float64)
    ang = np.zeros(len(f))
    ang[1:] = np.cumsum(f[:-1, 0])
    r_quat = np.zeros((len(f), 4))
    r_quat[:, 0] = np.cos(ang)
    r_quat[:, 2] = np.sin(ang)
    step = np.zeros((len(f), 3))
    step[1:, [0, 2]] = f[:-1, 1:3]
    pos = np.cumsum(qrot(qinv(r_quat), step), axis=0)
    pos[:, 1] = f[:, 3]
    return r_quat, pos


def features_to_joints(features: np.ndarray, with_next: bool = False) -> np.ndarray:
    """(T, 263) features -> (T, 22, 3) positions: root integration plus the stored
    root-relative joints (HumanML3D's ``recover_from_ric``).

    ``with_next`` appends the frame after the last row, rebuilt from that row's joint
    velocities: T+1 frames, exactly what ``joints_to_features`` needs to give the T rows back
    (without it, the last frame is missing and HumanML3D's facing smoothing, 80 frames wide,
    sees a slightly different clip end).
    """
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2 or f.shape[1] < 4 + (NUM_JOINTS - 1) * 3:
        raise ValueError(f"features must be (T, {FEATURE_DIM}), got {f.shape}")
    r_quat, r_pos = recover_root(f)
    ric = f[:, FEATURE_GROUPS["ric"]].reshape(len(f), NUM_JOINTS - 1, 3)
    ric = qrot(np.repeat(qinv(r_quat)[:, None], NUM_JOINTS - 1, axis=1), ric)
    ric[..., 0] += r_pos[:, None, 0]
    ric[..., 2] += r_pos[:, None, 2]
    joints = np.concatenate([r_pos[:, None], ric], axis=1)
    if with_next:
        if f.shape[1] < FEATURE_DIM:
            raise ValueError("with_next needs the joint velocities of the full 263 layout")
        vel = f[-1, FEATURE_GROUPS["local_vel"]].reshape(NUM_JOINTS, 3)
        step = qrot(np.broadcast_to(qinv(r_quat[-1]), (NUM_JOINTS, 4)), vel)
        joints = np.concatenate([joints, (joints[-1] + step)[None]], axis=0)
    return joints.astype(np.float32)


def mirror_joints(joints: np.ndarray) -> np.ndarray:
    """Mirror a motion left <-> right (x -> -x and swap the paired joints)."""
    from sim.human_skeleton import MIRROR

    out = np.asarray(joints)[:, list(MIRROR)].copy()
    out[..., 0] *= -1.0
    return out
