"""TrackingEnv: reference-state initialization, observations, steps, terminations, NaN."""

from __future__ import annotations

import numpy as np
import pytest

from policies.observation import HISTORY_DIM, History, proprio, quat_to_rpy
from sim.g1_facts import G1
from sim.geometry import rpy
from train.envs.config import DRConfig, RewardConfig, TerminationConfig, TrackingEnvConfig
from train.envs.observations import BatchHistory
from train.envs.tracking_env import NonFiniteError, TrackingEnv


def make(lib, **kw) -> TrackingEnv:
    base = {"num_envs": 3, "nthread": 1, "dr": DRConfig(enabled=False)}
    return TrackingEnv(TrackingEnvConfig(**{**base, **kw}), lib)


def test_rsi_matches_the_reference_frame(lib):
    env = make(lib, num_envs=3)
    env.set_fixed_starts([(0, 10), (1, 37), (2, 80)])
    env.reset()
    s, r, ix = env.batch.gather(), env.ref(0), env.batch.idx
    np.testing.assert_allclose(s["qpos"][:, ix.qpos_adr], r["q"], atol=1e-12)
    np.testing.assert_allclose(s["qvel"][:, ix.dof_adr], r["dq"], atol=1e-12)
    np.testing.assert_allclose(s["qpos"][:, 0:3], r["root_pos"], atol=1e-6)
    np.testing.assert_allclose(s["qpos"][:, 3:7], r["root_quat"], atol=1e-6)
    np.testing.assert_allclose(s["keybody_pos"], r["keybody"], atol=1e-5)
    assert list(env.frame) == [10, 37, 80]
    # the command in force is the reference pose (no stand-mode pull towards home)
    np.testing.assert_allclose(env.q_des, r["q"])
    # privileged differences are zero at the reference state
    priv = env.obs[:, 5 * 75 : 5 * 75 + 62]
    assert np.abs(priv[:, :59]).max() < 1e-4
    env.close()


def test_stand_start_is_home_at_rest_where_the_clip_starts_facing_its_heading(lib):
    """``start_pose="stand"``: as a motion starts under rgd serve, from a robot standing
    still, not from the clip's first frame; with home held it stays standing."""
    env = make(lib, num_envs=2, start_pose="stand")
    env.set_fixed_starts([(0, 0), (1, 37)])
    env.reset()
    s, r, ix = env.batch.gather(), env.ref(0), env.batch.idx
    np.testing.assert_allclose(s["qpos"][:, ix.qpos_adr], np.tile(G1.home_q, (2, 1)))
    assert np.abs(s["qvel"]).max() == 0.0
    np.testing.assert_allclose(s["qpos"][:, 0:2], r["root_pos"][:, 0:2], atol=1e-9)
    assert np.all(s["qpos"][:, 2] >= G1.root_height_home - 1e-9)
    yaw = [rpy(q)[2] for q in s["qpos"][:, 3:7]]
    np.testing.assert_allclose(yaw, env.yaw_ref, atol=1e-9)
    np.testing.assert_allclose(env.q_des, np.tile(G1.home_q, (2, 1)))
    h = env.student_obs().reshape(2, 10, 75)  # the history: 10 standing steps
    assert np.abs(h[:, :, :69]).max() < 1e-9
    for _ in range(50):  # 1 s holding home
        env.step_targets(np.tile(G1.home_q, (2, 1)))
    assert np.all(env.batch.gather()["qpos"][:, 2] > 0.6)  # up (the 10 Hz gains let it sag)
    env.close()


def test_stand_start_share_starts_standing_at_the_first_frame(lib):
    """``stand_start_prob``: that share of drawn resets starts at the clip's first frame,
    standing at home (as under rgd serve); the others are reference states."""
    env = make(lib, num_envs=64, stand_start_prob=0.5, seed=3)
    q, ix = env.batch.gather()["qpos"], env.batch.idx
    home = np.all(np.abs(q[:, ix.qpos_adr] - G1.home_q) < 1e-12, axis=1)
    assert 10 < home.sum() < 54  # about half of 64
    assert np.all(env.frame[home] == 0)
    assert np.mean(env.frame[~home] > 0) > 0.8  # CAS-drawn frames elsewhere
    r = env.ref(0)
    np.testing.assert_allclose(q[~home][:, ix.qpos_adr], r["q"][~home], atol=1e-12)
    env.close()
    env = make(lib, num_envs=8, stand_start_prob=1.0)
    assert np.all(env.frame == 0) and np.abs(env.batch.gather()["qvel"]).max() == 0.0
    env.close()


def test_dagger_passes_its_stand_start_share_to_the_env():
    from train.student.config import DaggerConfig, StudentTrainConfig
    from train.student.runner import student_env_config

    cfg = StudentTrainConfig(dagger=DaggerConfig(stand_start_prob=0.3))
    assert student_env_config(TrackingEnvConfig().model_dump(), cfg).stand_start_prob == 0.3


def test_student_keeps_or_replaces_the_teachers_family_weights():
    from train.student.config import StudentTrainConfig
    from train.student.runner import student_env_config

    teacher = TrackingEnvConfig(clip_family_weights={"walk_forward": 4.0}).model_dump()
    weights = [student_env_config(teacher, StudentTrainConfig(clip_family_weights=w))
               .clip_family_weights for w in (None, {}, {"march": 2.0})]  # fmt: skip
    assert weights == [{"walk_forward": 4.0}, {}, {"march": 2.0}]


def test_observation_layout_and_student_history(lib):
    env = make(lib, num_envs=2)
    assert env.obs.shape == (2, 5 * 75 + 62 + 69) and env.obs_dim == 506
    assert env.critic_obs.shape == (2, 506 + 26)
    h = env.student_obs()
    assert h.shape == (2, HISTORY_DIM)
    # right after reset: 10 copies of the first step, which is proprio() of the state
    s, ix = env.batch.gather(), env.batch.idx
    first = proprio(
        s["qpos"][0, ix.qpos_adr], s["qvel"][0, ix.dof_adr], (env.q_des[0] - G1.home_q) / 0.25,
        s["imu_gyro"][0], s["imu_quat"][0], float(env.yaw_ref[0]),
    )  # fmt: skip
    np.testing.assert_allclose(h[0].reshape(10, 75), np.tile(first, (10, 1)), atol=1e-6)
    env.step(np.zeros((2, 23)))
    h2 = env.student_obs().reshape(2, 10, 75)
    np.testing.assert_allclose(h2[0, :9], np.tile(first, (9, 1)), atol=1e-6)
    assert not np.allclose(h2[0, 9], first)
    env.close()


def test_batch_history_is_history():
    rng = np.random.default_rng(0)
    bh, hs = BatchHistory(2), [History(), History()]
    for k in range(14):
        x = rng.normal(size=(2, 75)).astype(np.float32)
        ids = np.array([0, 1]) if k != 6 else np.array([1])
        if k == 9:
            bh.reset(np.array([0]))
            hs[0].reset()
        bh.push(x[ids], ids)
        for i in ids:
            hs[i].push(x[i])
    for i in range(2):
        np.testing.assert_array_equal(bh.flat()[i], hs[i].flat())


def test_rpy_matches_the_robot_side_definition():
    q = np.random.default_rng(1).normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    np.testing.assert_allclose(rpy(q), [quat_to_rpy(x) for x in q], atol=1e-12)


def test_residual_targets_are_reference_plus_scaled_action(lib):
    env = make(lib, num_envs=1)
    a = np.full((1, 23), 0.4)
    want = np.clip(env.ref(1)["q"] + 0.25 * a, G1.q_lower, G1.q_upper)
    np.testing.assert_allclose(env.teacher_targets(a), want)
    home = make(lib, num_envs=1, residual=False)
    np.testing.assert_allclose(home.teacher_targets(np.zeros((1, 23)))[0], G1.home_q)
    env.close()
    home.close()


def test_effort_action_scale_gives_each_joint_a_quarter_of_its_torque_in_position(lib):
    """mjlab's unit: one unit of action moves the target by 0.25 effort/kp, so a unit step
    asks the PD for a quarter of the joint's effort limit."""
    env = make(lib, num_envs=1, residual=False, action_scale="effort")
    small = np.full((1, 23), 0.1)  # inside every joint range from home
    step = env.teacher_targets(small)[0] - G1.home_q
    np.testing.assert_allclose(G1.kp * step / 0.1, 0.25 * G1.effort_limit)
    knee, hip = G1.joint_index("left_knee_joint"), G1.joint_index("left_hip_pitch_joint")
    assert step[hip] > step[knee]  # low-gain joints get more authority per unit
    env.close()


def test_episode_truncates_at_the_clip_end(lib):
    env = make(lib, num_envs=1)
    n = int(lib.length[0])
    env.set_fixed_starts([(0, n - 3)])
    env.reset()
    r1 = env.step(np.zeros((1, 23)))
    assert not (r1.truncated[0] or r1.terminated[0])
    r2 = env.step(np.zeros((1, 23)))
    assert r2.truncated[0] and not r2.terminated[0]
    assert env.frame[0] == n - 3  # reset to the fixed start again
    assert r2.episodes and r2.episodes[0]["steps"] == 2
    env.close()


def test_hold_goes_on_past_the_clip_end_on_its_last_frame(lib):
    env = make(lib, num_envs=1, hold_s=0.1)  # 5 control steps past the last frame
    n = int(lib.length[2])
    last_q = lib.joint_pos[lib.start[2] + n - 1]
    env.set_fixed_starts([(2, n - 2)])
    env.reset()
    assert env.hold_frames == 5
    for k in range(6):
        res = env.step(np.zeros((1, 23)))
        assert not res.terminated[0]
        assert bool(res.truncated[0]) == (k == 5)
        if k < 5:  # frame n-1 is the clip's last; after it the reference stays there
            assert env.frame[0] == n - 1 + k and env.past_end()[0] == (k > 0)
            np.testing.assert_array_equal(env.ref(0)["q"][0], last_q)
    assert res.episodes[0]["steps"] == 6 and res.episodes[0]["frame"] == n - 1 + 5
    env.close()


def test_deviation_beyond_threshold_terminates(lib):
    term = TerminationConfig(start_m=0.05, end_m=0.05, schedule="fixed")
    env = make(lib, num_envs=1, termination=term)
    env.set_fixed_starts([(0, 0)])
    env.reset()
    env.batch.push(0, np.array([3.0, 0.0, 0.0]))  # a hard shove: key bodies leave 5 cm
    failed = False
    for _ in range(10):
        res = env.step(np.zeros((1, 23)))
        if res.terminated[0]:
            failed = True
            assert res.terms["termination"][0] == 1.0
            assert env.cas.failures.sum() == 1
            break
    assert failed
    env.close()


def _steps_until_terminated(lib, **term) -> int | None:
    """Knock the G1 over from the standing clip (zero residual at the G1's gains, a hard
    sideways shove) with a deviation threshold too loose to end it and no absolute height
    limit; the step it ends at."""
    cfg = TerminationConfig(start_m=10.0, end_m=10.0, schedule="fixed", min_height_m=0.0, **term)
    env = make(lib, num_envs=1, termination=cfg)
    env.set_fixed_starts([(0, 0)])
    env.reset()
    env.batch.push(0, np.array([0.0, 2.5, 0.0]))
    try:
        for k in range(120):
            res = env.step(np.zeros((1, 23)))
            if res.terminated[0] or res.truncated[0]:
                return k if res.terminated[0] else None
            z = env.batch.gather()["qpos"][0, 2]
        assert z < 0.35  # lying on the floor
        return None
    finally:
        env.close()


def test_a_fallen_robot_ends_its_episode_even_under_a_loose_deviation_threshold(lib):
    assert _steps_until_terminated(lib, max_drop_m=None, max_tilt_rad=None) is None
    by_height = _steps_until_terminated(lib, max_tilt_rad=None)
    by_tilt = _steps_until_terminated(lib, max_drop_m=None)
    assert by_height is not None and by_tilt is not None
    assert by_tilt < by_height  # it tips over before its pelvis is 0.4 m down


def test_a_foot_left_behind_ends_the_episode_before_the_robot_tips_over(lib):
    # the shove drags the feet sideways off the standing reference's
    by_foot = _steps_until_terminated(lib, max_drop_m=None, max_tilt_rad=None, max_foot_m=0.1)
    by_tilt = _steps_until_terminated(lib, max_drop_m=None)
    assert by_foot is not None and by_tilt is not None
    assert by_foot < by_tilt


def test_nan_action_names_the_environment(lib):
    env = make(lib, num_envs=3)
    a = np.zeros((3, 23))
    a[2, 5] = np.nan
    with pytest.raises(NonFiniteError, match="environment 2") as e:
        env.step(a)
    assert e.value.env == 2
    env.close()


def test_state_dict_gives_the_same_next_steps(lib):
    cfg = {"num_envs": 2, "dr": DRConfig(enabled=True), "seed": 3}
    a, b = make(lib, **cfg), make(lib, **cfg)
    rng = np.random.default_rng(0)
    for _ in range(5):
        a.step(rng.normal(size=(2, 23)) * 0.1)
    b.load_state_dict(a.state_dict())
    for _ in range(5):
        act = rng.normal(size=(2, 23)) * 0.1
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra.obs, rb.obs)
        np.testing.assert_array_equal(ra.reward, rb.reward)
    a.close()
    b.close()


def test_domain_randomization_ranges(lib):
    env = TrackingEnv(TrackingEnvConfig(num_envs=16, nthread=1, seed=1), lib)
    assert ((env.friction >= 0.5) & (env.friction <= 2.2)).all() and env.friction.std() > 0.1
    assert ((env.kp_scale >= 0.75) & (env.kp_scale <= 1.25)).all()
    assert env.batch.cfg.latency_ms == (20.0, 40.0)
    m = env.batch.models[0]
    np.testing.assert_allclose(m.geom_friction[:, 0], env.friction[0])
    ids = env.batch.idx.actuator_ids
    np.testing.assert_allclose(-m.actuator_biasprm[ids, 1], G1.kp * env.kp_scale[0])
    env.close()


def test_pushes_change_the_root_velocity_by_at_most_the_push(lib):
    a = TrackingEnv(TrackingEnvConfig(num_envs=1, nthread=1, seed=4), lib)
    b = TrackingEnv(TrackingEnvConfig(num_envs=1, nthread=1, seed=4), lib)
    b.load_state_dict(a.state_dict())
    a.next_push[0], b.next_push[0] = 0.0, np.inf  # a is pushed on this step, b is not
    act = np.zeros((1, 23))
    a.step(act)
    b.step(act)
    dv = a.batch.datas[0].qvel[0:2] - b.batch.datas[0].qvel[0:2]
    assert 0.01 < np.abs(dv).max() < 0.5 + 0.1  # x and y each U(-0.5, 0.5), then 20 ms of physics
    assert a.next_push[0] == pytest.approx(8.0)
    a.close()
    b.close()


def test_anchor_body_frame_pays_posture_after_a_drift(lib):
    """The same shove (the robot slides off the reference, and tips a little): the
    world-frame key-point reward drops with the drift, the anchor-frame one loses under a
    third of that (what it still loses is the posture). The pelvis-over-feet term reads the
    pelvis against the feet, so the shove (the pelvis pushed off its place between them)
    costs the same in both frames (a 0.3 m kernel keeps it off zero)."""
    paid, shift = {}, {}
    for frame in ("world", "anchor"):
        env = make(lib, num_envs=1, rewards=RewardConfig(body_frame=frame, sigma_pelvis_feet=0.3))
        env.set_fixed_starts([(0, 0)])
        env.reset()
        env.batch.push(0, np.array([1.0, 0.0, 0.0]))
        try:
            steps = [env.step(np.zeros((1, 23))).terms for _ in range(6)]
            drift = np.linalg.norm(
                env.batch.gather()["qpos"][0, :2] - env.ref(0)["root_pos"][0, :2]
            )
        finally:
            env.close()
        paid[frame] = steps[-1]["keypoint_pos"][0]
        shift[frame] = steps[-1]["pelvis_over_feet"][0]
    assert drift > 0.1
    assert 1.0 - paid["anchor"] < (1.0 - paid["world"]) / 3.0
    assert shift["world"] < 0.9 and shift["anchor"] == pytest.approx(shift["world"], abs=0.02)


def test_a_recorded_clip_ends_on_its_last_frame_not_on_the_next_reset(lib):
    from train.teacher.evaluate import record_clips

    cfg = TrackingEnvConfig(num_envs=2, nthread=1, dr=DRConfig(enabled=False))
    rec = record_clips(lambda e: e.teacher_targets(np.zeros((e.n, 23))), lib, cfg, [1, 2])
    for c in (1, 2):
        last = lib.start[c] + lib.length[c] - 1
        assert len(rec[c]["q_ref"]) == lib.length[c]
        assert rec[c]["q_ref"][-1] == pytest.approx(lib.joint_pos[last])
        assert rec[c]["root_ref"][-1] == pytest.approx(lib.root_pos[last])
        # the robot is where the last step took it, not back at the clip's first frame
        assert np.abs(rec[c]["q"][-1] - rec[c]["q"][-2]).max() < 0.1
        # every tick's commanded targets, one row fewer than frames
        assert rec[c]["q_des"].shape == (lib.length[c] - 1, 23)
        assert rec[c]["q_des"][0] == pytest.approx(lib.joint_pos[lib.start[c] + 1], abs=1e-9)
