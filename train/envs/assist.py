"""The guide: a virtual gantry that holds the pelvis on the reference early in training.

At the G1's gains (10 Hz joints) a PD stance is statically unstable: the two ankles give
2 x 28.5 N m/rad against the m g h of about 250 N m/rad that gravity tips the robot with, so
the robot falls within 1.3 s holding home at the nominal gains (tested), whatever pose it
tracks, and PPO learns from one-second episodes. The guide is a spring-damper wrench on the
pelvis towards the reference root's position, velocity, orientation and angular velocity,
scaled by a strength in [0, 1] that ``AssistCurriculum`` takes to 0 as the policy stops
failing. Training only: evaluation, the student and the exported policies never see it.
"""

from __future__ import annotations

import numpy as np

from sim.geometry import quat_conj, quat_log, quat_mul, quat_to_mat, rotate
from train.envs.config import AssistConfig


def guide_wrench(
    root_qpos: np.ndarray,
    root_qvel: np.ndarray,
    ref: dict[str, np.ndarray],
    cfg: AssistConfig,
    scale: float,
) -> np.ndarray:
    """(N, 6) world force and torque on the pelvis. ``root_qpos`` (N, 7) and ``root_qvel``
    (N, 6) are the free joint's (world position, w-x-y-z quaternion; world linear, body
    angular velocity); ``ref`` the reference at the same frame (``TrackingEnv.ref``)."""
    pos, quat = root_qpos[:, 0:3], root_qpos[:, 3:7]
    force = cfg.k_pos * (ref["root_pos"] - pos) + cfg.d_pos * (
        ref["root_lin_vel"] - root_qvel[:, 0:3]
    )
    r, r_ref = quat_to_mat(quat), quat_to_mat(ref["root_quat"])
    err = rotate(r, quat_log(quat_mul(quat_conj(quat), ref["root_quat"])))  # world frame
    ang_vel = rotate(r_ref, ref["root_ang_vel"]) - rotate(r, root_qvel[:, 3:6])
    torque = cfg.k_rot * err + cfg.d_rot * ang_vel
    return scale * np.concatenate([force, torque], axis=1)
