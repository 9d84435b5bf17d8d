"""Safety monitors: each returns the reason the robot must go to damping, or None.

They look only at what a real controller has (lowstate, its own commands); never at sim
truth. The command shaping here (joint-range clamp, per-tick rate limit) is applied to every
command before it is checked against the robot's command contract and sent.
"""

from __future__ import annotations

import math

import numpy as np

from rgd.daemon.config import SafetyConfig
from rgd.robot import LowState
from sim.g1_facts import G1, G1Facts


def tilt_from_quat(q: np.ndarray) -> float:
    """Angle between the IMU z axis and world up (rad)."""
    w, x, y, z = (float(v) for v in q)
    up_z = 1.0 - 2.0 * (x * x + y * y)
    return math.acos(max(-1.0, min(1.0, up_z)))


class StateMonitor:
    """Checks one lowstate sample per control tick."""

    def __init__(self, cfg: SafetyConfig, period: float, facts: G1Facts = G1):
        self.cfg = cfg
        self.period = period
        self.facts = facts
        self.last_seq = -1
        self._saturated = np.zeros(facts.num_joints, dtype=np.int64)

    def reset(self) -> None:
        self.last_seq = -1
        self._saturated[:] = 0

    def stale(self, st: LowState | None, now: float) -> str | None:
        if st is None:
            return "stale state (no lowstate received)"
        age = now - st.rx_time
        if not age <= self.cfg.stale_ticks * self.period:  # NaN-safe
            return f"stale state ({age * 1e3:.0f} ms old)"
        if st.seq < self.last_seq:
            return f"stale state (out of order: seq {st.seq} after {self.last_seq})"
        self.last_seq = st.seq
        return None

    def check(self, st: LowState) -> str | None:
        f, c = self.facts, self.cfg
        for name in ("q", "dq", "tau_est", "imu_quat", "imu_gyro"):
            if not np.isfinite(getattr(st, name)).all():
                return f"nonfinite {name} in lowstate"
        tilt = tilt_from_quat(st.imu_quat)
        if tilt > c.fall_tilt_rad:
            return f"fall (tilt {tilt:.2f} rad > {c.fall_tilt_rad:.2f})"
        m = c.joint_limit_margin_rad
        out = np.flatnonzero((st.q < f.q_lower - m) | (st.q > f.q_upper + m))
        if out.size:
            return f"joint limit: {f.joint_names[out[0]]} at {st.q[out[0]]:.2f} rad"
        fast = np.flatnonzero(np.abs(st.dq) > f.velocity_limit * c.velocity_limit_scale)
        if fast.size:
            return f"velocity limit: {f.joint_names[fast[0]]} at {st.dq[fast[0]]:.1f} rad/s"
        sat = np.abs(st.tau_est) >= 0.98 * f.effort_limit
        self._saturated = np.where(sat, self._saturated + 1, 0)
        worst = int(np.argmax(self._saturated))
        if self._saturated[worst] >= c.torque_saturation_ticks:
            return (
                f"torque limit: {f.joint_names[worst]} saturated for {self._saturated[worst]} ticks"
            )
        return None


def shape_q_des(
    q_des: np.ndarray, prev: np.ndarray | None, max_step: float, facts: G1Facts = G1
) -> np.ndarray:
    """Clamp to the joint range and limit the change from the previous command."""
    q = np.clip(q_des, facts.q_lower, facts.q_upper)
    if prev is not None:
        q = prev + np.clip(q - prev, -max_step, max_step)
    return q
