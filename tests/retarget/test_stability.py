"""The stability filter: CoM vs support polygon; first/last frame and longest unstable run."""

from __future__ import annotations

import numpy as np
import pytest

from sim.g1_facts import G1
from sim.g1_model import home_qpos
from sim.g1_motion import G1Motion
from sim.retarget.api import retarget
from sim.retarget.model import Kinematics
from tests.retarget import motions as mo
from train.retarget.config import StabilityConfig
from train.retarget.stability import check_stability, hull_distance, summarize

ANKLE_PITCH = [G1.joint_index("left_ankle_pitch_joint"), G1.joint_index("right_ankle_pitch_joint")]


def lean_motion(pitch: np.ndarray, lift: np.ndarray | None = None, name: str = "lean"):
    """Home pose tilted forward by ``pitch`` (rad, per 50 Hz frame) about the ankles, feet
    kept flat by the ankle joints: the support stays, the CoM moves out over the toes."""
    kin = Kinematics()
    q0 = home_qpos()
    kin.set(q0[:3], q0[3:7], q0[7:])
    ankle = kin.data.xpos[kin.foot_ids].mean(axis=0)
    t = len(pitch)
    quat = np.stack([np.cos(pitch / 2), 0 * pitch, np.sin(pitch / 2), 0 * pitch], axis=1)
    c, s = np.cos(pitch), np.sin(pitch)
    rel = q0[:3] - ankle
    pos = ankle + np.stack(
        [c * rel[0] + s * rel[2], 0 * pitch + rel[1], -s * rel[0] + c * rel[2]], 1
    )
    if lift is not None:
        pos[:, 2] += lift
    q = np.tile(q0[7:], (t, 1))
    q[:, ANKLE_PITCH] -= pitch[:, None]
    tr = kin.trajectory(pos, quat, q)
    on = tr["soles"][..., 2].min(axis=-1) < 0.03
    return G1Motion(pos, quat, q, np.gradient(q, 0.02, axis=0), tr["keybody_pos"], on, name=name)


def profile(hold_s: float, angle: float = 0.45, start_leaned: bool = False) -> np.ndarray:
    ramp = np.linspace(0.0, angle, 25)
    mid = np.full(int(hold_s * 50), angle)
    a = np.concatenate([[0.0] * 20, ramp, mid, ramp[::-1], [0.0] * 20])
    return np.concatenate([mid[:10], a[20:]]) if start_leaned else a


def test_hull_distance():
    sq = np.array([[[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [9, 9]]], float)
    ok = np.array([[True] * 5 + [False]])  # the far point is not on the ground
    d = lambda x, pts=sq, v=ok: float(hull_distance(np.array([x], float), pts, v)[0])  # noqa: E731
    assert d([0.5, 0.5]) == 0.0 and d([0.0, 1.0]) == 0.0
    assert d([2.0, 0.5]) == pytest.approx(1.0, rel=1e-3)
    assert d([2.0, 2.0]) == pytest.approx(np.sqrt(2), rel=1e-3)
    seg = np.array([[[0, 0], [1, 0]]], float)
    assert d([0.5, 0.3], seg, np.ones((1, 2), bool)) == pytest.approx(0.3, rel=1e-3)
    assert d([0.0, 0.0], seg, np.zeros((1, 2), bool)) == np.inf


def test_lean_keeps_feet_flat_and_moves_com_out():
    m = lean_motion(profile(1.0))
    assert m.foot_contact.all()  # the support never changes ...
    r = check_stability(m)
    assert r.distance[0] == 0.0 and r.distance.max() > 0.15  # ... but the CoM leaves it


def test_standing_clip_is_kept():
    m = retarget(mo.stand(seconds=3.0), 20.0, name="stand")
    r = check_stability(m)
    assert r.kept and r.reason == "" and r.unstable_frames == 0
    assert r.distance.max() < 0.01


def test_retargeted_walk_is_kept():
    m = retarget(mo.walk(seconds=4.0), 20.0, name="walk")
    r = check_stability(m)
    assert r.kept, r.reason
    assert r.longest_run < 100


def test_long_lean_is_dropped_short_lean_kept():
    long = check_stability(lean_motion(profile(3.0), name="long"))
    assert not long.kept and long.kind == "unstable_run"
    assert long.longest_run >= 150 and "unstable frames in a row" in long.reason
    short = check_stability(lean_motion(profile(1.0), name="short"))
    assert short.kept and 0 < short.longest_run < 100


def test_first_and_last_frame_rules():
    first = check_stability(lean_motion(profile(1.0, start_leaned=True)))
    assert not first.kept and first.kind == "first_frame"
    n = len(profile(0.5))
    lift = np.zeros(n)
    lift[-10:] = 0.3  # ends in the air: no support, no CoP
    last = check_stability(lean_motion(profile(0.5), lift=lift))
    assert not last.kept and last.kind == "last_frame" and "no foot" in last.reason


def test_threshold_and_zmp_are_configurable():
    m = lean_motion(profile(3.0))
    assert check_stability(m, StabilityConfig(threshold=0.5)).kept
    assert check_stability(m, StabilityConfig(max_unstable_frames=1000)).kept
    assert not check_stability(m, StabilityConfig(point="zmp")).kept


def test_summary_counts_reasons():
    reps = [
        check_stability(lean_motion(profile(3.0), name="long")),
        check_stability(lean_motion(profile(1.0), name="short")),
        check_stability(lean_motion(profile(1.0, start_leaned=True), name="first")),
    ]
    s = summarize(reps)
    assert s["clips"] == 3 and s["kept"] == 1 and s["dropped"] == 2
    assert s["dropped_by_reason"] == {"first_frame": 1, "unstable_run": 1}
    assert set(s["dropped_clips"]) == {"long", "first"}
