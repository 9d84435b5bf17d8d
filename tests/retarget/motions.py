"""Human motions built for the tests, on HumanML3D's 22-joint skeleton (Y up, facing +Z,
left at +X, 20 fps): a standing pose, a walk with planted feet (two-bone leg IK between
footprints) and an arm raise. Bone lengths are those of the real HumanML3D example."""

from __future__ import annotations

import numpy as np

from sim import human_skeleton as sk

FPS = 20.0
THIGH, SHIN, FOOT = 0.392, 0.429, 0.146
UPPER, FORE = 0.26, 0.268
HIP_W, HIP_DROP = 0.09, 0.07
ANKLE_H = 0.05
J = sk.JOINT_NAMES.index


def _leg(hip: np.ndarray, ankle: np.ndarray) -> np.ndarray:
    """Knee of a two-bone leg, bending forward (+Z)."""
    d = ankle - hip
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    u = d / n
    a = (THIGH**2 - SHIN**2 + n**2) / (2 * n)
    h = np.sqrt(np.maximum(THIGH**2 - a**2, 0.0))
    fwd = np.array([0.0, 0.0, 1.0]) - (u @ np.array([0.0, 0.0, 1.0]))[..., None] * u
    fwd /= np.linalg.norm(fwd, axis=-1, keepdims=True)
    return hip + a * u + h * fwd


def _upper(pelvis: np.ndarray, arm_l: np.ndarray, arm_r: np.ndarray, out: np.ndarray) -> None:
    """Spine, head and arms on top of the pelvis; ``arm_*`` (T,3) are hand offsets."""
    up = np.array([0.0, 1.0, 0.0])
    out[:, 0] = pelvis
    for name, h in (("spine1", 0.12), ("spine2", 0.26), ("spine3", 0.32), ("neck", 0.53),
                    ("head", 0.63)):  # fmt: skip
        out[:, J(name)] = pelvis + h * up
    s3 = out[:, J("spine3")]
    for side, sgn, hand in (("left", 1.0, arm_l), ("right", -1.0, arm_r)):
        out[:, J(f"{side}_collar")] = s3 + np.array([sgn * 0.07, 0.1, 0.0])
        sho = s3 + np.array([sgn * 0.19, 0.08, 0.0])
        out[:, J(f"{side}_shoulder")] = sho
        d = hand / np.linalg.norm(hand, axis=-1, keepdims=True)
        out[:, J(f"{side}_elbow")] = sho + UPPER * d
        out[:, J(f"{side}_wrist")] = sho + (UPPER + FORE) * d


def _feet(pelvis_h: np.ndarray, ankles: dict, out: np.ndarray) -> None:
    for side, sgn, (ai, ti, hi, ki) in (
        ("left", 1.0, (7, 10, 1, 4)),
        ("right", -1.0, (8, 11, 2, 5)),
    ):
        hip = pelvis_h + np.array([sgn * HIP_W, -HIP_DROP, 0.0])
        a = ankles[side]
        out[:, hi], out[:, ai] = hip, a
        out[:, ki] = _leg(hip, a)
        out[:, ti] = a + np.array([0.0, -ANKLE_H + 0.005, np.sqrt(FOOT**2 - ANKLE_H**2)])


def stand(seconds: float = 3.0, sway: float = 0.01) -> np.ndarray:
    """Standing still with a small sideways sway of the hips."""
    t = np.arange(int(seconds * FPS)) / FPS
    j = np.zeros((len(t), 22, 3))
    pelvis = np.stack([sway * np.sin(2 * np.pi * 0.5 * t), np.full_like(t, 0.9), 0 * t], 1)
    ankles = {
        "left": np.tile([0.1, ANKLE_H, 0.0], (len(t), 1)),
        "right": np.tile([-0.1, ANKLE_H, 0.0], (len(t), 1)),
    }
    _feet(pelvis, ankles, j)
    down = np.tile([0.0, -1.0, 0.05], (len(t), 1))
    _upper(pelvis, down + [0.1, 0, 0], down + [-0.1, 0, 0], j)
    return j


def _swing_track(t, t0, t1, z0, z1, x, lift):
    u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    s = u * u * u * (10 - 15 * u + 6 * u * u)  # min-jerk
    z = z0 + (z1 - z0) * s
    y = ANKLE_H + lift * np.sin(np.pi * u)
    return np.stack([np.full_like(t, x), y, z], 1)


def walk(seconds: float = 4.0, speed: float = 0.8, cycle: float = 1.1) -> np.ndarray:
    """A walk along +Z from standing to standing: each foot alternates stance (planted) and a
    min-jerk swing; the pelvis sways over the stance foot."""
    t = np.arange(int(seconds * FPS)) / FPS
    stride = speed * cycle
    j = np.zeros((len(t), 22, 3))
    ankles = {}
    for side, sgn, phase in (("left", 1.0, 0.0), ("right", -1.0, 0.5)):
        a = np.zeros((len(t), 3))
        a[:] = [sgn * 0.1, ANKLE_H, 0.0]
        z_plant = 0.0
        k = 0
        while True:
            t0 = 0.5 + (k + phase) * cycle  # swing starts
            t1 = t0 + 0.4 * cycle
            if t1 > t[-1] - 0.6:  # the last 0.6 s: both feet planted
                break
            z_next = (k + 0.5 + phase) * stride
            m = (t >= t0) & (t <= t1)
            a[m] = _swing_track(t[m], t0, t1, z_plant, z_next, sgn * 0.1, 0.08)
            a[t > t1, 2] = z_next
            z_plant, k = z_next, k + 1
        ankles[side] = a
    mid = 0.5 * (ankles["left"][:, 2] + ankles["right"][:, 2])
    lift = ankles["right"][:, 1] - ankles["left"][:, 1]  # right foot up: lean onto the left
    pelvis = np.stack([0.6 * lift, np.full_like(t, 0.86), mid + 0.05], 1)
    _feet(pelvis, ankles, j)
    swing = 0.35 * np.sin(2 * np.pi * t / cycle)
    arm_l = np.stack([0.1 + 0 * t, -np.cos(swing), -np.sin(swing)], 1)
    arm_r = np.stack([-0.1 + 0 * t, -np.cos(swing), np.sin(swing)], 1)
    _upper(pelvis, arm_l, arm_r, j)
    return j


def raise_left_arm(seconds: float = 3.0) -> np.ndarray:
    """Standing, the left arm rises sideways to above the head and comes back."""
    j = stand(seconds, sway=0.0)
    t = np.arange(len(j)) / FPS
    ang = np.pi * 0.85 * np.sin(np.pi * t / seconds) ** 2
    arm_l = np.stack([np.sin(ang), -np.cos(ang), 0 * t], 1)
    arm_r = np.tile([-0.1, -1.0, 0.05], (len(t), 1))
    _upper(j[:, 0], arm_l, arm_r, j)
    return j


def lean(seconds: float = 4.0, angle: float = 0.5, hold: float = 3.0) -> np.ndarray:
    """Standing, then the whole body tips forward about the ankles by ``angle`` (rad) for
    ``hold`` s and back: the centre of mass leaves the support of the feet."""
    j = stand(seconds, sway=0.0)
    t = np.arange(len(j)) / FPS
    t0 = 0.5 * (seconds - hold)
    a = angle * np.clip(np.minimum(t - (t0 - 0.5), (t0 + hold + 0.5) - t) / 0.5, 0.0, 1.0)
    pivot = j[0, [7, 8]].mean(axis=0)
    out = j.copy()
    for i, th in enumerate(a):
        c, s = np.cos(th), np.sin(th)
        rot = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])  # about +X: +Y tips to +Z
        out[i] = (j[i] - pivot) @ rot.T + pivot
    feet = [7, 8, 10, 11]
    out[:, feet] = j[:, feet]  # the feet stay on the floor
    return out
