"""Side-by-side video: the human skeleton (drawn as capsules in the MuJoCo scene) next to
the retargeted G1, offscreen (``MUJOCO_GL=egl`` on a headless machine)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim import human_skeleton as sk
from sim.g1_motion import G1Motion
from sim.render import VideoWriter  # sets MUJOCO_GL=egl when there is no display
from sim.retarget import human as hu
from sim.retarget.model import qpos_adr, retarget_model

BONE_RGBA = np.array([0.95, 0.55, 0.2, 1.0], dtype=np.float32)
JOINT_RGBA = np.array([0.9, 0.9, 0.9, 1.0], dtype=np.float32)
TARGET_RGBA = np.array([1.0, 0.1, 0.1, 0.8], dtype=np.float32)


def _add_geom(scene, kind, size, pos, rgba, a=None, b=None) -> None:
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float),
                        np.eye(3).ravel(), rgba)  # fmt: skip
    if a is not None:
        mujoco.mjv_connector(g, kind, float(size[0]), np.asarray(a, float), np.asarray(b, float))
    scene.ngeom += 1


def _cheap(scene) -> None:
    """No shadows or floor reflections: software (llvmpipe) rendering gets ~4x faster."""
    import mujoco

    scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False


def draw_skeleton(scene, joints: np.ndarray, radius: float = 0.022) -> None:
    """Bones of one (22,3) robot-frame skeleton as capsules, joints as spheres."""
    import mujoco

    cap, sph = mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_SPHERE
    for c, p in enumerate(sk.PARENTS):
        if p >= 0:
            _add_geom(scene, cap, [radius, 0, 0], joints[c], BONE_RGBA, joints[p], joints[c])
    for x in joints:
        _add_geom(scene, sph, [radius * 1.4, 0, 0], x, JOINT_RGBA)


def draw_points(scene, pts: np.ndarray, radius: float = 0.025) -> None:
    import mujoco

    for x in pts:
        _add_geom(scene, mujoco.mjtGeom.mjGEOM_SPHERE, [radius, 0, 0], x, TARGET_RGBA)


def render_side_by_side(
    motion: G1Motion,
    human_joints: np.ndarray | None,
    out: str | Path,
    human_fps: float = 20.0,
    fps: float = 25.0,
    width: int = 960,
    height: int = 540,
    offset: float = 1.0,
    targets: np.ndarray | None = None,
) -> Path:
    """Write an MP4: the G1 playing ``motion`` and, ``offset`` m to its right, the human
    skeleton (HumanML3D coordinates, at ``human_fps``). ``targets`` (T,K,3) at 50 Hz are
    drawn as red dots on the G1 (the scaled key points)."""
    import mujoco

    model = retarget_model()
    data = mujoco.MjData(model)
    qadr = qpos_adr(model)
    shift = np.array([0.0, -offset, 0.0])
    hum = None if human_joints is None else hu.to_robot_frame(human_joints) + shift
    n = max(1, int(motion.duration_s * fps))
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.azimuth, cam.elevation = 3.4, 180.0, -10.0
    look = None
    with mujoco.Renderer(model, height=height, width=width) as r, VideoWriter(out, fps) as v:
        for i in range(n):
            t = i / fps
            k = min(int(round(t * motion.fps)), motion.num_frames - 1)
            data.qpos[0:3], data.qpos[3:7] = motion.root_pos[k], motion.root_quat[k]
            data.qpos[qadr] = motion.joint_pos[k]
            mujoco.mj_kinematics(model, data)
            centre = motion.root_pos[k].copy()
            h = None
            if hum is not None:
                h = hum[min(int(round(t * human_fps)), len(hum) - 1)]
                centre = 0.5 * (centre + h[0])
            centre[2] = 0.6 + max(0.0, 0.5 * (centre[2] - 0.8))  # follow jumps and flips
            look = centre if look is None else 0.9 * look + 0.1 * centre
            cam.lookat[:] = look
            r.update_scene(data, camera=cam)
            _cheap(r.scene)
            if h is not None:
                draw_skeleton(r.scene, h)
            if targets is not None:
                draw_points(r.scene, targets[k])
            v.add(r.render())
    return Path(out)
