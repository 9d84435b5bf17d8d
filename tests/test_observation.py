"""The observation layout: dimensions, order, scales, history."""

from __future__ import annotations

import math

import numpy as np
import pytest

from policies.observation import (
    HISTORY_DIM,
    PROPRIO_DIM,
    SLICES,
    History,
    action_to_q,
    proprio,
    q_to_action,
    quat_to_rpy,
)
from sim.g1_facts import G1


def quat_from_rpy(r, p, y):
    cr, sr, cp, sp = math.cos(r / 2), math.sin(r / 2), math.cos(p / 2), math.sin(p / 2)
    cy, sy = math.cos(y / 2), math.sin(y / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def test_dims():
    assert PROPRIO_DIM == 75 and HISTORY_DIM == 750
    assert SLICES["joint_pos_rel"] == slice(0, 23)
    assert SLICES["roll_pitch_yaw"] == slice(72, 75)


@pytest.mark.parametrize("rpy", [(0.1, -0.2, 0.3), (0.0, 0.0, -3.0), (-0.5, 0.4, 1.5)])
def test_rpy_roundtrip(rpy):
    np.testing.assert_allclose(quat_to_rpy(quat_from_rpy(*rpy)), rpy, atol=1e-12)


def test_proprio_values():
    rng = np.random.default_rng(0)
    q = G1.home_q + rng.normal(0, 0.1, 23)
    dq, a, w = rng.normal(0, 1, 23), rng.normal(0, 1, 23), rng.normal(0, 1, 3)
    o = proprio(q, dq, a, w, quat_from_rpy(0.1, 0.2, 0.5), yaw_ref=0.4)
    assert o.dtype == np.float32 and o.shape == (75,)
    np.testing.assert_allclose(o[SLICES["joint_pos_rel"]], q - G1.home_q, rtol=1e-6)
    np.testing.assert_allclose(o[SLICES["joint_vel"]], dq * 0.05, rtol=1e-6)
    np.testing.assert_allclose(o[SLICES["last_action"]], a, rtol=1e-6)
    np.testing.assert_allclose(o[SLICES["root_ang_vel"]], w * 0.25, rtol=1e-6)
    np.testing.assert_allclose(o[SLICES["roll_pitch_yaw"]], [0.1, 0.2, 0.1], atol=1e-6)


def test_history_fills_then_shifts_oldest_first():
    h = History()
    first = np.full(75, 1.0, dtype=np.float32)
    flat = h.push(first)
    assert flat.shape == (750,) and np.all(flat == 1.0)
    flat = h.push(np.full(75, 2.0, dtype=np.float32))
    assert np.all(flat[:675] == 1.0) and np.all(flat[675:] == 2.0)
    h.reset()
    assert np.all(h.push(np.zeros(75, dtype=np.float32)) == 0.0)


def test_action_mapping_inverse():
    a = np.linspace(-1, 1, 23)
    np.testing.assert_allclose(q_to_action(action_to_q(a)), a)
