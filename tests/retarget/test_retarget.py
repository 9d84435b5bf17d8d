"""Human -> G1 retargeting: frames, scaling, planted feet, limits, ground, PHC baseline."""

from __future__ import annotations

import numpy as np
import pytest

from sim.g1_facts import G1, KEY_BODIES
from sim.g1_motion import G1Motion
from sim.g1sim import G1Sim
from sim.retarget import human as hu
from sim.retarget.api import keybody_error, retarget
from sim.retarget.config import RetargetConfig
from sim.retarget.model import Kinematics, g1_dims
from tests.retarget import motions as mo
from train.retarget.metrics import foot_sliding

LH = KEY_BODIES.index("left_wrist_roll_rubber_hand")
LA, RA = KEY_BODIES.index("left_ankle_roll_link"), KEY_BODIES.index("right_ankle_roll_link")


@pytest.fixture(scope="module")
def walk() -> tuple[np.ndarray, G1Motion]:
    j = mo.walk(seconds=4.0)
    return j, retarget(j, 20.0, "fast", name="walk", captions=["a person walks forward"])


def test_frame_conversion_is_a_rotation():
    assert np.isclose(np.linalg.det(hu.H2R), 1.0)
    # HumanML3D forward (+Z), left (+X), up (+Y) -> robot +X, +Y, +Z
    np.testing.assert_allclose(hu.H2R @ [0, 0, 1], [1, 0, 0])
    np.testing.assert_allclose(hu.H2R @ [1, 0, 0], [0, 1, 0])
    np.testing.assert_allclose(hu.H2R @ [0, 1, 0], [0, 0, 1])


def test_resampled_to_50hz(walk):
    j, m = walk
    assert m.fps == 50.0
    assert m.num_frames == int((len(j) - 1) / 20.0 * 50.0) + 1
    assert m.name == "walk" and m.captions == ["a person walks forward"]


def test_walk_moves_forward_scaled_with_planted_feet(walk):
    j, m = walk
    human_dist = j[-1, 0, 2] - j[0, 0, 2]  # along HumanML3D +Z
    robot = m.root_pos[-1] - m.root_pos[0]
    scale = (g1_dims().thigh + g1_dims().shin) / (mo.THIGH + mo.SHIN)
    assert robot[0] == pytest.approx(scale * human_dist, rel=0.1)  # forward is +X
    assert abs(robot[1]) < 0.05
    # both feet are planted a good part of the time, alternately, and do not slide
    assert (m.foot_contact.mean(axis=0) > 0.4).all()
    assert (~m.foot_contact.all(axis=1)).sum() > 20  # single support phases exist
    assert foot_sliding(m) < 0.3  # cm per contact frame
    for k, kb in enumerate((LA, RA)):
        planted = m.keybody_pos[m.foot_contact[:, k], kb, 2]
        assert planted.max() < 0.06  # a planted ankle stays at ankle height


def test_joint_limits_respected(walk):
    _, m = walk
    assert (m.joint_pos >= G1.q_lower - 1e-9).all() and (m.joint_pos <= G1.q_upper + 1e-9).all()
    m.validate()
    assert np.isfinite(m.joint_vel).all() and np.abs(m.joint_vel).max() < 20.0


def test_kinematic_replay_in_g1sim_has_no_penetration(walk):
    _, m = walk
    sim = G1Sim()
    lows = []
    for t in range(0, m.num_frames, 3):
        sim.reset(q=m.joint_pos[t], root_pos=m.root_pos[t], root_quat=m.root_quat[t])
        lows.append(sim.lowest_point())
        np.testing.assert_allclose(sim.truth().keybody_pos, m.keybody_pos[t], atol=2e-5)
    assert min(lows) > -0.005  # m
    assert np.median(lows) < 0.01  # ... and it is on the ground, not floating


def test_key_bodies_follow_scaled_targets(walk):
    j, _ = walk
    m, tg = retarget(j, 20.0, "fast", return_targets=True)
    err = keybody_error(m, tg)
    assert err.mean() < 0.03 and np.percentile(err, 95) < 0.08


def test_left_arm_raise_lifts_the_g1_left_hand():
    j = mo.raise_left_arm()
    m = retarget(j, 20.0)
    hand = m.keybody_pos[:, LH]
    top = int(np.argmax(hand[:, 2]))
    assert hand[top, 2] - hand[0, 2] > 0.4
    assert hand[top, 1] > m.root_pos[top, 1]  # the robot's left is +Y
    assert top in range(len(hand) // 4, 3 * len(hand) // 4)


def test_standing_clip_is_still():
    m = retarget(mo.stand(seconds=2.0, sway=0.0))
    assert np.ptp(m.root_pos, axis=0).max() < 0.01
    assert m.foot_contact.all()
    assert np.abs(m.joint_vel).max() < 0.2


@pytest.mark.parametrize(
    "bad,match",
    [
        (np.full((30, 22, 3), np.nan), "NaN"),
        (np.zeros((30, 21, 3)), "shape"),
        (mo.stand()[:5], "frames"),
    ],
)
def test_bad_input_rejected(bad, match):
    with pytest.raises(hu.HumanMotionError, match=match):
        retarget(bad, 20.0)
    with pytest.raises(ValueError, match="setting"):
        retarget(mo.stand(), 20.0, setting="magic")


def test_phc_lowers_keypoint_error_vs_fast_and_its_start():
    j = mo.raise_left_arm(seconds=2.0)
    cfg = RetargetConfig(phc_iters=150)
    fast, tg = retarget(j, 20.0, "fast", cfg, return_targets=True)
    phc, _ = retarget(j, 20.0, "phc", cfg, return_targets=True)
    assert phc.meta["phc_loss_last"] < 0.8 * phc.meta["phc_loss_first"]
    assert keybody_error(phc, tg).mean() < keybody_error(fast, tg).mean()
    assert foot_sliding(phc) < 0.3
    home = retarget(j, 20.0, "phc", RetargetConfig(phc_iters=150, phc_init="home"))
    assert home.meta["phc_loss_last"] < 0.1 * home.meta["phc_loss_first"]


def test_real_humanml3d_clip(shared_dir):
    j = np.load(shared_dir / "data/humanml3d_example/new_joints/012314.npy")
    m, tg = retarget(j, 20.0, "fast", return_targets=True)
    assert m.num_frames == 423
    err = keybody_error(m, tg)
    assert err.mean() < 0.04
    assert foot_sliding(m) < 0.2
    low = Kinematics().trajectory(m.root_pos, m.root_quat, m.joint_pos)["lowest"]
    assert low.min() > -1e-3
