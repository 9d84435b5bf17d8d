"""HumanML3D features <-> joints, on the real example clip and on synthetic edge cases."""

from __future__ import annotations

import numpy as np
import pytest

from sim.human_features import (
    FEATURE_GROUPS,
    bone_lengths,
    features_to_joints,
    joints_to_features,
    place_on_ground,
    qbetween,
    qrot,
)
from sim.human_skeleton import BONE_LENGTHS

CLIP = "012314"


@pytest.fixture
def example(shared_dir):
    d = shared_dir / "data" / "humanml3d_example"
    return np.load(d / "new_joint_vecs" / f"{CLIP}.npy"), np.load(d / "new_joints" / f"{CLIP}.npy")


def test_joints_recovered_from_features_match_new_joints(example):
    feats, joints = example
    rec = features_to_joints(feats)
    assert rec.shape == joints.shape == (170, 22, 3)
    assert np.abs(rec - joints).max() < 1e-5  # reached: 2.4e-7 m (float32)


def test_features_from_joints_match_stored_features(example):
    feats, joints = example
    # with the frame after the last row rebuilt from its velocities, every row comes back
    again = joints_to_features(features_to_joints(feats, with_next=True))
    assert again.shape == feats.shape
    tol = {
        "root_rot_vel": 1e-5,
        "root_lin_vel": 1e-5,
        "root_y": 1e-5,
        "ric": 1e-5,
        "rot": 2e-5,
        "local_vel": 1e-5,
        "foot_contact": 0.0,
    }
    for group, sl in FEATURE_GROUPS.items():
        assert np.abs(again[:, sl] - feats[:, sl]).max() <= tol[group], group


def test_features_from_stored_joints_alone(example):
    # new_joints lack the clip's last frame, which HumanML3D's 80-frame facing smoothing sees:
    # rows beyond its reach match tightly, the last ones within a centimetre
    feats, joints = example
    again = joints_to_features(joints)
    assert again.shape == (169, 263)
    err = np.abs(again - feats[:-1])
    assert err[:89].max() < 2e-5
    assert err[:, FEATURE_GROUPS["ric"]].max() < 0.01
    assert err[:, FEATURE_GROUPS["foot_contact"]].max() == 0.0


def test_bone_lengths_are_the_standard_skeleton(example):
    _, joints = example
    assert np.abs(bone_lengths(joints.astype(np.float64)) - BONE_LENGTHS).max() < 1e-5


def _turning(frames: int, total_turn: float, joints: np.ndarray) -> np.ndarray:
    """A standing pose turning about the vertical axis while walking forward."""
    yaw = np.linspace(0.0, total_turn, frames)
    q = np.stack([np.cos(yaw / 2), 0 * yaw, np.sin(yaw / 2), 0 * yaw], -1)
    pose = joints - joints[:1, :1] * [1, 0, 1]
    out = qrot(np.repeat(q[:, None], 22, axis=1), np.repeat(pose[:1], frames, axis=0))
    out[..., 2] += np.linspace(0, 2.0, frames)[:, None]
    return out


def test_turning_through_180_degrees_round_trips(example):
    # HumanML3D's root quaternion flips sign at 180 degrees; the features must not twist there
    _, joints = example
    j = place_on_ground(_turning(120, 2.5 * np.pi, joints.astype(np.float64)))
    rec = features_to_joints(joints_to_features(j, uniform=False), with_next=True)
    assert np.abs(rec - j).max() < 1e-4


def test_qbetween_opposite_vectors_is_a_half_turn():
    q = qbetween(np.array([[0.0, 0.0, 1.0]]), np.array([[0.0, 0.0, -1.0]]))
    assert np.allclose(qrot(q, np.array([[0.0, 0.0, 1.0]])), [[0.0, 0.0, -1.0]])


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="joints must be"):
        joints_to_features(np.zeros((10, 21, 3)))
    with pytest.raises(ValueError, match="features must be"):
        features_to_joints(np.zeros((10, 20)))
