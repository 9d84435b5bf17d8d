"""Observations of the tracking environment, batched over environments.

Proprioception is ``policies.observation.proprio`` (the one definition the daemon uses) per
environment, kept in ``BatchHistory`` (``History``'s semantics for N environments): the student
sees all 10 steps (750 values), the teacher the last ``proprio_history``.

Teacher privileged information (62), measured at the current frame f:
  q^_f - q (23); key-body offsets p^_f - p (12 x 3) rotated into the robot's heading frame;
  pelvis linear velocity in the pelvis frame (3).
Teacher reference target (69), the reference at the next frame f + 1 (what the action aims
at): ``policies.observation.reference`` (the one definition; the daemon's explicit pipeline
builds the explicit student's condition with it too).
Critic extras (26): friction, per-joint P-gain factor (23), foot contacts (2).
"""

from __future__ import annotations

import numpy as np

from policies.observation import HISTORY_LEN, PROPRIO_DIM, proprio
from sim.geometry import quat_to_mat, rotate, rpy, yaw_mat_inv

CRITIC_EXTRA_DIM = 1 + 23 + 2


class BatchHistory:
    """``policies.observation.History`` for N environments: oldest first, and the first push
    after a reset fills the whole buffer with that step."""

    def __init__(self, num_envs: int, length: int = HISTORY_LEN, dim: int = PROPRIO_DIM):
        self.buf = np.zeros((num_envs, length, dim), dtype=np.float32)
        self.filled = np.zeros(num_envs, dtype=bool)

    def reset(self, ids: np.ndarray) -> None:
        self.filled[ids] = False

    def push(self, steps: np.ndarray, ids: np.ndarray | None = None) -> None:
        ids = np.arange(len(self.buf)) if ids is None else np.asarray(ids)
        fresh = ~self.filled[ids]
        old = ids[~fresh]
        self.buf[old, :-1] = self.buf[old, 1:]
        self.buf[old, -1] = steps[~fresh]
        new = ids[fresh]
        self.buf[new] = steps[fresh][:, None, :]
        self.filled[ids] = True

    def last(self, n: int) -> np.ndarray:
        """(N, n * dim): the newest n steps, oldest first."""
        return self.buf[:, -n:].reshape(len(self.buf), -1)

    def flat(self) -> np.ndarray:
        return self.buf.reshape(len(self.buf), -1).copy()


def proprio_batch(
    q: np.ndarray,
    dq: np.ndarray,
    last_action: np.ndarray,
    gyro: np.ndarray,
    imu_quat: np.ndarray,
    yaw_ref: np.ndarray,
) -> np.ndarray:
    """(N, 75) proprioception, one ``proprio`` call per environment."""
    return np.stack(
        [
            proprio(q[i], dq[i], last_action[i], gyro[i], imu_quat[i], float(yaw_ref[i]))
            for i in range(len(q))
        ]
    )


def privileged(
    q: np.ndarray,
    ref_q: np.ndarray,
    keybody: np.ndarray,
    ref_keybody: np.ndarray,
    root_quat: np.ndarray,
    root_lin_vel: np.ndarray,
) -> np.ndarray:
    """(N, 62) privileged information (see the module docstring)."""
    yaw = rpy(root_quat)[:, 2]
    dkb = rotate(yaw_mat_inv(yaw), ref_keybody - keybody).reshape(len(q), -1)
    v_body = np.einsum("nji,nj->ni", quat_to_mat(root_quat), root_lin_vel)
    return np.concatenate([ref_q - q, dkb, v_body], axis=1)
