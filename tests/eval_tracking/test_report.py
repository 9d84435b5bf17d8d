"""The evaluation's aggregation, alignment and selection against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from train.eval_tracking.lcm_stack import _nearest
from train.eval_tracking.report import (
    aggregate,
    align_reference,
    best_and_worst,
    failed_clip,
    write_json,
)
from train.metrics.tracking import ClipMetrics, record_metrics


def _clip(name, ok, jpe, kpe, frames=100, failed_at=None):
    return ClipMetrics(name, ok, jpe, kpe, kpe + 0.1, frames, failed_at)


def test_aggregate_overall_and_per_family():
    clips = [_clip("a", True, 0.1, 0.05), _clip("b", False, 0.3, 0.2, failed_at=50),
             _clip("c", True, 0.2, 0.07)]  # fmt: skip
    res = aggregate(clips, ["walk", "walk", "wave"])
    assert res["clips"] == 3
    assert res["success"] == pytest.approx(2 / 3)
    assert res["e_mpjpe"] == pytest.approx(0.2)
    assert res["e_mpkpe"] == pytest.approx((0.05 + 0.2 + 0.07) / 3)
    assert res["tracked"] == pytest.approx((1 + 0.5 + 1) / 3)
    assert res["e_mpkpe_success"] == pytest.approx(0.06)
    walk = res["families"]["walk"]
    assert walk["clips"] == 2 and walk["success"] == 0.5
    assert walk["e_mpjpe"] == pytest.approx(0.2) and walk["e_mpkpe"] == pytest.approx(0.125)
    assert res["families"]["wave"]["success"] == 1.0
    assert [r["family"] for r in res["per_clip"]] == ["walk", "walk", "wave"]
    with pytest.raises(ValueError):
        aggregate(clips, ["walk"])


def test_clip_that_never_ran_is_a_failure_and_json_stays_valid(tmp_path):
    c = failed_clip("x", 40)
    assert not c.success and c.failed_at == 0 and c.tracked == 0.0
    res = aggregate([c, _clip("y", True, 0.1, 0.1)], ["f", "g"])
    assert res["success"] == 0.5 and res["tracked"] == 0.5
    assert res["e_mpjpe"] == pytest.approx(0.1)  # over the clip that ran
    assert res["families"]["f"]["e_mpjpe"] is None
    assert res["per_clip"][0]["e_mpjpe"] is None  # NaN written as null
    write_json(res, tmp_path / "r.json")  # allow_nan=False: no NaN/inf reach the file


def test_best_and_worst():
    clips = [_clip("ok_big", True, 0.1, 0.09), _clip("fail_early", False, 0.2, 0.1,
             failed_at=10), _clip("ok_small", True, 0.1, 0.03), _clip("fail_late", False, 0.2,
             0.1, failed_at=90)]  # fmt: skip
    assert best_and_worst(clips) == (2, 1)


def _yaw_quat(yaw):
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def test_align_reference_moves_the_reference_to_the_robots_start():
    # reference: pelvis at (1, 2, 0.8) facing +x, key body 0.5 m ahead of it, moving +x
    t = np.arange(3)
    root_ref = np.stack([1.0 + 0.1 * t, np.full(3, 2.0), np.full(3, 0.8)], 1)
    kp_ref = (root_ref + [0.5, 0.0, 0.1])[:, None, :]
    # robot: starts at (0, 0, 0.75) facing +y (yaw 90 deg) and does the same motion turned
    root = np.stack([np.zeros(3), 0.1 * t, np.full(3, 0.75)], 1)
    kp = (root + [0.0, 0.5, 0.1])[:, None, :]
    q = np.zeros((3, 23))
    quat, quat_ref = np.tile(_yaw_quat(math.pi / 2), (3, 1)), np.tile(_yaw_quat(0.0), (3, 1))
    r = {"q": q, "q_ref": q, "kp": kp, "kp_ref": kp_ref, "root": root, "root_ref": root_ref,
         "quat": quat, "quat_ref": quat_ref}  # fmt: skip
    a = align_reference(r)
    # x, y follow the robot's start and heading; the reference's own height (0.8) stays
    np.testing.assert_allclose(a["root_ref"], root + [0.0, 0.0, 0.05], atol=1e-12)
    np.testing.assert_allclose(a["kp_ref"], kp + [0.0, 0.0, 0.05], atol=1e-12)
    np.testing.assert_allclose(a["quat_ref"], r["quat"], atol=1e-12)
    m = record_metrics("turned", a)
    assert m.success and m.e_mpkpe == pytest.approx(0.0, abs=1e-12)
    assert m.e_mpkpe_global == pytest.approx(0.05)


def test_nearest_sample():
    stamps = np.array([0.0, 10.0, 20.0, 30.0])
    assert _nearest(stamps, np.array([-5.0, 4.0, 6.0, 15.0, 29.0, 99.0])).tolist() == [
        0, 0, 1, 1, 3, 3
    ]  # fmt: skip


def test_host_line_flags_a_busy_host():
    from train.eval_tracking.report import host_line

    quiet = {"cpu_steal_pct": 0.4, "daemon_ticks": 9000, "daemon_missed_deadlines": 0}
    assert host_line(quiet) == "host: CPU steal 0.4 %, daemon missed 0 of 9000 deadlines"
    assert "busy host" in host_line({**quiet, "cpu_steal_pct": 20.0})
    assert "busy host" in host_line({**quiet, "daemon_missed_deadlines": 3})
    assert host_line(None) is None
