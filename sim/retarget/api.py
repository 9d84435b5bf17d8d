"""``retarget()``: human joints (HumanML3D) -> a G1 reference motion at 50 Hz."""

from __future__ import annotations

import time
from typing import Literal

import numpy as np

from sim.g1_motion import G1_MOTION_FPS, G1Motion
from sim.retarget import human as hu
from sim.retarget.balance import balance_steps
from sim.retarget.config import RetargetConfig
from sim.retarget.model import Kinematics
from sim.retarget.post import finish
from sim.retarget.scaling import Targets, scale_to_g1

Setting = Literal["fast", "phc"]
_CACHE: dict[tuple[str, str], object] = {}


def _cached(kind: str, cfg: RetargetConfig, factory):
    """One solver per (kind, config) and process: building mink tasks or the torch
    kinematics costs more than retargeting a short clip."""
    key = (kind, cfg.model_dump_json())
    if key not in _CACHE:
        if len(_CACHE) > 16:
            _CACHE.clear()
        _CACHE[key] = factory(cfg)
    return _CACHE[key]


def prepare(joints: np.ndarray, fps: float, cfg: RetargetConfig) -> Targets:
    """Check, convert to the robot frame, resample to 50 Hz, detect contacts, scale."""
    j = hu.check_joints(joints, cfg.min_frames)
    j = hu.resample(hu.to_robot_frame(j), fps, G1_MOTION_FPS)
    contact = hu.foot_contacts(
        j, G1_MOTION_FPS, cfg.contact_speed, cfg.contact_height, cfg.min_contact_frames
    )
    tg = scale_to_g1(j, contact, G1_MOTION_FPS)
    return balance_steps(tg, cfg.balance_max_shift_m) if cfg.balance == "lipm" else tg


def _fast(tg: Targets, cfg: RetargetConfig):
    from sim.retarget.ik import FastIK

    ik = _cached("fast", cfg, FastIK)
    return ik.split(ik.solve(tg)), {}


def _phc(tg: Targets, cfg: RetargetConfig):
    from sim.retarget.ik import initial_qpos, quat_to_rot, rot_to_quat
    from sim.retarget.phc import PHCOptimizer

    t = tg.num_frames
    if cfg.phc_init == "fast":
        (p, quat, q), _ = _fast(tg, cfg)
        rot = np.array([quat_to_rot(x) for x in quat])
    else:  # PHC's own start: the home pose at the scaled pelvis, every frame
        p, rot = tg.pelvis_pos.copy(), tg.pelvis_rot.copy()
        q = np.tile(initial_qpos(tg)[7:], (t, 1))
    init = np.concatenate([p, rot.reshape(t, 9), q], axis=1)
    opt = _cached("phc", cfg, PHCOptimizer)
    p, rot, q, hist = opt.solve(tg, init)
    quat = np.array([rot_to_quat(r) for r in rot])
    return (p, quat, q), {"phc_loss_first": hist["loss"][0], "phc_loss_last": hist["loss"][-1]}


def keybody_error(motion: G1Motion, tg: Targets) -> np.ndarray:
    """(T,12) distance of each G1 key body to its scaled human target (m)."""
    return np.linalg.norm(motion.keybody_pos - tg.keybody_pos(), axis=-1)


def retarget(
    joints: np.ndarray,
    fps: float = 20.0,
    setting: Setting = "fast",
    cfg: RetargetConfig | None = None,
    name: str = "",
    captions: list[str] | None = None,
    return_targets: bool = False,
) -> G1Motion | tuple[G1Motion, Targets]:
    """Retarget (T,22,3) HumanML3D joint positions at ``fps`` to the G1 (50 Hz motion).

    Raises ``human.HumanMotionError`` for input that cannot be retargeted and
    ``MotionFileError`` if the result fails validation.
    """
    cfg = cfg or RetargetConfig()
    if setting not in ("fast", "phc"):
        raise ValueError(f"unknown retarget setting {setting!r} (fast or phc)")
    t0 = time.perf_counter()
    tg = prepare(joints, fps, cfg)
    (p, quat, q), extra = (_fast if setting == "fast" else _phc)(tg, cfg)
    kin = _cached("kin", cfg, lambda _c: Kinematics())
    meta = {"setting": setting, "source_fps": float(fps), "source_frames": int(len(joints)),
            "scale": tg.scale, **extra}  # fmt: skip
    m = finish(p, quat, q, tg.contact, cfg, kin, sigma=None if setting == "fast" else 0.0,
               name=name, captions=captions or [], meta=meta)  # fmt: skip
    err = keybody_error(m, tg)
    m.meta.update(
        keybody_err_mean=float(err.mean()),
        keybody_err_max=float(err.max()),
        retarget_s=time.perf_counter() - t0,
    )
    return (m, tg) if return_targets else m
