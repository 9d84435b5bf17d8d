"""The reward table of DESIGN.md, one function per term, vectorized over environments.

Every term is a pure function of ``RewardInputs`` (measured state, reference state, actions)
and returns one value per environment, *before* its weight; the environment reports each term
separately and pays ``dt * sum_k weight_k * term_k``. Notation: ``x`` measured, ``x^`` the
reference at the same frame, ``K(e, s) = exp(-e / s^2)``.

Tracking (positive weights, each in [0, 1]):
  root_vel       K(|v - v^|^2, sigma_root_vel)              v: pelvis linear velocity, world
  root_vel_dir   K(|u(v) - u(v^)|^2, sigma_vel_dir)         u(v) = v_xy / max(|v_xy|, v0):
                  the planar direction, fading to zero below the speed floor v0 (standing
                  clips then score 1 for standing still)
  root_ang_vel   K(|w - w^|^2, sigma_ang_vel)               w: pelvis frame
  keypoint_pos   K(mean_k |p_k - p^_k|^2, sigma_keypoint)   12 key bodies, world (or with
                  p^ from ``anchor_aligned``: ``RewardConfig.body_frame``)
  feet_pos       K(mean_f |p_f - p^_f|^2, sigma_feet)       the two ankle-roll links, as above
  pelvis_over_feet  K(mean_f |d_f - d^_f|^2, sigma_pelvis_feet)   d_f = (pelvis - foot_f)_xy:
                  where the weight sits between the feet, against the reference's; blind to
                  a drift of the whole body, so a weight shift of a few cm is paid for
                  (off by default, weight 0)
  joint_pos      K(mean_j (q_j - q^_j)^2, sigma_joint_pos)
  joint_vel      K(mean_j (dq_j - dq^_j)^2, sigma_joint_vel)
  feet_air_time  g * sum_f (t_air_f - air_time_target) * touchdown_f   (legged_gym), gated
                  by g = 1 when the reference moves (|v^_xy| > air_gate_speed) or has a foot
                  in the air, so standing clips are not paid for stepping
  feet_contact   g * mean_f [c_f == c^_f]   each foot's contact (force above the sim's
                  threshold) against the reference's, gated like feet_air_time: the signal
                  to lift a foot when the reference does (off by default, weight 0)
Penalties and regularization (negative weights, each >= 0):
  joint_limits   sum_j max(0, q_j - hi_j) + max(0, lo_j - q_j)   soft range: soft_limit x
                  the joint range about its middle [rad]
  torque_limits  sum_j max(0, |tau_j| / tau_max_j - soft_torque)  [share of effort limit]
  termination    1 if the episode ended early (not at the clip's end)
  dof_acc        sum_j ((dq_j - dq_prev_j) / dt)^2   [rad^2/s^4]
  dof_error      sum_j (q_j - home_j)^2
  action_rate    sum_j (a_j - a_prev_j)^2            a: the policy's raw output
  feet_contact_force  sum_f max(0, |F_f| - max_foot_force)   [N]
  stumble        1 if any foot has |F_xy| > stumble_ratio * |F_z|
  waist_error    (q_waist - q^_waist)^2
  ankle_action   sum over the 4 ankle joints of a_j^2
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.g1_facts import G1, JOINT_ORDER
from sim.geometry import rotate, rpy, yaw_mat_inv
from train.envs.config import REWARD_TERMS, RewardConfig

FEET = (2, 5)  # indices of the ankle-roll links in KEY_BODIES
WAIST = (JOINT_ORDER.index("waist_yaw_joint"),)
ANKLES = tuple(i for i, n in enumerate(JOINT_ORDER) if "ankle" in n)


@dataclass
class RewardInputs:
    """What the reward terms read, stacked over N environments."""

    root_lin_vel: np.ndarray  # (N, 3) world
    ref_root_lin_vel: np.ndarray
    root_ang_vel: np.ndarray  # (N, 3) pelvis frame
    ref_root_ang_vel: np.ndarray
    root_pos: np.ndarray  # (N, 3) pelvis, world
    ref_root_pos: np.ndarray
    keybody_pos: np.ndarray  # (N, 12, 3) world
    ref_keybody_pos: np.ndarray
    q: np.ndarray  # (N, 23)
    dq: np.ndarray
    dq_prev: np.ndarray
    ref_q: np.ndarray
    ref_dq: np.ndarray
    tau: np.ndarray  # (N, 23) actuator force
    action: np.ndarray  # (N, 23) raw policy output
    action_prev: np.ndarray
    foot_force: np.ndarray  # (N, 2, 3) world
    air_time: np.ndarray  # (N, 2) seconds in the air before this step's touchdown
    touchdown: np.ndarray  # (N, 2) bool: first contact this step
    ref_foot_contact: np.ndarray  # (N, 2) bool
    foot_contact: np.ndarray  # (N, 2) bool, measured
    terminated: np.ndarray  # (N,) bool, early termination (not time-out)
    dt: float = 0.02


def anchor_point(ref_root_pos: np.ndarray, root_pos: np.ndarray) -> np.ndarray:
    """(N, 3) where the anchor frame puts the reference pelvis: the robot pelvis's x, y at
    the reference's height."""
    return np.concatenate([root_pos[:, :2], ref_root_pos[:, 2:3]], axis=1)


def anchor_aligned(
    ref_body: np.ndarray,
    ref_root_pos: np.ndarray,
    ref_root_quat: np.ndarray,
    root_pos: np.ndarray,
    root_quat: np.ndarray,
) -> np.ndarray:
    """(N, K, 3) reference body positions carried onto the robot's pelvis: turned by the
    heading difference about the reference pelvis, then moved to the robot pelvis's x, y (the
    reference's height kept, so sinking and jumping still count)."""
    d_yaw = rpy(root_quat)[:, 2] - rpy(ref_root_quat)[:, 2]
    anchor = anchor_point(ref_root_pos, root_pos)
    return rotate(yaw_mat_inv(-d_yaw), ref_body - ref_root_pos[:, None]) + anchor[:, None]


def _k(err: np.ndarray, sigma: float) -> np.ndarray:
    return np.exp(-err / (sigma * sigma))


def _direction(v: np.ndarray, floor: float) -> np.ndarray:
    xy = v[:, :2]
    n = np.linalg.norm(xy, axis=1, keepdims=True)
    return xy / np.maximum(n, floor)


def root_vel(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    return _k(((x.root_lin_vel - x.ref_root_lin_vel) ** 2).sum(1), c.sigma_root_vel)


def root_vel_dir(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    du = _direction(x.root_lin_vel, c.dir_min_speed) - _direction(
        x.ref_root_lin_vel, c.dir_min_speed
    )
    return _k((du**2).sum(1), c.sigma_vel_dir)


def root_ang_vel(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    return _k(((x.root_ang_vel - x.ref_root_ang_vel) ** 2).sum(1), c.sigma_ang_vel)


def keypoint_pos(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    e = ((x.keybody_pos - x.ref_keybody_pos) ** 2).sum(-1).mean(1)
    return _k(e, c.sigma_keypoint)


def feet_pos(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    f = list(FEET)
    e = ((x.keybody_pos[:, f] - x.ref_keybody_pos[:, f]) ** 2).sum(-1).mean(1)
    return _k(e, c.sigma_feet)


def pelvis_over_feet(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    f = list(FEET)
    d = x.root_pos[:, None, :2] - x.keybody_pos[:, f, :2]
    d_ref = x.ref_root_pos[:, None, :2] - x.ref_keybody_pos[:, f, :2]
    return _k(((d - d_ref) ** 2).sum(-1).mean(1), c.sigma_pelvis_feet)


def joint_pos(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    return _k(((x.q - x.ref_q) ** 2).mean(1), c.sigma_joint_pos)


def joint_vel(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    return _k(((x.dq - x.ref_dq) ** 2).mean(1), c.sigma_joint_vel)


def _soft_range(share: float) -> tuple[np.ndarray, np.ndarray]:
    mid, half = 0.5 * (G1.q_lower + G1.q_upper), 0.5 * (G1.q_upper - G1.q_lower)
    return mid - share * half, mid + share * half


def joint_limits(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    lo, hi = _soft_range(c.soft_limit)
    return (np.maximum(0.0, x.q - hi) + np.maximum(0.0, lo - x.q)).sum(1)


def torque_limits(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    return np.maximum(0.0, np.abs(x.tau) / G1.effort_limit - c.soft_torque).sum(1)


def termination(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    return x.terminated.astype(np.float64)


def dof_acc(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    return (((x.dq - x.dq_prev) / x.dt) ** 2).sum(1)


def dof_error(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    return ((x.q - G1.home_q) ** 2).sum(1)


def action_rate(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    return ((x.action - x.action_prev) ** 2).sum(1)


def _stepping(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    """The gait gate: the reference moves or has a foot in the air."""
    moving = np.linalg.norm(x.ref_root_lin_vel[:, :2], axis=1) > c.air_gate_speed
    return moving | ~x.ref_foot_contact.all(1)


def feet_air_time(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    paid = ((x.air_time - c.air_time_target) * x.touchdown).sum(1)
    return paid * _stepping(x, c)


def feet_contact(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    return (x.foot_contact == x.ref_foot_contact).mean(1) * _stepping(x, c)


def feet_contact_force(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    return np.maximum(0.0, np.linalg.norm(x.foot_force, axis=-1) - c.max_foot_force).sum(1)


def stumble(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    fxy = np.linalg.norm(x.foot_force[..., :2], axis=-1)
    return (fxy > c.stumble_ratio * np.abs(x.foot_force[..., 2])).any(1).astype(np.float64)


def waist_error(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    w = list(WAIST)
    return ((x.q[:, w] - x.ref_q[:, w]) ** 2).sum(1)


def ankle_action(x: RewardInputs, c: RewardConfig) -> np.ndarray:
    return (x.action[:, list(ANKLES)] ** 2).sum(1)


TERMS: dict[str, Callable[[RewardInputs, RewardConfig], np.ndarray]] = {
    name: globals()[name] for name in REWARD_TERMS
}


def compute(x: RewardInputs, c: RewardConfig) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(reward per env, {term: unweighted value per env})."""
    w = c.weights()
    terms = {k: f(x, c) for k, f in TERMS.items()}
    total = x.dt * sum(w[k] * v for k, v in terms.items())
    return total, terms
