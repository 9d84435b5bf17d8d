"""Segments of motion and the builder that chains them into one clip.

A segment is generated in its own frame (it starts at the origin facing +Z in the neutral
standing pose) and ends standing again, at a pose it reports (``end``). The builder places
each segment where the previous one ended, so any chain of segments (a transition clip) is
continuous. Before the body is solved, planted toes get the heel lift they need to stay in
reach (a toe-off, as people do), and where even that is not enough the pelvis is lowered
smoothly; after it is solved, the clip is checked.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d, maximum_filter1d

from sim.human_skeleton import FPS
from train.data.synth.body import (
    ARM,
    FLAT_PITCH,
    LEG,
    SIDES,
    Limb,
    Track,
    assemble,
    foot_vector,
    heading_dir,
    hip_positions,
    left_dir,
    mv,
    rot_x,
    rot_y,
    trunk_rot,
)

REACH = 0.997  # planted legs stretch to at most this fraction of their length
MAX_HEEL_LIFT = 0.9  # rad above flat: the most a planted toe lets the heel rise
STANCE_WIDTH = 0.17  # m between the ankles, standing
ANKLE_Z = -0.035  # m, ankle behind the pelvis when standing (toes ahead of it)
TOE_OUT = 0.09  # rad each foot turns out when standing
SPINE_SHARE = (0.35, 0.35, 0.30)


# --------------------------------------------------------------------------- curves


def frames(duration: float) -> int:
    return max(2, int(round(duration * FPS)))


def minjerk(x: np.ndarray) -> np.ndarray:
    """Minimum-jerk 0 -> 1 profile (zero velocity and acceleration at both ends)."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10 - 15 * x + 6 * x**2)


def ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return minjerk((t - t0) / max(t1 - t0, 1e-6))


def window(t: np.ndarray, t0: float, t1: float, fade: float) -> np.ndarray:
    """0 before t0, smooth rise over ``fade`` s, 1 until t1 - fade, back to 0 at t1."""
    return ramp(t, t0, t0 + fade) * (1 - ramp(t, t1 - fade, t1))


def arm_target(side: str, elev, azim, reach) -> np.ndarray:
    """Wrist relative to the shoulder (chest frame) from angles: ``elev`` up from hanging
    (0 down, pi/2 level, pi overhead), ``azim`` from forward toward this arm's side, ``reach``
    as a fraction of the arm's length."""
    s = SIDES[side]
    elev, azim, reach = np.broadcast_arrays(
        *(np.asarray(v, dtype=np.float64) for v in (elev, azim, reach))
    )
    d = np.stack([s * np.sin(elev) * np.sin(azim), -np.cos(elev), np.sin(elev) * np.cos(azim)], -1)
    return d * (reach * ARM[side])[..., None]


def neutral_arm(side: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Arms hanging relaxed, elbows a little bent and pointing back."""
    tgt = np.broadcast_to(arm_target(side, 0.14, 1.25, 0.95), (n, 3)).copy()
    pole = np.broadcast_to([SIDES[side] * 0.25, 0.0, -1.0], (n, 3)).copy()
    return tgt, pole


def neutral_toe(side: str) -> np.ndarray:
    """Toe of a standing foot, in the body frame at the origin."""
    s = SIDES[side]
    ankle = np.array([s * STANCE_WIDTH / 2, 0.0, ANKLE_Z])
    yaw = s * TOE_OUT
    return ankle + foot_vector(side, np.array(yaw), np.array(FLAT_PITCH[side])) + [0, 0.05, 0]


# --------------------------------------------------------------------------- segments


@dataclass
class Foot:
    toe: np.ndarray  # (n, 3)
    yaw: np.ndarray  # (n,)
    pitch: np.ndarray  # (n,)
    planted: np.ndarray  # (n, 2) bool: ankle, toe on the ground and still


@dataclass
class Seg:
    """n frames of motion in the segment's own frame."""

    root: np.ndarray  # (n, 3) pelvis position
    yaw: np.ndarray  # (n,) heading
    pelvis: np.ndarray  # (n, 3) bend, lean, twist of the pelvis relative to the heading
    spine: np.ndarray  # (n, 3) total bend, lean, twist of the spine
    neck: np.ndarray  # (n, 2) yaw (left +), pitch (down +)
    arms: dict[str, tuple[np.ndarray, np.ndarray]]  # side -> (target, pole), chest frame
    feet: dict[str, Foot]
    end: tuple[float, float, float]  # final (x, z, yaw) of the standing pose
    free_height: np.ndarray | None = None  # frames whose pelvis height must not be lowered

    @property
    def n(self) -> int:
        return len(self.yaw)


def standing_feet(n: int, x: float = 0.0, z: float = 0.0, yaw: float = 0.0) -> dict[str, Foot]:
    """Both feet flat and planted in the standing stance of a body at (x, z, yaw)."""
    out = {}
    for side in SIDES:
        toe = mv(rot_y(np.array(yaw)), neutral_toe(side)) + [x, 0.0, z]
        out[side] = Foot(
            np.broadcast_to(toe, (n, 3)).copy(),
            np.full(n, yaw + SIDES[side] * TOE_OUT),
            np.full(n, FLAT_PITCH[side]),
            np.ones((n, 2), dtype=bool),
        )
    return out


_STAND_HEIGHT: float | None = None


def stand_height() -> float:
    """Pelvis height of the neutral stance (both knees slightly bent), computed once."""
    global _STAND_HEIGHT
    if _STAND_HEIGHT is None:
        feet = standing_feet(1)
        hs = []
        for side in SIDES:
            hip = hip_positions(np.zeros((1, 3)), np.eye(3)[None])[side][0]
            ankle = feet[side].toe[0] - foot_vector(side, feet[side].yaw, feet[side].pitch)[0]
            d_h = np.linalg.norm((hip - ankle)[[0, 2]])
            hs.append(ankle[1] - hip[1] + np.sqrt((0.992 * LEG[side]) ** 2 - d_h**2))
        _STAND_HEIGHT = float(min(hs))
    return _STAND_HEIGHT


def still(duration: float) -> Seg:
    """Standing still, with a faint breathing sway so no two frames are identical."""
    n = frames(duration)
    t = np.arange(n) / FPS
    root = np.zeros((n, 3))
    root[:, 1] = stand_height() - 0.004 * (1 - np.cos(2 * np.pi * t / 3.5)) / 2
    z3 = np.zeros((n, 3))
    spine = z3.copy()
    spine[:, 0] = 0.015 * np.sin(2 * np.pi * t / 3.5)
    return Seg(
        root,
        np.zeros(n),
        z3,
        spine,
        np.zeros((n, 2)),
        arms_neutral(n),
        standing_feet(n),
        (0.0, 0.0, 0.0),
    )


def arms_neutral(n: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    return {s: neutral_arm(s, n) for s in SIDES}


def base(duration: float) -> tuple[Seg, np.ndarray]:
    """A standing segment to build on, and its time axis (s)."""
    seg = still(duration)
    return seg, np.arange(seg.n) / FPS


def blend_arm(seg: Seg, side: str, target: np.ndarray, pole: np.ndarray, w: np.ndarray) -> None:
    """Move one arm from its current (neutral) pose toward ``target``/``pole`` by weight w."""
    t0, p0 = seg.arms[side]
    w = np.asarray(w)[:, None]
    seg.arms[side] = (t0 * (1 - w) + target * w, p0 * (1 - w) + pole * w)


# --------------------------------------------------------------------------- keeping feet planted


def _ankle(side: str, foot: Foot, pitch: np.ndarray) -> np.ndarray:
    return foot.toe - foot_vector(side, foot.yaw, pitch)


def heel_lift(side: str, foot: Foot, hip: np.ndarray) -> np.ndarray:
    """Pitch per frame: the foot's own, raised (heel up, toe where it was) where the hip would
    otherwise be out of reach of the ankle: a toe-off on the ground, a pointed foot in the
    air. Bisection, vectorized over frames."""
    limit = REACH * LEG[side]
    pitch = foot.pitch.copy()
    need = np.linalg.norm(hip - _ankle(side, foot, pitch), axis=-1) > limit
    if not need.any():
        return pitch
    lo = pitch[need].copy()
    hi = np.minimum(lo + MAX_HEEL_LIFT, np.pi / 2)
    sub = Foot(foot.toe[need], foot.yaw[need], lo, foot.planted[need])
    for _ in range(30):
        mid = (lo + hi) / 2
        ok = np.linalg.norm(hip[need] - _ankle(side, sub, mid), axis=-1) <= limit
        hi = np.where(ok, mid, hi)
        lo = np.where(ok, lo, mid)
    pitch[need] = hi
    return pitch


def max_height(side: str, foot: Foot, pelvis_xz_hip: np.ndarray, hip_dy: np.ndarray) -> np.ndarray:
    """Highest pelvis per frame for which the planted foot (heel fully lifted) stays in reach."""
    pitch = np.where(
        foot.planted[:, 1], np.minimum(foot.pitch + MAX_HEEL_LIFT, np.pi / 2), foot.pitch
    )
    ankle = _ankle(side, foot, pitch)
    d2 = ((pelvis_xz_hip - ankle)[:, [0, 2]] ** 2).sum(-1)
    lim = (REACH * LEG[side] * 0.999) ** 2
    h = ankle[:, 1] + np.sqrt(np.maximum(lim - d2, 0.0)) - hip_dy
    return np.where(foot.planted.any(axis=1), h, np.inf)


def smooth_excess(e: np.ndarray, radius: int = 6) -> np.ndarray:
    """A smooth curve at or above the non-negative excess e (max filter, then a Gaussian no
    wider), zero far from where e is."""
    wide = maximum_filter1d(e, 2 * radius + 1, mode="nearest")
    return np.maximum(gaussian_filter1d(wide, radius / 3.0, mode="nearest", truncate=3.0), e)


# --------------------------------------------------------------------------- the builder


@dataclass
class Built:
    joints: np.ndarray  # (T, 22, 3)
    planted: np.ndarray  # (T, 4) left ankle, left toe, right ankle, right toe
    shortfall: float  # m, worst IK miss
    track: Track = field(repr=False)


class Builder:
    """Chains segments: each starts where (and facing where) the previous one ended."""

    def __init__(self) -> None:
        self.segs: list[Seg] = []
        self.x, self.z, self.yaw = 0.0, 0.0, 0.0

    def add(self, seg: Seg) -> Builder:
        r = rot_y(np.array(self.yaw))
        off = np.array([self.x, 0.0, self.z])
        seg.root = mv(r, seg.root) + off
        seg.yaw = seg.yaw + self.yaw
        for f in seg.feet.values():
            f.toe = mv(r, f.toe) + off
            f.yaw = f.yaw + self.yaw
        ex, ez, eyaw = seg.end
        end = mv(r, np.array([ex, 0.0, ez])) + off
        self.x, self.z, self.yaw = float(end[0]), float(end[2]), self.yaw + eyaw
        self.segs.append(seg)
        return self

    def _cat(self, get) -> np.ndarray:
        return np.concatenate([get(s) for s in self.segs], axis=0)

    def build(self) -> Built:
        root = self._cat(lambda s: s.root).copy()
        yaw = self._cat(lambda s: s.yaw)
        pel = self._cat(lambda s: s.pelvis)
        free = self._cat(
            lambda s: s.free_height if s.free_height is not None else np.zeros(s.n, bool)
        )
        feet = {
            side: Foot(
                *(
                    self._cat(lambda s, k=k, side=side: getattr(s.feet[side], k))
                    for k in ("toe", "yaw", "pitch", "planted")
                )
            )
            for side in SIDES
        }
        prot = rot_y(yaw) @ trunk_rot(pel[:, 0], pel[:, 1], pel[:, 2])
        root[:, 1] = self._fit_height(root, prot, feet, free)
        hips = hip_positions(root, prot)
        for side, f in feet.items():
            f.pitch = heel_lift(side, f, hips[side])
            f.planted = f.planted.copy()
            f.planted[:, 0] &= np.abs(f.pitch - FLAT_PITCH[side]) < 1e-6  # heel down, foot flat
        track = self._track(root, prot, yaw, feet)
        joints, short = assemble(track)
        planted = np.concatenate([feet["left"].planted, feet["right"].planted], axis=1)
        return Built(joints, planted, short, track)

    def _fit_height(self, root, prot, feet, free) -> np.ndarray:
        """Lower the pelvis where a planted foot would be out of reach even on its toes."""
        h = root[:, 1].copy()
        hip0 = hip_positions(root * [1, 0, 1], prot)
        cap = np.full(len(h), np.inf)
        for side, f in feet.items():
            cap = np.minimum(cap, max_height(side, f, hip0[side], hip0[side][:, 1]))
        cap = np.where(free, np.inf, cap)
        excess = np.clip(h - cap, 0.0, None)
        if not excess.any():
            return h
        return h - smooth_excess(excess)

    def _track(self, root, prot, yaw, feet) -> Track:
        n = len(root)
        spine = self._cat(lambda s: s.spine)
        neck = self._cat(lambda s: s.neck)
        sp = np.stack(
            [trunk_rot(*(spine[:, k] * w for k in range(3))) for w in SPINE_SHARE], axis=1
        )
        arms = {
            side: Limb(
                self._cat(lambda s, side=side: s.arms[side][0]),
                self._cat(lambda s, side=side: s.arms[side][1]),
            )
            for side in SIDES
        }
        legs = {}
        for side, f in feet.items():
            rel = rot_y(f.yaw - yaw)
            # knees bend forward (and up, once the thigh is raised): never along the leg
            pole = mv(prot @ rel, np.broadcast_to([0.0, 0.6, 1.0], (n, 3)))
            legs[side] = Limb(f.toe, pole, f.yaw, f.pitch, f.planted)
        return Track(root, prot, sp, rot_y(neck[:, 0]) @ rot_x(neck[:, 1]), arms, legs)


def body_frame(yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(forward, left) unit vectors for headings ``yaw``."""
    return heading_dir(yaw), left_dir(yaw)


def step_foot(
    seg: Seg,
    side: str,
    t: np.ndarray,
    t0: float,
    t1: float,
    dest: np.ndarray,
    lift: float = 0.06,
    dest_yaw: float | None = None,
) -> None:
    """Swing one foot from where it is at ``t0`` to the toe position ``dest`` (on the ground)
    by ``t1``, and keep it planted there for the rest of the segment."""
    f = seg.feet[side]
    i0 = int(np.searchsorted(t, t0))
    src, yaw0 = f.toe[min(i0, seg.n - 1)].copy(), float(f.yaw[min(i0, seg.n - 1)])
    yaw1 = yaw0 if dest_yaw is None else dest_yaw
    m = (t >= t0) & (t < t1)
    tau = (t[m] - t0) / (t1 - t0)
    s = minjerk(tau)[:, None]
    f.toe[m] = src * (1 - s) + dest * s
    f.toe[m, 1] = lift * np.sin(np.pi * tau)
    f.yaw[m] = yaw0 * (1 - s[:, 0]) + yaw1 * s[:, 0]
    f.planted[m] = False
    after = t >= t1
    f.toe[after] = dest * [1, 0, 1]
    f.yaw[after] = yaw1


_X = np.array([-1.0, 1.0, 1.0])
_OTHER = {"left": "right", "right": "left"}


def mirror_seg(seg: Seg) -> Seg:
    """The segment's left-right mirror image (x -> -x, sides swapped), before the body is
    solved: the mirrored clip is then solved on the real skeleton (whose left and right limbs
    differ by a few mm), so its planted feet stay exactly planted too."""
    ang = seg.pelvis * [1, -1, -1]
    feet = {
        _OTHER[s]: Foot(f.toe * _X, -f.yaw, f.pitch.copy(), f.planted.copy())
        for s, f in seg.feet.items()
    }
    arms = {_OTHER[s]: (t * _X, p * _X) for s, (t, p) in seg.arms.items()}
    ex, ez, eyaw = seg.end
    return Seg(
        seg.root * _X,
        -seg.yaw,
        ang,
        seg.spine * [1, -1, -1],
        seg.neck * [-1, 1],
        arms,
        feet,
        (-ex, ez, -eyaw),
        None if seg.free_height is None else seg.free_height.copy(),
    )
