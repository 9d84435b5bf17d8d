"""The observation and action layout (DESIGN.md, "Observations and actions"): defined once,
imported by the daemon, the training environments, the networks and the artifact manifest.

Proprioception per control step, 75 values, in this order and with these scales:

    joint positions relative to home (23)   x 1.0    rad
    joint velocities                 (23)   x 0.05   rad/s
    last action                      (23)   x 1.0    (the policy's own output, unscaled)
    root angular velocity            (3)    x 0.25   rad/s, pelvis IMU frame
    roll, pitch, yaw                 (3)    x 1.0    rad; yaw relative to a reference heading

The student sees the last 10 steps, oldest first (750 values). Actions are 23 joint offsets:
``q_des = home + ACTION_SCALE * action``.

Yaw is taken relative to a reference heading (the heading when the motion started): the
latent carries no absolute heading, so an absolute yaw would only be a nuisance input.
"""

from __future__ import annotations

import math

import numpy as np

from sim.g1_facts import G1, NUM_JOINTS
from sim.geometry import (
    angular_velocity_local,
    linear_velocity,
    quat_to_mat,
    rotate,
    rpy,
    wrap,
    yaw_mat_inv,
)

CONTROL_HZ = 50.0
HISTORY_LEN = 10
ACTION_DIM = NUM_JOINTS
ACTION_SCALE = 0.25
LATENT_DIM = 64
TOKEN_HZ = 5.0  # 20 fps motion features, temporal downsampling 4
FEATURE_FPS = 20.0

# (name, size, scale) in order; the single definition of the 75-value step
PROPRIO_TERMS: tuple[tuple[str, int, float], ...] = (
    ("joint_pos_rel", NUM_JOINTS, 1.0),
    ("joint_vel", NUM_JOINTS, 0.05),
    ("last_action", NUM_JOINTS, 1.0),
    ("root_ang_vel", 3, 0.25),
    ("roll_pitch_yaw", 3, 1.0),
)
PROPRIO_DIM = sum(n for _, n, _ in PROPRIO_TERMS)
HISTORY_DIM = PROPRIO_DIM * HISTORY_LEN


def _slices() -> dict[str, slice]:
    out, i = {}, 0
    for name, n, _ in PROPRIO_TERMS:
        out[name] = slice(i, i + n)
        i += n
    return out


SLICES = _slices()
SCALES = np.concatenate([np.full(n, s) for _, n, s in PROPRIO_TERMS])

assert PROPRIO_DIM == 75 and HISTORY_DIM == 750

# Teacher-only inputs (DESIGN.md): privileged information, joint position difference to the
# reference (23) + key-body position difference (12 x 3) + root linear velocity (3); and the
# reference target, reference joint positions (23) + key-body positions (36) + root velocity
# (3) + root angular velocity (3) + roll, pitch, yaw (3) + height (1). The explicit-reference
# student baseline is conditioned on the reference target instead of the latent.
PRIVILEGED_DIM = NUM_JOINTS + 12 * 3 + 3
REFERENCE_DIM = NUM_JOINTS + 12 * 3 + 3 + 3 + 3 + 1
assert PRIVILEGED_DIM == 62 and REFERENCE_DIM == 69


def reference(
    ref_q: np.ndarray,
    ref_keybody: np.ndarray,
    ref_root_pos: np.ndarray,
    ref_root_quat: np.ndarray,
    ref_root_lin_vel: np.ndarray,
    ref_root_ang_vel: np.ndarray,
    ref_rpy: np.ndarray,
    yaw_ref: np.ndarray,
) -> np.ndarray:
    """(N, 69) reference target, batched: q^ (23); key bodies relative to the reference
    pelvis, in the reference heading frame (12 x 3); reference pelvis linear velocity, pelvis
    frame (3); reference pelvis angular velocity, pelvis frame (3); reference roll, pitch and
    yaw, yaw relative to ``yaw_ref`` (the clip's first heading, as the proprioception's yaw
    is relative to the motion start) (3); reference pelvis height (1)."""
    n = len(ref_q)
    local = rotate(yaw_mat_inv(ref_rpy[:, 2]), ref_keybody - ref_root_pos[:, None, :])
    v_body = np.einsum("nji,nj->ni", quat_to_mat(ref_root_quat), ref_root_lin_vel)
    att = np.stack([ref_rpy[:, 0], ref_rpy[:, 1], wrap(ref_rpy[:, 2] - yaw_ref)], axis=1)
    return np.concatenate(
        [ref_q, local.reshape(n, -1), v_body, ref_root_ang_vel, att, ref_root_pos[:, 2:3]],
        axis=1,
    )


def motion_reference(
    root_pos: np.ndarray,
    root_quat: np.ndarray,
    joint_pos: np.ndarray,
    keybody_pos: np.ndarray,
    fps: float = CONTROL_HZ,
) -> np.ndarray:
    """(T, 69) float32: row k is the reference target the explicit-reference student sees at
    frame k of a G1 motion, i.e. ``reference`` of frame min(k + 1, T - 1) (the next frame, as
    in the tracking environment), velocities by the environment's differences, yaw relative
    to the first frame's heading."""
    quat = root_quat / np.linalg.norm(root_quat, axis=1, keepdims=True)
    dt = 1.0 / fps
    nxt = np.minimum(np.arange(len(joint_pos)) + 1, len(joint_pos) - 1)
    att = rpy(quat)
    lin, ang = linear_velocity(root_pos, dt), angular_velocity_local(root_quat, dt)
    yaw0 = np.full(len(nxt), att[0, 2])
    return reference(joint_pos[nxt], keybody_pos[nxt], root_pos[nxt], quat[nxt], lin[nxt],
                     ang[nxt], att[nxt], yaw0).astype(np.float32)  # fmt: skip


def quat_to_rpy(q: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw (ZYX Euler, rad) of a w-x-y-z unit quaternion."""
    w, x, y, z = (float(v) for v in q)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def proprio(
    q: np.ndarray,
    dq: np.ndarray,
    last_action: np.ndarray,
    gyro: np.ndarray,
    imu_quat: np.ndarray,
    yaw_ref: float = 0.0,
    home_q: np.ndarray = G1.home_q,
) -> np.ndarray:
    """One 75-value proprioception step, scaled, as float32."""
    roll, pitch, yaw = quat_to_rpy(imu_quat)
    raw = np.concatenate(
        [
            np.asarray(q) - home_q,
            dq,
            last_action,
            gyro,
            (roll, pitch, wrap_angle(yaw - yaw_ref)),
        ]
    )
    return (raw * SCALES).astype(np.float32)


def heading(imu_quat: np.ndarray) -> float:
    return quat_to_rpy(imu_quat)[2]


class History:
    """The last ``HISTORY_LEN`` proprioception steps, oldest first, as one flat vector.

    On the first push (or after ``reset``) the buffer is filled with that step, so the
    policy never sees zeros that no real robot state would produce.
    """

    def __init__(self, length: int = HISTORY_LEN, dim: int = PROPRIO_DIM):
        self.length, self.dim = length, dim
        self._buf = np.zeros((length, dim), dtype=np.float32)
        self._filled = False

    def reset(self) -> None:
        self._filled = False

    def push(self, step: np.ndarray) -> np.ndarray:
        if not self._filled:
            self._buf[:] = step
            self._filled = True
        else:
            self._buf[:-1] = self._buf[1:]
            self._buf[-1] = step
        return self.flat()

    def flat(self) -> np.ndarray:
        return self._buf.reshape(-1).copy()


def action_to_q(action: np.ndarray, home_q: np.ndarray = G1.home_q) -> np.ndarray:
    return home_q + ACTION_SCALE * np.asarray(action, dtype=np.float64)


def q_to_action(q: np.ndarray, home_q: np.ndarray = G1.home_q) -> np.ndarray:
    return (np.asarray(q, dtype=np.float64) - home_q) / ACTION_SCALE


def layout_manifest() -> dict:
    """The layout as recorded in an artifact manifest and checked at load."""
    return {
        "proprio_terms": [{"name": n, "size": k, "scale": s} for n, k, s in PROPRIO_TERMS],
        "proprio_dim": PROPRIO_DIM,
        "history_len": HISTORY_LEN,
        "history_dim": HISTORY_DIM,
        "history_order": "oldest_first",
        "yaw": "relative_to_motion_start",
        "action_dim": ACTION_DIM,
        "action_scale": ACTION_SCALE,
        "action_meaning": "q_des = home + action_scale * action",
        "latent_dim": LATENT_DIM,
        "token_hz": TOKEN_HZ,
        "control_hz": CONTROL_HZ,
    }
