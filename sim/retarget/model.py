"""The G1 as retargeting sees it: the project's MuJoCo model plus a few marker sites, the
G1 segment lengths that human skeletons are scaled to, and batched forward kinematics.

Built from ``sim.g1_model.build_g1_spec`` (the same model the simulator runs), so key-body
positions in a retargeted motion are exactly what ``G1Sim.truth()`` reports in that pose.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from sim.g1_facts import FOOT_BODIES, G1, KEY_BODIES
from sim.g1_model import build_g1_spec, home_qpos

# foot markers in the ankle-roll frame: the sole is the 7 capsules at z=-0.025, radius 0.01
TOE = (0.12, 0.0, -0.025)
HEEL = (-0.045, 0.0, -0.025)
SOLE_Z = -0.035
SITES = {
    "left_toe": ("left_ankle_roll_link", TOE),
    "right_toe": ("right_ankle_roll_link", TOE),
    "left_heel": ("left_ankle_roll_link", HEEL),
    "right_heel": ("right_ankle_roll_link", HEEL),
}
PELVIS = "pelvis"
TORSO = "torso_link"
HIPS = ("left_hip_roll_link", "right_hip_roll_link")
KNEES = ("left_knee_link", "right_knee_link")
ANKLES = FOOT_BODIES
SHOULDERS = ("left_shoulder_roll_link", "right_shoulder_roll_link")
ELBOWS = ("left_elbow_link", "right_elbow_link")
HANDS = ("left_wrist_roll_rubber_hand", "right_wrist_roll_rubber_hand")


@lru_cache(maxsize=1)
def retarget_model() -> mujoco.MjModel:
    """The G1 model with toe/heel sites (no actuators needed, but kept: same tree as sim)."""
    spec = build_g1_spec()
    for name, (body, pos) in SITES.items():
        s = spec.body(body).add_site()
        s.name = name
        s.pos = list(pos)
        s.size = [0.01, 0.01, 0.01]
    return spec.compile()


def body_id(model: mujoco.MjModel, name: str) -> int:
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if i < 0:
        raise ValueError(f"model has no body {name!r}")
    return i


def qpos_adr(model: mujoco.MjModel) -> np.ndarray:
    """qpos addresses of the 23 G1 joints, in facts order."""
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in G1.joint_names]
    return np.array([model.jnt_qposadr[i] for i in ids])


def sole_points(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """Per foot, the capsule end points of its sole (in the ankle-roll frame, lowered to the
    sole surface) -- the corners of the support polygon. Returns (body ids (2,), pts (2,K,3))."""
    ids, pts = [], []
    for foot in ANKLES:
        b = body_id(model, foot)
        ids.append(b)
        p = []
        for g in range(model.ngeom):
            if model.geom_bodyid[g] != b or model.geom_type[g] != mujoco.mjtGeom.mjGEOM_CAPSULE:
                continue
            c, half, r = model.geom_pos[g], model.geom_size[g, 1], model.geom_size[g, 0]
            mat = np.zeros(9)
            mujoco.mju_quat2Mat(mat, model.geom_quat[g])
            ax = mat.reshape(3, 3)[:, 2]
            for e in (c + half * ax, c - half * ax):
                p.append([e[0], e[1], e[2] - r])
        pts.append(np.array(p))
    return np.array(ids), np.array(pts)


@dataclass(frozen=True)
class G1Dims:
    """G1 proportions at the zero pose (legs straight, arms down), in the pelvis frame."""

    hip_offset: np.ndarray  # (2,3) pelvis -> hip roll origin, left/right
    torso_offset: np.ndarray  # (3,) pelvis -> torso_link origin
    shoulder_offset: np.ndarray  # (2,3) torso_link -> shoulder roll origin
    thigh: float
    shin: float
    foot: float  # ankle -> toe marker
    upper_arm: float
    forearm: float
    ankle_height: float  # ankle origin above the ground with the sole flat


@lru_cache(maxsize=1)
def g1_dims() -> G1Dims:
    m = retarget_model()
    d = mujoco.MjData(m)
    d.qpos[:] = home_qpos()
    d.qpos[2] = 0.0
    d.qpos[qpos_adr(m)] = 0.0
    mujoco.mj_kinematics(m, d)

    def p(n: str) -> np.ndarray:
        return d.xpos[body_id(m, n)].copy()

    def dist(a: str, b: str) -> float:
        return float(np.linalg.norm(p(a) - p(b)))

    toe = d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "left_toe")]
    return G1Dims(
        hip_offset=np.array([p(h) - p(PELVIS) for h in HIPS]),
        torso_offset=p(TORSO) - p(PELVIS),
        shoulder_offset=np.array([p(s) - p(TORSO) for s in SHOULDERS]),
        thigh=dist(HIPS[0], KNEES[0]),
        shin=dist(KNEES[0], ANKLES[0]),
        foot=float(np.linalg.norm(toe - p(ANKLES[0]))),
        upper_arm=dist(SHOULDERS[0], ELBOWS[0]),
        forearm=dist(ELBOWS[0], HANDS[0]),
        ankle_height=-SOLE_Z,
    )


class Kinematics:
    """Forward kinematics over a trajectory: key bodies, CoM, lowest point, sole points."""

    def __init__(self, model: mujoco.MjModel | None = None):
        self.model = model or retarget_model()
        self.data = mujoco.MjData(self.model)
        self.qadr = qpos_adr(self.model)
        self.key_ids = np.array([body_id(self.model, n) for n in KEY_BODIES])
        self.foot_ids, self.sole_local = sole_points(self.model)
        floor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.robot_geoms = np.flatnonzero(np.arange(self.model.ngeom) != floor)

    def set(self, root_pos: np.ndarray, root_quat: np.ndarray, q: np.ndarray) -> None:
        d = self.data
        d.qpos[0:3] = root_pos
        d.qpos[3:7] = root_quat
        d.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, d)

    def lowest_point(self) -> float:
        """Lowest point of any robot geom (m), exact for capsules and spheres."""
        m, d, g = self.model, self.data, self.robot_geoms
        z = d.geom_xpos[g, 2] - m.geom_size[g, 0]
        cap = m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
        axis_z = d.geom_xmat[g[cap]].reshape(-1, 3, 3)[:, 2, 2]
        z[cap] -= np.abs(axis_z) * m.geom_size[g[cap], 1]
        return float(z.min())

    def soles(self) -> np.ndarray:
        """(2, K, 3) world positions of the sole corner points of each foot."""
        d = self.data
        out = []
        for b, pts in zip(self.foot_ids, self.sole_local, strict=True):
            out.append(d.xpos[b] + pts @ d.xmat[b].reshape(3, 3).T)
        return np.array(out)

    def com(self) -> np.ndarray:
        mujoco.mj_comPos(self.model, self.data)
        return self.data.subtree_com[1].copy()

    def trajectory(
        self, root_pos: np.ndarray, root_quat: np.ndarray, q: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Key bodies (T,12,3), CoM (T,3), soles (T,2,K,3), lowest point (T,) per frame."""
        t = len(q)
        key = np.zeros((t, len(self.key_ids), 3))
        com = np.zeros((t, 3))
        soles = np.zeros((t, *self.sole_local.shape))
        low = np.zeros(t)
        for i in range(t):
            self.set(root_pos[i], root_quat[i], q[i])
            key[i] = self.data.xpos[self.key_ids]
            com[i] = self.com()
            soles[i] = self.soles()
            low[i] = self.lowest_point()
        return {"keybody_pos": key, "com": com, "soles": soles, "lowest": low}
