"""After the solve: temporal smoothing, joint limits, ground clearance, velocities, key
bodies and contacts -> a validated ``G1Motion``."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from sim.g1_facts import G1
from sim.g1_motion import G1_MOTION_FPS, G1Motion
from sim.retarget import human as hu
from sim.retarget.config import RetargetConfig
from sim.retarget.model import Kinematics


def continuous_quat(q: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive quaternions lie in the same hemisphere."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    out = q.copy()
    for t in range(1, len(q)):
        if np.dot(out[t - 1], out[t]) < 0:
            out[t] = -out[t]
    return out


def smooth(root_pos, root_quat, q, sigma: float):
    """Gaussian smoothing of root and joints (quaternions smoothed then renormalized)."""
    root_quat = continuous_quat(root_quat)
    if sigma > 0 and len(q) > 2:
        root_pos = gaussian_filter1d(root_pos, sigma, axis=0, mode="nearest")
        root_quat = gaussian_filter1d(root_quat, sigma, axis=0, mode="nearest")
        q = gaussian_filter1d(q, sigma, axis=0, mode="nearest")
    root_quat = root_quat / np.linalg.norm(root_quat, axis=-1, keepdims=True)
    return root_pos, root_quat, np.clip(q, G1.q_lower, G1.q_upper)


def ground_shift(lowest: np.ndarray, planted: np.ndarray, clearance: float) -> np.ndarray:
    """Per-frame vertical root shift: frames with a planted foot put the lowest point on the
    ground, others only lift out of penetration; smoothed, then never below the ground."""
    need = clearance - lowest
    dz = np.where(planted, need, np.maximum(need, 0.0))
    if len(dz) > 2:
        dz = gaussian_filter1d(dz, 2.0, mode="nearest")
    return np.maximum(dz, need)


def robot_contacts(soles: np.ndarray, human: np.ndarray, height: float) -> np.ndarray:
    """Planted where the human foot is planted and the G1 sole is (near) the ground."""
    low = soles[..., 2].min(axis=-1) < height
    return human & low


def finish(
    root_pos: np.ndarray,
    root_quat: np.ndarray,
    q: np.ndarray,
    contact: np.ndarray,
    cfg: RetargetConfig,
    kin: Kinematics,
    fps: float = G1_MOTION_FPS,
    sigma: float | None = None,
    **info,
) -> G1Motion:
    """Smooth, clear the ground, derive velocities/key bodies/contacts; validate."""
    sig = cfg.smooth_sigma if sigma is None else sigma
    root_pos, root_quat, q = smooth(root_pos, root_quat, q, sig)
    low = np.array([_lowest(kin, root_pos[t], root_quat[t], q[t]) for t in range(len(q))])
    root_pos = root_pos.copy()
    root_pos[:, 2] += ground_shift(low, contact.any(axis=1), cfg.ground_clearance)
    tr = kin.trajectory(root_pos, root_quat, q)
    joint_vel = np.gradient(q, 1.0 / fps, axis=0) if len(q) > 1 else np.zeros_like(q)
    foot = robot_contacts(tr["soles"], contact, cfg.robot_contact_height)
    foot = np.stack([hu.drop_short_runs(foot[:, k], 2) for k in range(2)], axis=1)
    m = G1Motion(
        root_pos=root_pos,
        root_quat=root_quat,
        joint_pos=q,
        joint_vel=joint_vel,
        keybody_pos=tr["keybody_pos"],
        foot_contact=foot,
        fps=fps,
        name=str(info.pop("name", "")),
        captions=list(info.pop("captions", []) or []),
        meta=dict(info.pop("meta", {}) or {}),
    )
    m.meta.setdefault("lowest_point_min", float(tr["lowest"].min()))
    m.validate()
    return m


def _lowest(kin: Kinematics, p, quat, q) -> float:
    kin.set(p, quat, q)
    return kin.lowest_point()
