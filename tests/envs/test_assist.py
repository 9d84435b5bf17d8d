"""The guide (training assist): its physics on the real G1 model, its wrench on constructed
states, its curriculum, and that nothing measured or distilled runs with it."""

from __future__ import annotations

import numpy as np
import pytest

from sim.batch import G1SimBatch, PDCommand
from sim.config import G1SimConfig
from sim.g1_facts import G1
from sim.guide import RootGuide
from train.envs.assist import reference_guides
from train.envs.config import AssistConfig, DRConfig, TrackingEnvConfig
from train.envs.curriculum import AssistCurriculum
from train.envs.tracking_env import TrackingEnv
from train.student.config import StudentTrainConfig
from train.student.runner import student_env_config
from train.teacher.evaluate import eval_env_config

ON = AssistConfig(enabled=True)


def _still(qpos: np.ndarray) -> dict[str, np.ndarray]:
    n = len(qpos)
    return {"root_pos": qpos[:, 0:3].copy(), "root_quat": qpos[:, 3:7].copy(),
            "root_lin_vel": np.zeros((n, 3)), "root_ang_vel": np.zeros((n, 3))}  # fmt: skip


def _hold_home(seconds: float, scale: float) -> float:
    """Lowest pelvis height while PD (the facts' gains) holds home, guided at ``scale``."""
    b = G1SimBatch(1, G1SimConfig(latency_ms=(25.0, 25.0)), nthread=1, seed=0)
    cmd = PDCommand(G1.home_q.copy(), G1.kp.copy(), G1.kd.copy())
    b.reset(0, q=G1.home_q.copy(), ground_align=True, hold=cmd)
    ref, low = _still(b.datas[0].qpos[None, 0:7]), np.inf
    for _ in range(round(seconds * 50)):
        b.set_guides(reference_guides(ref, ON, scale) if scale > 0 else [None])
        b.submit(0, cmd)
        b.step(10)
        low = min(low, float(b.datas[0].qpos[2]))
    b.close()
    return low


def test_the_guide_holds_up_a_stance_that_falls_at_the_g1_gains():
    """Why it exists: holding home at the nominal gains, the G1 tips over (ankles too soft
    for its weight); a quarter-strength guide keeps it standing."""
    assert _hold_home(3.0, 0.0) < 0.3
    assert _hold_home(3.0, 0.25) > 0.7


def test_guide_wrench_restores_position_and_orientation_and_scales():
    qpos = np.tile([0.0, 0.0, 0.78, 1.0, 0.0, 0.0, 0.0], (3, 1))
    guides = reference_guides(_still(qpos), ON, 0.5)
    out = np.zeros(6)
    guides[0].wrench(qpos[0], np.zeros(6), out)
    np.testing.assert_allclose(out, 0.0, atol=1e-12)
    moved = qpos.copy()
    moved[0, 0] += 0.1  # 10 cm ahead
    a = 0.2  # pitched 0.2 rad about y
    moved[1, 3:7] = [np.cos(a / 2), 0.0, np.sin(a / 2), 0.0]
    qvel = np.zeros((3, 6))
    qvel[2, 3] = 1.0  # rolling at 1 rad/s
    want = [[-0.5 * ON.k_pos * 0.1, 0, 0, 0, 0, 0], [0, 0, 0, 0, -0.5 * ON.k_rot * a, 0],
            [0, 0, 0, -0.5 * ON.d_rot, 0, 0]]  # fmt: skip
    for g, q, v, w in zip(guides, moved, qvel, want, strict=True):
        g.wrench(q, v, out)
        np.testing.assert_allclose(out, w, atol=1e-9)


def test_a_moving_reference_is_followed_in_the_world_frame():
    """Velocity targets: a reference yawed 90 degrees and spinning about its own x axis asks
    for a world-y angular velocity, a walking one for its world velocity."""
    yaw = np.array([[np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]])
    ref = {"root_pos": np.zeros((1, 3)), "root_quat": yaw, "root_lin_vel": [[0.5, 0.0, 0.0]],
           "root_ang_vel": np.array([[1.0, 0.0, 0.0]])}  # fmt: skip
    (g,) = reference_guides(ref, ON, 1.0)
    out = np.zeros(6)
    g.wrench(np.concatenate([ref["root_pos"][0], yaw[0]]), np.zeros(6), out)
    np.testing.assert_allclose(out, [ON.d_pos * 0.5, 0, 0, 0, ON.d_rot, 0], atol=1e-9)


def test_adaptive_strength_falls_with_success_rises_with_failure_and_stays_in_range():
    c = AssistCurriculum(AssistConfig(enabled=True, step=0.25))
    assert c.scale == 1.0
    assert c.update(0.5) == 1.0  # failing: already at full strength
    assert c.update(0.1) == 0.75
    assert c.update(None) == 0.75  # no episode finished: holds
    assert c.update(0.3) == 0.75  # between target and 2x target: holds
    for _ in range(5):
        c.update(0.0)
    assert c.scale == 0.0
    assert c.update(0.9) == 0.25  # the policy lost it: the guide comes back


def test_linear_strength_and_off():
    c = AssistCurriculum(AssistConfig(enabled=True, schedule="linear", anneal_iters=4))
    assert [c.update(0.0) for _ in range(5)] == [0.75, 0.5, 0.25, 0.0, 0.0]
    off = AssistCurriculum(AssistConfig())
    assert off.scale == 0.0 and off.update(0.9) == 0.0


def test_the_env_guides_while_strong_and_stops_at_zero(lib):
    cfg = TrackingEnvConfig(num_envs=2, nthread=1, dr=DRConfig(enabled=False), assist=ON)
    env = TrackingEnv(cfg, lib)
    root = env.batch.idx.root_body_id
    env.step(np.zeros((2, 23)))
    assert all(isinstance(g, RootGuide) for g in env.batch.guides)
    assert any(np.abs(d.xfrc_applied[root]).sum() > 0 for d in env.batch.datas)
    saved = env.state_dict()
    env.assist.scale = 0.0
    env.step(np.zeros((2, 23)))
    assert env.batch.guides == [None, None]
    assert all(np.abs(d.xfrc_applied).sum() == 0 for d in env.batch.datas)
    env.load_state_dict(saved)
    assert env.assist.scale == 1.0
    env.close()


def test_guided_episodes_run_stably_and_last_longer(lib):
    """The guide at full strength on the tracking env with zero residual: no solver blow-up,
    fewer falls than without it (a regression: held over 20 ms, it diverged in 0.2 s)."""

    def falls(assist: AssistConfig) -> int:
        cfg = TrackingEnvConfig(num_envs=4, nthread=1, dr=DRConfig(enabled=False),
                                assist=assist, action_scale="effort")  # fmt: skip
        env = TrackingEnv(cfg, lib)
        n = 0
        for _ in range(100):  # 2 s
            res = env.step(np.zeros((4, 23)))
            n += int(res.terminated.sum())
            assert not env.batch.gather()["unstable"].any()
        env.close()
        return n

    assert falls(ON) < falls(AssistConfig())


def test_evaluation_and_the_student_never_run_with_the_guide():
    teacher_env = TrackingEnvConfig(assist=ON)
    assert not eval_env_config(teacher_env, 4).assist.enabled
    student = student_env_config(teacher_env.model_dump(), StudentTrainConfig())
    assert not student.assist.enabled


@pytest.mark.parametrize("field,value", [("start", 1.5), ("step", 0.0), ("k_pos", -1.0)])
def test_bad_guide_config_is_refused(field, value):
    with pytest.raises(ValueError, match=field):
        AssistConfig(**{field: value})
