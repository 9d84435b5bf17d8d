"""Tracking metric functions against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from train.metrics.tracking import (
    action_smoothness,
    clip_metrics,
    e_mpjpe,
    e_mpkpe,
    e_mpkpe_global,
    failure_frame,
    keybody_deviation,
    root_pitch,
    summarize,
)

UP = np.array([1.0, 0.0, 0.0, 0.0])


def pitched(angle: float) -> np.ndarray:
    return np.array([math.cos(angle / 2), 0.0, math.sin(angle / 2), 0.0])


def test_e_mpjpe():
    q = np.zeros((2, 3))
    q_ref = np.array([[0.1, -0.2, 0.0], [0.0, 0.0, 0.3]])
    assert e_mpjpe(q, q_ref) == pytest.approx((0.1 + 0.2 + 0.3) / 6)


def test_e_mpkpe_is_root_relative():
    kp_ref = np.zeros((1, 2, 3))
    kp = np.array([[[1.0, 0.0, 0.0], [1.0, 0.3, 0.4]]])  # body 2 is 0.5 m off after the shift
    root, root_ref = np.array([[1.0, 0.0, 0.0]]), np.zeros((1, 3))
    assert e_mpkpe(kp, kp_ref, root, root_ref) == pytest.approx(0.25)
    # globally: |(1,0,0)| = 1 and |(1,.3,.4)| = sqrt(1.25)
    assert e_mpkpe_global(kp, kp_ref) == pytest.approx((1 + math.sqrt(1.25)) / 2)


def test_deviation_and_failure_frame():
    kp_ref = np.zeros((4, 2, 3))
    kp = np.zeros((4, 2, 3))
    kp[1, 0] = [0.6, 0.0, 0.0]  # mean 0.3: fine
    kp[2, :] = [0.0, 0.0, 0.55]  # mean 0.55 > 0.5: fails here
    np.testing.assert_allclose(keybody_deviation(kp, kp_ref), [0, 0.3, 0.55, 0])
    p = np.zeros(4)
    assert failure_frame(kp, kp_ref, p, p) == 2
    assert failure_frame(kp, kp_ref, p, p, max_deviation_m=0.6) is None


def test_pitch_failure_is_relative_to_the_reference():
    assert root_pitch(np.stack([pitched(0.4), UP]))[0] == pytest.approx(0.4)
    kp = np.zeros((3, 1, 3))
    pitch = np.array([0.0, 1.2, 1.2])
    assert failure_frame(kp, kp, pitch, np.zeros(3)) == 1  # 1.2 rad off an upright reference
    assert failure_frame(kp, kp, pitch, np.array([0.0, 0.9, 1.0])) is None  # a flip, followed


def test_clip_metrics_average_up_to_the_failure():
    t = 4
    q, q_ref = np.zeros((t, 1)), np.zeros((t, 1))
    q[:, 0] = [0.1, 0.1, 5.0, 5.0]  # huge errors only after the fall
    kp_ref = np.zeros((t, 1, 3))
    kp = np.zeros((t, 1, 3))
    kp[2:, 0, 2] = -0.7  # fell at frame 2
    root = np.zeros((t, 3))
    quat = np.tile(UP, (t, 1))
    m = clip_metrics("c", q, q_ref, kp, kp_ref, root, root, quat, quat)
    assert not m.success and m.failed_at == 2 and m.frames == 4
    assert m.e_mpjpe == pytest.approx(0.1)
    ok = clip_metrics("d", q[:2], q_ref[:2], kp[:2], kp_ref[:2], root[:2], root[:2],
                      quat[:2], quat[:2])  # fmt: skip
    assert ok.success and ok.failed_at is None
    s = summarize([m, ok])
    assert s["clips"] == 2 and s["success"] == 0.5
    assert m.tracked == 0.5 and s["tracked"] == pytest.approx(0.75)
    assert s["e_mpjpe"] == pytest.approx(0.1) and s["e_mpjpe_success"] == pytest.approx(0.1)


def test_action_rate_and_jerk_by_hand_up_to_the_failure():
    # one joint: 0, 0.1, 0.3, 0.3 -> |diff| 0.1, 0.2, 0 (rate 0.1); |diff2| 0.1, 0.2 (jerk 0.15)
    q_des = np.array([[0.0], [0.1], [0.3], [0.3]])
    assert action_smoothness(q_des) == pytest.approx({"action_rate": 0.1, "action_jerk": 0.15})
    assert action_smoothness(q_des[:2]) == {"action_rate": pytest.approx(0.1), "action_jerk": None}
    assert action_smoothness(None) == {"action_rate": None, "action_jerk": None}
    t = 6
    z, quat = np.zeros((t, 1)), np.tile(UP, (t, 1))
    kp = np.zeros((t, 1, 3))
    kp[4:, 0, 2] = -0.7  # fell at frame 4: the commands of ticks 0-2 count (frames 1-3)
    cmd = np.array([[0.0], [0.1], [0.3], [5.0], [-5.0]])
    m = clip_metrics("c", z, z, kp, np.zeros_like(kp), z.repeat(3, 1), z.repeat(3, 1), quat,
                     quat, q_des=cmd)  # fmt: skip
    assert m.failed_at == 4
    assert (m.action_rate, m.action_jerk) == pytest.approx((0.15, 0.1))
    plain = clip_metrics("d", z, z, kp, np.zeros_like(kp), z.repeat(3, 1), z.repeat(3, 1),
                         quat, quat)  # fmt: skip
    s = summarize([m, plain])
    assert s["action_rate"] == pytest.approx(0.15) and s["action_jerk"] == pytest.approx(0.1)
    assert summarize([plain])["action_jerk"] is None
