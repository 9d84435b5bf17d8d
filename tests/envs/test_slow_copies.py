"""Slowed copies of gait clips: the same path at a lower speed, and only where asked."""

from __future__ import annotations

import numpy as np
import pytest

from sim.g1_motion import MotionFileError
from tests.envs.motions import squat, wave
from train.envs.motion_lib import MotionLibrary, time_scaled, with_slowed_copies
from train.teacher.config import SlowCopiesConfig, TeacherTrainConfig


def test_half_speed_passes_every_frame_twice_as_late_at_half_the_velocity():
    m = squat(2.0)
    s = time_scaled(m, 0.5)
    assert s.num_frames == 2 * (m.num_frames - 1) + 1 and s.fps == m.fps
    for k in ("root_pos", "joint_pos", "keybody_pos"):  # every second frame is the original
        np.testing.assert_allclose(getattr(s, k)[::2], getattr(m, k), atol=1e-12)
    mid = 0.5 * (m.joint_pos[:-1] + m.joint_pos[1:])  # and between them, the midpoint
    np.testing.assert_allclose(s.joint_pos[1::2], mid, atol=1e-12)
    np.testing.assert_allclose(s.joint_vel[::2], 0.5 * m.joint_vel, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(s.root_quat, axis=1), 1.0, atol=1e-12)
    assert np.array_equal(s.foot_contact[::2], m.foot_contact)
    s.validate()  # within the joint limits, as interpolation between valid frames must be
    assert s.name == f"{m.name}@0.5x" and s.meta["speed"] == 0.5
    assert s.meta["family"] == m.meta["family"] and s.captions == m.captions
    lib, slow = MotionLibrary.from_motions([m]), MotionLibrary.from_motions([s])
    np.testing.assert_allclose(slow.root_lin_vel[::2], 0.5 * lib.root_lin_vel, atol=1e-3)


def test_copies_only_of_the_named_families():
    motions = [squat(1.0), wave(1.0)]
    out = with_slowed_copies(motions, (0.5, 0.75), ("squat",))
    assert [m.name for m in out] == ["squat", "wave", "squat@0.5x", "squat@0.75x"]
    assert with_slowed_copies(motions, (), ("squat",)) is motions
    with pytest.raises(MotionFileError, match="walk_forward.*families present: squat, wave"):
        with_slowed_copies(motions, (0.5,), ("walk_forward",))


@pytest.mark.parametrize("speed", [0.0, 1.0, 1.5])
def test_a_speed_outside_zero_one_is_refused(speed):
    with pytest.raises(ValueError, match="speeds"):
        SlowCopiesConfig(speeds=(speed,))
    with pytest.raises(ValueError, match="speed"):
        time_scaled(squat(1.0), speed if speed != 1.0 else 1.5)


def test_off_by_default():
    assert TeacherTrainConfig().slow_copies.speeds == ()
