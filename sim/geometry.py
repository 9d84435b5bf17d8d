"""Batched rotation helpers (w-x-y-z quaternions, numpy), used by observations and rewards.

``policies.observation.quat_to_rpy`` is the scalar definition the robot side uses; ``rpy``
here is its vectorized form (tested equal), for reference motions and metrics.
"""

from __future__ import annotations

import numpy as np


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions -> (..., 3, 3) rotation matrices (body -> world)."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def rpy(q: np.ndarray) -> np.ndarray:
    """(..., 4) -> (..., 3) roll, pitch, yaw (ZYX Euler, rad), as ``quat_to_rpy``."""
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def wrap(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def yaw_mat_inv(yaw: np.ndarray) -> np.ndarray:
    """(...,) heading angles -> (..., 3, 3) world -> heading-frame rotations."""
    c, s = np.cos(yaw), np.sin(yaw)
    r = np.zeros(np.shape(yaw) + (3, 3))
    r[..., 0, 0], r[..., 0, 1] = c, s
    r[..., 1, 0], r[..., 1, 1] = -s, c
    r[..., 2, 2] = 1.0
    return r


def rotate(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Apply (..., 3, 3) rotations to (..., [K,] 3) vectors."""
    if v.ndim == r.ndim:  # (..., K, 3) with one rotation per leading index
        return np.einsum("...ij,...kj->...ki", r, v)
    return np.einsum("...ij,...j->...i", r, v)


def quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_log(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions -> (..., 3) rotation vectors (shortest way)."""
    q = np.where(q[..., :1] < 0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    ang = 2 * np.arctan2(s, q[..., :1])
    return np.where(s > 1e-12, v * ang / np.maximum(s, 1e-12), 2 * v)


def angular_velocity_local(quat: np.ndarray, dt: float) -> np.ndarray:
    """(T, 4) orientations sampled every ``dt`` -> (T, 3) body-frame angular velocity (rad/s),
    the convention of MuJoCo's free-joint ``qvel[3:6]``; central differences inside, one-sided
    at the ends."""
    t = len(quat)
    if t < 2:
        return np.zeros((t, 3))
    # body-frame increments: q_k^-1 q_{k+1}
    inc = quat_log(quat_mul(quat_conj(quat[:-1]), quat[1:])) / dt  # (T-1, 3), at k + 1/2
    out = np.empty((t, 3))
    out[0], out[-1] = inc[0], inc[-1]
    out[1:-1] = 0.5 * (inc[:-1] + inc[1:])
    return out


def linear_velocity(pos: np.ndarray, dt: float) -> np.ndarray:
    """(T, ...) positions -> velocities by central differences (one-sided at the ends)."""
    return np.gradient(pos, dt, axis=0) if len(pos) > 1 else np.zeros_like(pos)
