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

from sim.geometry import quat_to_mat, rotate
from sim.guide import RootGuide
from train.envs.config import AssistConfig


def reference_guides(
    ref: dict[str, np.ndarray], cfg: AssistConfig, scale: float
) -> list[RootGuide]:
    """One guide per env towards the reference root at ``ref`` (``TrackingEnv.ref``), at
    ``scale`` times the configured stiffness and damping."""
    ang_vel = rotate(quat_to_mat(ref["root_quat"]), ref["root_ang_vel"])  # body -> world
    gains = [scale * g for g in (cfg.k_pos, cfg.d_pos, cfg.k_rot, cfg.d_rot)]
    rows = zip(ref["root_pos"], ref["root_quat"], ref["root_lin_vel"], ang_vel, strict=True)
    return [RootGuide(p, q, v, w, *gains) for p, q, v, w in rows]
