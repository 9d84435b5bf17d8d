"""Tracking metrics as the paper reports them (DESIGN.md, "Metrics"), on recorded trajectories.

Per clip, from the robot's and the reference's per-frame arrays:

* success: the clip fails if the mean key-body deviation ``mean_k |p_k - p^_k|`` (world
  positions, m) exceeds ``max_deviation_m`` (0.5) at any frame, or if the root pitch strays
  from the reference's by more than ``max_pitch_rad`` at any frame (relative to the reference,
  so a backflip's own pitch is not a failure).
* E_mpjpe: mean absolute joint position error ``mean_t mean_j |q - q^|`` (rad).
* E_mpkpe: mean per-key-body position error relative to the root,
  ``mean_t mean_k |(p_k - r) - (p^_k - r^)|`` (m), r the pelvis position; the global variant
  (no root subtraction) is reported as ``e_mpkpe_global``.

* action rate and action jerk: where the record holds the commanded joint targets
  ``q_des`` (one row per 20 ms tick), ``mean_t mean_j |Δq_des|`` and ``mean_t mean_j
  |Δ²q_des|`` (rad per tick): how far the targets move each tick, and how much of that is
  chatter rather than motion (not in the paper; a real G1's motors feel the second).

Errors are averaged over the frames tracked up to the failure (all frames for a success).
``summarize`` averages clips: success rate, the mean share of each clip tracked before its
failure (``tracked``), and mean errors over all clips (and over the successful ones,
``*_success``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

MAX_DEVIATION_M = 0.5
MAX_PITCH_RAD = 1.0


def keybody_deviation(kp: np.ndarray, kp_ref: np.ndarray) -> np.ndarray:
    """(T, K, 3) x2 -> (T,) mean key-body distance (m)."""
    return np.linalg.norm(np.asarray(kp) - np.asarray(kp_ref), axis=-1).mean(-1)


def root_pitch(quat: np.ndarray) -> np.ndarray:
    """(T, 4) w-x-y-z -> (T,) pitch (ZYX Euler, rad)."""
    w, x, y, z = np.moveaxis(np.asarray(quat, dtype=np.float64), -1, 0)
    return np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))


def failure_frame(
    kp: np.ndarray,
    kp_ref: np.ndarray,
    pitch: np.ndarray,
    pitch_ref: np.ndarray,
    max_deviation_m: float = MAX_DEVIATION_M,
    max_pitch_rad: float = MAX_PITCH_RAD,
) -> int | None:
    """The first frame that fails the success test, or None."""
    bad = keybody_deviation(kp, kp_ref) > max_deviation_m
    bad |= np.abs(np.asarray(pitch) - np.asarray(pitch_ref)) > max_pitch_rad
    idx = np.flatnonzero(bad)
    return int(idx[0]) if idx.size else None


def e_mpjpe(q: np.ndarray, q_ref: np.ndarray) -> float:
    """Mean absolute joint position error (rad) over (T, J)."""
    return float(np.abs(np.asarray(q) - np.asarray(q_ref)).mean())


def e_mpkpe(kp: np.ndarray, kp_ref: np.ndarray, root: np.ndarray, root_ref: np.ndarray) -> float:
    """Root-relative mean per-key-body position error (m) over (T, K, 3)."""
    rel = np.asarray(kp) - np.asarray(root)[:, None, :]
    rel_ref = np.asarray(kp_ref) - np.asarray(root_ref)[:, None, :]
    return float(np.linalg.norm(rel - rel_ref, axis=-1).mean())


def e_mpkpe_global(kp: np.ndarray, kp_ref: np.ndarray) -> float:
    return float(keybody_deviation(kp, kp_ref).mean())


@dataclass
class ClipMetrics:
    name: str
    success: bool
    e_mpjpe: float
    e_mpkpe: float
    e_mpkpe_global: float
    frames: int
    failed_at: int | None
    action_rate: float | None = None
    action_jerk: float | None = None

    @property
    def tracked(self) -> float:
        """Share of the clip tracked before the failure (1 for a success)."""
        return 1.0 if self.failed_at is None else self.failed_at / max(1, self.frames)

    def to_dict(self) -> dict:
        return asdict(self)


def clip_metrics(
    name: str,
    q: np.ndarray,
    q_ref: np.ndarray,
    kp: np.ndarray,
    kp_ref: np.ndarray,
    root_pos: np.ndarray,
    root_pos_ref: np.ndarray,
    root_quat: np.ndarray,
    root_quat_ref: np.ndarray,
    max_deviation_m: float = MAX_DEVIATION_M,
    max_pitch_rad: float = MAX_PITCH_RAD,
    q_des: np.ndarray | None = None,
) -> ClipMetrics:
    """Metrics of one tracked clip; all arrays are per frame, aligned. ``q_des``: the
    targets commanded at frames 0, 1, ... (the robot reaches frame k + 1 on the k-th)."""
    fail = failure_frame(
        kp, kp_ref, root_pitch(root_quat), root_pitch(root_quat_ref), max_deviation_m,
        max_pitch_rad,
    )  # fmt: skip
    n = len(q) if fail is None else max(1, fail)
    s = slice(0, n)
    return ClipMetrics(
        name=name,
        success=fail is None,
        e_mpjpe=e_mpjpe(q[s], q_ref[s]),
        e_mpkpe=e_mpkpe(kp[s], kp_ref[s], root_pos[s], root_pos_ref[s]),
        e_mpkpe_global=e_mpkpe_global(kp[s], kp_ref[s]),
        frames=len(q),
        failed_at=fail,
        **action_smoothness(None if q_des is None else np.asarray(q_des)[: n - 1]),
    )


def action_smoothness(q_des: np.ndarray | None) -> dict[str, float | None]:
    """``action_rate`` and ``action_jerk`` (rad per tick) of (T, J) commanded targets; None
    where there are too few ticks (or no targets recorded)."""
    ticks = 0 if q_des is None else len(q_des)

    def mean_diff(order: int) -> float | None:
        return float(np.abs(np.diff(q_des, order, axis=0)).mean()) if ticks > order else None

    return {"action_rate": mean_diff(1), "action_jerk": mean_diff(2)}


def record_metrics(name: str, r: dict[str, np.ndarray]) -> ClipMetrics:
    """``clip_metrics`` of a record (``train.teacher.evaluate.record_clips``' per-clip dict,
    or one read back from an LCM session log)."""
    return clip_metrics(name, r["q"], r["q_ref"], r["kp"], r["kp_ref"], r["root"],
                        r["root_ref"], r["quat"], r["quat_ref"], q_des=r.get("q_des"))  # fmt: skip


def summarize(clips: list[ClipMetrics]) -> dict:
    """Success rate and mean errors over clips (and over successful clips)."""
    if not clips:
        return {"clips": 0}
    ok = [c for c in clips if c.success]
    out: dict = {"clips": len(clips), "success": len(ok) / len(clips)}
    out["tracked"] = float(np.mean([c.tracked for c in clips]))
    for k in ("e_mpjpe", "e_mpkpe", "e_mpkpe_global"):
        out[k] = float(np.mean([getattr(c, k) for c in clips]))
        out[f"{k}_success"] = float(np.mean([getattr(c, k) for c in ok])) if ok else None
    for k in ("action_rate", "action_jerk"):
        v = [getattr(c, k) for c in clips if getattr(c, k) is not None]
        out[k] = float(np.mean(v)) if v else None
    return out
