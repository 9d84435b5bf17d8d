"""G1 reference motions built for the tests from joint angles: forward kinematics on the
rgd model gives the key bodies, and the root is lowered or raised so the lowest geom touches
the floor in every frame (what a retargeted motion looks like)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.g1_facts import G1, JOINT_ORDER
from sim.g1_motion import G1Motion
from sim.g1sim import G1Sim

FPS = 50.0
_SIM: G1Sim | None = None


def _sim() -> G1Sim:
    global _SIM
    if _SIM is None:
        _SIM = G1Sim()
    return _SIM


def motion_from_joints(
    name: str, q: np.ndarray, root_xy: np.ndarray | None = None, family: str = ""
) -> G1Motion:
    """(T, 23) joint angles -> a grounded G1Motion at 50 Hz, upright pelvis."""
    sim, t = _sim(), len(q)
    root_xy = np.zeros((t, 2)) if root_xy is None else root_xy
    root = np.zeros((t, 3))
    kp = np.zeros((t, 12, 3))
    for k in range(t):
        sim.reset(q=q[k], root_pos=[root_xy[k, 0], root_xy[k, 1], 1.0])
        z = 1.0 - sim.lowest_point()
        sim.reset(q=q[k], root_pos=[root_xy[k, 0], root_xy[k, 1], z])
        root[k] = sim.data.qpos[0:3]
        kp[k] = sim.data.xpos[sim.idx.keybody_ids]
    return G1Motion(
        root_pos=root,
        root_quat=np.tile([1.0, 0.0, 0.0, 0.0], (t, 1)),
        joint_pos=q,
        joint_vel=np.gradient(q, 1.0 / FPS, axis=0),
        keybody_pos=kp,
        foot_contact=np.ones((t, 2), dtype=bool),
        fps=FPS,
        name=name,
        captions=[name.replace("_", " ")],
        meta={"family": family or name},
    )


def standing(seconds: float = 4.0, name: str = "stand") -> G1Motion:
    return motion_from_joints(name, np.tile(G1.home_q, (round(seconds * FPS), 1)))


def squat(seconds: float = 4.0, depth: float = 0.6, name: str = "squat") -> G1Motion:
    """Knees bend by up to ``depth`` rad (hips and ankles share it), twice."""
    t = round(seconds * FPS)
    s = 0.5 * (1 - np.cos(np.linspace(0, 4 * np.pi, t)))
    q = np.tile(G1.home_q, (t, 1))
    for side in ("left", "right"):
        q[:, JOINT_ORDER.index(f"{side}_knee_joint")] += depth * s
        q[:, JOINT_ORDER.index(f"{side}_hip_pitch_joint")] -= 0.5 * depth * s
        q[:, JOINT_ORDER.index(f"{side}_ankle_pitch_joint")] -= 0.5 * depth * s
    return motion_from_joints(name, q)


def wave(seconds: float = 3.0, name: str = "wave") -> G1Motion:
    t = round(seconds * FPS)
    q = np.tile(G1.home_q, (t, 1))
    q[:, JOINT_ORDER.index("right_shoulder_roll_joint")] -= 0.8 * np.sin(np.linspace(0, 3, t))
    q[:, JOINT_ORDER.index("right_elbow_joint")] += 0.4 * np.sin(np.linspace(0, 9, t))
    return motion_from_joints(name, q)


def write_dataset(root: Path, splits: dict[str, list[G1Motion]]) -> Path:
    """``root/g1/NAME.npz`` and ``root/g1/<split>.txt``, as ``rgd data build`` lays them out."""
    g1 = root / "g1"
    for split, motions in splits.items():
        for m in motions:
            m.save(g1 / f"{m.name}.npz")
        (g1 / f"{split}.txt").write_text("".join(f"{m.name}\n" for m in motions))
    return root
