"""``RootGuide``: a spring-damper that pulls the pelvis towards a target pose and velocity.

Training's assist (``train.envs.assist``): a virtual gantry that moves with the reference.
It is applied at every physics tick, as ``G1Sim``'s gantry is: held over a 20 ms control step,
the pelvis (a light body between soft joints) rings under the damping term and the solver
diverges. ``rgd sim`` never has it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np


@dataclass
class RootGuide:
    """Target root position (world), w-x-y-z orientation, linear velocity (world) and angular
    velocity (world), with the stiffness and damping it pulls with."""

    pos: np.ndarray
    quat: np.ndarray
    lin_vel: np.ndarray
    ang_vel: np.ndarray
    k_pos: float  # N/m
    d_pos: float  # N s/m
    k_rot: float  # N m/rad
    d_rot: float  # N m s/rad
    _err: np.ndarray = field(default_factory=lambda: np.zeros(3), repr=False)
    _tmp: np.ndarray = field(default_factory=lambda: np.zeros(3), repr=False)

    def wrench(self, qpos: np.ndarray, qvel: np.ndarray, out: np.ndarray) -> None:
        """Write the (6,) world force and torque for the free joint's ``qpos[0:7]`` and
        ``qvel[0:6]`` (body-frame angular velocity, MuJoCo's convention) into ``out``."""
        quat = qpos[3:7]
        out[0:3] = self.k_pos * (self.pos - qpos[0:3]) + self.d_pos * (self.lin_vel - qvel[0:3])
        mujoco.mju_subQuat(self._err, self.quat, quat)  # quat * exp(err) = target, body frame
        mujoco.mju_rotVecQuat(self._tmp, self._err, quat)
        out[3:6] = self.k_rot * self._tmp
        mujoco.mju_rotVecQuat(self._tmp, qvel[3:6], quat)
        out[3:6] += self.d_rot * (self.ang_vel - self._tmp)
