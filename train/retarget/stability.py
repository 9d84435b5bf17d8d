"""The motion filter of the paper's teacher recipe (DESIGN.md, "Training the teacher").

A frame is stable when the ground distance between the projected centre of mass (or the
kinematic zero-moment point) and the centre of pressure is below a threshold. Of a kinematic
reference the CoP is not measured, so it is taken as the point of the support polygon (the
convex hull of the sole points touching the ground) nearest to the projected CoM: the ground
reaction can act anywhere inside that polygon and nowhere else, so the distance is zero over
the feet and grows as the body leans out of its support. A frame with no foot on the ground
(flight) has no CoP and counts as unstable. A clip is kept if its first and last frames are
stable and its longest unstable run is shorter than ``max_unstable_frames``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d

from sim.g1_motion import G1Motion
from sim.retarget import human as hu
from sim.retarget.model import Kinematics
from train.retarget.config import StabilityConfig

G = 9.81


DIRECTIONS = 360  # support-function directions: distance error < d * (1 - cos 0.5 deg)


def hull_distance(x: np.ndarray, pts: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Per frame, the distance from ``x`` (T,2) to the convex hull of the ``valid`` points of
    ``pts`` (T,K,2): 0 inside, inf when no point is valid. Uses the support function: for a
    point outside a convex set, its distance is max over unit u of u.x - max_p u.p."""
    ang = np.linspace(0.0, 2 * np.pi, DIRECTIONS, endpoint=False)
    u = np.stack([np.cos(ang), np.sin(ang)])  # (2, D)
    h = np.where(valid[..., None], pts @ u, -np.inf).max(axis=1)  # (T, D)
    d = np.maximum((x @ u - h).max(axis=1), 0.0)
    return np.where(valid.any(axis=1), d, np.inf)


def ground_points(m: G1Motion, cfg: StabilityConfig, com: np.ndarray) -> np.ndarray:
    """(T,2) the point whose distance to the support is judged: projected CoM or ZMP."""
    if cfg.point == "com":
        return com[:, :2]
    c = gaussian_filter1d(com, cfg.zmp_smooth, axis=0, mode="nearest") if cfg.zmp_smooth else com
    acc = np.gradient(np.gradient(c, 1.0 / m.fps, axis=0), 1.0 / m.fps, axis=0)
    den = G + acc[:, 2:3]
    zmp = c[:, :2] - c[:, 2:3] / np.maximum(den, 1e-3) * acc[:, :2]
    # near free fall the ZMP is undefined (and there is no support anyway): use the CoM
    return np.where(den > 0.1 * G, zmp, c[:, :2])


def support_distance(
    m: G1Motion, cfg: StabilityConfig, kin: Kinematics | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per frame: ground distance CoM(or ZMP)-CoP (m, inf in flight), and the CoM (T,3)."""
    kin = kin or Kinematics()
    tr = kin.trajectory(m.root_pos, m.root_quat, m.joint_pos)
    pts = ground_points(m, cfg, tr["com"])
    sole = tr["soles"].reshape(m.num_frames, -1, 3)
    dist = hull_distance(pts, sole[..., :2], sole[..., 2] < cfg.sole_height)
    return dist, tr["com"]


@dataclass
class StabilityReport:
    """The verdict on one clip, with the numbers behind it."""

    name: str
    kept: bool
    reason: str
    frames: int
    unstable_frames: int
    longest_run: int
    longest_run_start: int
    distance: np.ndarray = field(repr=False)

    @property
    def kind(self) -> str:
        """Short reason class, for counting: kept / first_frame / last_frame / unstable_run."""
        return "kept" if self.kept else self.reason.split(":")[0]

    def summary(self) -> dict:
        d = self.distance[np.isfinite(self.distance)]
        return {
            "name": self.name, "kept": self.kept, "reason": self.reason,
            "frames": self.frames, "unstable_frames": self.unstable_frames,
            "longest_unstable_run": self.longest_run,
            "max_distance_m": float(d.max()) if d.size else None,
        }  # fmt: skip


def _fmt(d: float) -> str:
    return "no foot on the ground" if not np.isfinite(d) else f"CoM-CoP {d:.3f} m"


def check_stability(
    m: G1Motion, cfg: StabilityConfig | None = None, kin: Kinematics | None = None
) -> StabilityReport:
    """Judge one motion (see the module docstring for the rule)."""
    cfg = cfg or StabilityConfig()
    dist, _ = support_distance(m, cfg, kin)
    unstable = ~(dist < cfg.threshold)
    rs = hu.runs(unstable)
    a, b = max(rs, key=lambda r: r[1] - r[0]) if rs else (0, 0)
    reason = ""
    if unstable[0]:
        reason = f"first_frame: first frame unstable ({_fmt(dist[0])} >= {cfg.threshold} m)"
    elif unstable[-1]:
        reason = f"last_frame: last frame unstable ({_fmt(dist[-1])} >= {cfg.threshold} m)"
    elif b - a >= cfg.max_unstable_frames:
        reason = (
            f"unstable_run: {b - a} unstable frames in a row ({(b - a) / m.fps:.2f} s, from "
            f"frame {a}), limit {cfg.max_unstable_frames}"
        )
    return StabilityReport(
        name=m.name, kept=not reason, reason=reason, frames=m.num_frames,
        unstable_frames=int(unstable.sum()), longest_run=b - a, longest_run_start=a,
        distance=dist,
    )  # fmt: skip


def summarize(reports: list[StabilityReport]) -> dict:
    """How many clips the filter keeps and drops, and why."""
    kinds = Counter(r.kind for r in reports)
    return {
        "clips": len(reports),
        "kept": kinds.pop("kept", 0),
        "dropped": sum(kinds.values()),
        "dropped_by_reason": dict(sorted(kinds.items())),
        "dropped_clips": {r.name: r.reason for r in reports if not r.kept},
    }
