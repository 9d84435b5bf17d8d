"""Each reward term against a hand computation on a constructed state (one environment)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.g1_facts import G1, JOINT_ORDER
from sim.g1_model import build_g1_model, index_model, set_pose
from sim.geometry import quat_mul
from train.envs import rewards as rw
from train.envs.config import REWARD_TERMS, RewardConfig

C = RewardConfig()
J = JOINT_ORDER.index
KNEE, WAIST, L_ANKLE_P = J("left_knee_joint"), J("waist_yaw_joint"), J("left_ankle_pitch_joint")


def state() -> rw.RewardInputs:
    """Everything on the reference except the offsets each test reads."""
    q = G1.home_q.copy()
    q[KNEE] += 0.2  # 0.2 rad off the reference
    q[WAIST] += 0.1
    ref_q = G1.home_q.copy()
    dq = np.zeros(23)
    dq[KNEE] = 1.0
    kp = np.zeros((12, 3))
    ref_kp = np.zeros((12, 3))
    kp[2] = [0.1, 0.0, 0.0]  # left foot 10 cm off
    kp[7] = [0.0, 0.3, 0.4]  # left elbow 50 cm off
    tau = np.zeros(23)
    tau[KNEE] = 0.95 * G1.effort_limit[KNEE]
    act = np.zeros(23)
    act[L_ANKLE_P] = 2.0
    act[0] = 1.0
    ff = np.array([[0.0, 0.0, 601.5], [300.0, 0.0, 50.0]])  # 1st: |F| 601.5 N; 2nd stumbles
    return rw.RewardInputs(
        root_lin_vel=np.array([[1.0, 0.0, 0.0]]), ref_root_lin_vel=np.array([[0.5, 0.5, 0.0]]),
        root_ang_vel=np.array([[0.0, 0.0, 1.0]]), ref_root_ang_vel=np.zeros((1, 3)),
        root_pos=np.array([[0.0, 0.05, 0.75]]), ref_root_pos=np.array([[0.0, 0.0, 0.8]]),
        keybody_pos=kp[None], ref_keybody_pos=ref_kp[None],
        q=q[None], dq=dq[None], dq_prev=np.zeros((1, 23)), ref_q=ref_q[None],
        ref_dq=np.zeros((1, 23)), tau=tau[None], action=act[None],
        action_prev=np.zeros((1, 23)), foot_force=ff[None],
        air_time=np.array([[0.45, 0.1]]), touchdown=np.array([[True, False]]),
        ref_foot_contact=np.array([[True, True]]), foot_contact=np.array([[True, False]]),
        terminated=np.array([True]), dt=0.02,
    )  # fmt: skip


def _soft(j: int) -> tuple[float, float]:
    lo, hi = G1.q_lower[j], G1.q_upper[j]
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    return mid - 0.95 * half, mid + 0.95 * half


HAND = {
    # |v - v^|^2 = 0.5^2 + 0.5^2 = 0.5; sigma 0.5
    "root_vel": math.exp(-0.5 / 0.25),
    # u(v) = (1, 0); u(v^) = (0.5, 0.5)/|.| = (0.7071, 0.7071); |du|^2 = 2 - 2 cos 45
    "root_vel_dir": math.exp(-(2 - 2 * math.cos(math.pi / 4)) / 1.0),
    "root_ang_vel": math.exp(-1.0 / 1.0),
    # mean over 12 bodies of squared distance: (0.01 + 0.25) / 12; sigma 0.3
    "keypoint_pos": math.exp(-(0.26 / 12) / 0.09),
    # feet (bodies 2 and 5): (0.01 + 0) / 2; sigma 0.2
    "feet_pos": math.exp(-(0.005) / 0.04),
    # pelvis 5 cm left (and 5 cm lower: not counted); left foot 10 cm forward, right on its
    # reference: d - d^ = (-0.1, 0.05) and (0, 0.05); mean (0.0125 + 0.0025) / 2; sigma 0.05
    "pelvis_over_feet": math.exp(-0.0075 / 0.0025),
    # mean over 23 joints: (0.04 + 0.01) / 23; sigma 0.3
    "joint_pos": math.exp(-(0.05 / 23) / 0.09),
    # (1^2) / 23; sigma 2
    "joint_vel": math.exp(-(1 / 23) / 4.0),
    "torque_limits": 0.95 - 0.9,
    "termination": 1.0,
    "dof_acc": (1.0 / 0.02) ** 2,
    "dof_error": 0.2**2 + 0.1**2,
    "action_rate": 2.0**2 + 1.0**2,
    # reference moves at 0.707 m/s > 0.1: gate open; left touches down after 0.45 s
    "feet_air_time": 0.45 - 0.25,
    # gate open (as above); left in contact like the reference, right not: 1/2
    "feet_contact": 0.5,
    "feet_contact_force": 601.5 - 500.0,  # 2nd: |F| = 304 N < 500
    "stumble": 1.0,
    "waist_error": 0.1**2,
    "ankle_action": 2.0**2,
}


@pytest.mark.parametrize("term", sorted(HAND))
def test_term_matches_hand_computation(term):
    got = rw.TERMS[term](state(), C)
    assert got.shape == (1,)
    assert got[0] == pytest.approx(HAND[term], rel=1e-9, abs=1e-12)


def test_joint_limits_term():
    x = state()
    lo, hi = _soft(KNEE)
    x.q[0, KNEE] = hi + 0.03
    x.q[0, 0] = _soft(0)[0] - 0.02
    assert rw.joint_limits(x, C)[0] == pytest.approx(0.05, abs=1e-12)
    assert rw.joint_limits(state(), C)[0] == 0.0  # home and +0.2 are inside


def test_air_time_gate_closed_for_a_standing_reference():
    x = state()
    x.ref_root_lin_vel[:] = 0.0
    assert rw.feet_air_time(x, C)[0] == 0.0
    x.ref_foot_contact[0, 1] = False  # the reference lifts a foot: paid again
    assert rw.feet_air_time(x, C)[0] == pytest.approx(0.2)


def test_contact_match_gated_like_air_time():
    x = state()
    x.ref_root_lin_vel[:] = 0.0
    assert rw.feet_contact(x, C)[0] == 0.0  # standing reference: not paid
    x.ref_foot_contact[0, 1] = False  # the reference lifts the right foot, and so does the robot
    assert rw.feet_contact(x, C)[0] == 1.0


def test_total_is_dt_times_weighted_sum():
    total, terms = rw.compute(state(), C)
    assert set(terms) == set(REWARD_TERMS)
    w = C.weights()
    want = 0.02 * sum(w[k] * float(v[0]) for k, v in terms.items())
    assert total[0] == pytest.approx(want)
    assert w["termination"] == -200 and w["feet_pos"] == 12 and w["dof_acc"] == -3e-7


def test_perfect_tracking_scores_one():
    x = state()
    x.q[:] = x.ref_q
    x.dq[:] = 0
    x.keybody_pos[:] = x.ref_keybody_pos
    x.root_pos[:] = x.ref_root_pos
    x.root_lin_vel[:] = x.ref_root_lin_vel
    x.root_ang_vel[:] = x.ref_root_ang_vel
    for k in ("root_vel", "root_vel_dir", "root_ang_vel", "keypoint_pos", "feet_pos",
              "pelvis_over_feet", "joint_pos", "joint_vel"):  # fmt: skip
        assert rw.TERMS[k](x, C)[0] == pytest.approx(1.0)


def test_anchor_frame_forgives_drift_but_not_posture_or_height():
    """On the real model: the reference pose moved 0.4 m and turned 0.7 rad is, in the anchor
    frame, the reference (full key-point reward); in the world frame it is far off. A robot
    0.1 m lower than the reference stays 0.1 m off in both frames."""
    m = build_g1_model()
    d, ix = mujoco.MjData(m), index_model(m)
    q = G1.home_q.copy()
    q[KNEE] += 0.4
    q[J("left_shoulder_pitch_joint")] -= 0.8

    def bodies(pos, quat) -> np.ndarray:
        set_pose(m, d, ix, q=q, root_pos=np.array(pos), root_quat=np.array(quat))
        return d.xpos[ix.keybody_ids].copy()[None]

    ref_pos, ref_quat = [0.3, -0.2, 0.75], rw_quat(0.2, tilt=0.1)
    ref = bodies(ref_pos, ref_quat)
    moved_pos = [0.7, -0.2, 0.75]
    moved_quat = quat_mul(rw_quat(0.7), ref_quat)  # turned about the vertical
    moved = bodies(moved_pos, moved_quat)
    args = (np.array([ref_pos]), ref_quat[None], np.array([moved_pos]), moved_quat[None])
    aligned = rw.anchor_aligned(ref, *args)
    np.testing.assert_allclose(aligned, moved, atol=1e-9)
    x = state()
    x.keybody_pos, x.ref_keybody_pos = moved, aligned
    assert rw.keypoint_pos(x, C)[0] == pytest.approx(1.0)
    x.ref_keybody_pos = ref
    assert rw.keypoint_pos(x, C)[0] < 0.3
    low_pos = [0.7, -0.2, 0.65]
    low = bodies(low_pos, moved_quat)
    low_args = (np.array([ref_pos]), ref_quat[None], np.array([low_pos]), moved_quat[None])
    err = np.linalg.norm(low - rw.anchor_aligned(ref, *low_args), axis=-1)
    np.testing.assert_allclose(err, 0.1, atol=1e-9)


def test_pelvis_over_feet_pays_the_weight_shift_not_a_drift():
    """A whole body 0.3 m from its reference scores 1; a pelvis 5 cm off its place between
    the feet scores exp(-1), where the key-point kernel still pays 97 %."""
    x = state()
    x.keybody_pos[:] = x.ref_keybody_pos + np.array([0.3, -0.2, 0.0])
    x.root_pos[:] = x.ref_root_pos + np.array([0.3, -0.2, 0.0])
    assert rw.pelvis_over_feet(x, C)[0] == pytest.approx(1.0)
    x.keybody_pos[:] = x.ref_keybody_pos
    x.root_pos[:] = x.ref_root_pos + np.array([0.0, 0.05, 0.0])
    assert rw.pelvis_over_feet(x, C)[0] == pytest.approx(math.exp(-1.0))
    x.keybody_pos[:] = x.ref_keybody_pos + np.array([0.0, 0.05, 0.0])  # every body 5 cm off
    assert rw.keypoint_pos(x, C)[0] > 0.97


def rw_quat(yaw: float, tilt: float = 0.0) -> np.ndarray:
    """A w-x-y-z quaternion: yaw about z after a pitch ``tilt`` about y."""
    qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    qy = np.array([math.cos(tilt / 2), 0.0, math.sin(tilt / 2), 0.0])
    return quat_mul(qz, qy)
