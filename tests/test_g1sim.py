"""G1Sim: the simulated G1 low level, with the real MuJoCo model."""

from __future__ import annotations

import numpy as np
import pytest

from rgd.robot import CmdMode, LowCmd, MotorMode, Reject, Robot
from sim.config import G1SimConfig
from sim.g1_facts import G1
from sim.g1sim import G1Sim

TICK = 0.002


def make(**kw) -> G1Sim:
    return G1Sim(G1SimConfig(**kw))


def hold_home(sim: G1Sim, seconds: float, stand: bool = True, rate_hz: float = 50.0):
    """Command the home pose at ``rate_hz`` and record pelvis height and tilt."""
    every = round(sim.cfg.lowlevel_hz / rate_hz)
    heights, tilts = [], []
    seq = 0
    for i in range(round(seconds * sim.cfg.lowlevel_hz)):
        if i % every == 0:
            seq += 1
            sim.send(LowCmd.position(G1.home_q, stand=stand, seq=seq, source_id=1))
        sim.step()
        heights.append(sim.pelvis_height())
        tilts.append(sim.tilt())
    return np.array(heights), np.array(tilts)


def test_is_a_robot():
    assert isinstance(make(), Robot)


def test_home_command_held_10s():
    sim = make()
    h, t = hold_home(sim, 10.0)
    assert h.min() > 0.7
    assert t.max() < 0.1
    assert sim.motor_mode == MotorMode.NORMAL
    assert sim.link.applied >= 490


def test_stand_before_first_command():
    sim = make()
    sim.run(10.0)
    assert sim.motor_mode == MotorMode.HOLD
    assert sim.pelvis_height() > 0.7 and sim.tilt() < 0.1


@pytest.mark.slow
def test_policy_gains_alone_cannot_hold_home():
    """Why the stand gains exist: the facts' gains tip the robot onto its toes."""
    h, t = hold_home(make(), 4.0, stand=False)
    assert t.max() > 0.5


def test_start_damped_collapses():
    sim = make(start="damped")
    assert sim.motor_mode == MotorMode.DAMPING
    a = sim.idx.actuator_ids
    assert np.all(sim.model.actuator_biasprm[a, 1] == 0.0)  # kp = 0
    assert np.all(sim.model.actuator_biasprm[a, 2] < 0.0)  # kd > 0
    sim.run(3.0)
    assert sim.pelvis_height() < 0.6


def _first_apply_delay(sim: G1Sim, cmd: LowCmd) -> float:
    t_send = sim.time
    sim.send(cmd)
    for _ in range(100):
        sim.step()
        if sim.applied is not None and sim.applied.seq == cmd.seq:
            return sim.applied.applied_at - t_send
    raise AssertionError("command never applied")


def test_latency_window_spread_and_seeded():
    sim = make(latency_ms=(18.0, 30.0), seed=3)
    delays = []
    for k in range(60):
        delays.append(_first_apply_delay(sim, LowCmd.position(G1.home_q, stand=True, seq=k + 1)))
    d = np.array(delays) * 1e3
    assert d.min() >= 18.0 - 1.0 - 1e-9 and d.max() <= 30.0 + 1.0 + 1e-9
    assert d.max() - d.min() > 8.0  # spread over the window, not one value
    sim2 = make(latency_ms=(18.0, 30.0), seed=3)
    d2 = [
        _first_apply_delay(sim2, LowCmd.position(G1.home_q, stand=True, seq=k + 1))
        for k in range(60)
    ]
    np.testing.assert_allclose(d, np.array(d2) * 1e3)


@pytest.mark.parametrize("lat,expect_ms", [((20.0, 20.0), 20.0), ((0.0, 0.0), 0.0)])
def test_fixed_and_zero_latency(lat, expect_ms):
    sim = make(latency_ms=lat)
    d = _first_apply_delay(sim, LowCmd.position(G1.home_q, stand=True, seq=1)) * 1e3
    assert abs(d - expect_ms) <= TICK * 1e3 / 2 + 1e-9


def test_motor_timeout_to_damping():
    sim = make(motor_timeout_s=0.1)
    hold_home(sim, 0.5)
    t_last = sim._last_rx
    for _ in range(200):
        sim.step()
        if sim.motor_mode == MotorMode.DAMPING:
            break
    assert sim.motor_mode == MotorMode.DAMPING
    assert sim.time - t_last <= 0.1 + TICK + 1e-9
    assert np.all(sim.model.actuator_biasprm[sim.idx.actuator_ids, 1] == 0.0)


def test_damping_command():
    sim = make(latency_ms=(0.0, 0.0))
    sim.send(LowCmd.damping(seq=1))
    sim.run(0.01)
    assert sim.motor_mode == MotorMode.DAMPING


def _bad_commands():
    def base():
        return LowCmd.position(G1.home_q, stand=True)

    c = base()
    c.q[3] = np.nan
    yield "nan_q", c, Reject.NONFINITE
    c = base()
    c.dq[0] = np.inf
    yield "inf_dq", c, Reject.NONFINITE
    c = base()
    c.kd[5] = np.nan
    yield "nan_kd", c, Reject.NONFINITE
    c = base()
    c.kp[2] = -1.0
    yield "negative_kp", c, Reject.GAINS
    c = base()
    c.kd[2] = -0.1
    yield "negative_kd", c, Reject.GAINS
    c = base()
    c.kp[0] = G1.kp[0] * 100
    yield "huge_kp", c, Reject.GAINS
    c = base()
    c.kd[7] = G1.kd[7] * 100
    yield "huge_kd", c, Reject.GAINS
    c = base()
    c.q[3] = G1.q_upper[3] + 0.1
    yield "q_above_range", c, Reject.Q_RANGE
    c = base()
    c.q[4] = G1.q_lower[4] - 0.1
    yield "q_below_range", c, Reject.Q_RANGE
    c = base()
    c.dq[1] = G1.velocity_limit[1] * 2
    yield "dq_too_fast", c, Reject.DQ_RANGE
    c = base()
    c.tau_ff[0] = G1.effort_limit[0] * 2
    yield "tau_too_big", c, Reject.TAU_RANGE
    c = base()
    c.mode = 7
    yield "bad_mode", c, Reject.BAD_MODE
    c = base()
    c.q = np.zeros(5)
    yield "wrong_size", c, Reject.NONFINITE


@pytest.mark.parametrize(
    "name,cmd,why", list(_bad_commands()), ids=lambda x: x if isinstance(x, str) else ""
)
def test_invalid_command_rejected_previous_kept(name, cmd, why):
    sim = make(latency_ms=(0.0, 0.0), motor_timeout_s=1.0)
    good = LowCmd.position(G1.home_q, stand=True, seq=1, source_id=1)
    sim.send(good)
    sim.run(0.05)
    ctrl_before = sim.data.ctrl.copy()
    bias_before = sim.model.actuator_biasprm.copy()
    cmd.seq, cmd.source_id = 2, 1
    assert sim.submit(cmd) == why
    sim.run(0.1)
    assert sim.applied.seq == 1
    np.testing.assert_array_equal(sim.data.ctrl, ctrl_before)
    np.testing.assert_array_equal(sim.model.actuator_biasprm, bias_before)
    assert sim.link.rejected == 1 and sim.link.last_reject == why
    assert sim.read_state().last_reject == int(why)
    assert sim.motor_mode == MotorMode.NORMAL


def test_damping_command_ignores_q():
    """A damping command needs no valid pose: only kd matters."""
    sim = make(latency_ms=(0.0, 0.0))
    c = LowCmd.damping(seq=1)
    c.q[:] = 100.0
    assert sim.submit(c) == Reject.NONE
    assert c.mode == CmdMode.DAMPING


def test_stale_and_duplicate_seq_rejected():
    sim = make(latency_ms=(0.0, 0.0))
    assert sim.submit(LowCmd.position(G1.home_q, stand=True, seq=5, source_id=1)) == Reject.NONE
    assert (
        sim.submit(LowCmd.position(G1.home_q, stand=True, seq=5, source_id=1)) == Reject.STALE_SEQ
    )
    assert (
        sim.submit(LowCmd.position(G1.home_q, stand=True, seq=3, source_id=1)) == Reject.STALE_SEQ
    )
    assert sim.submit(LowCmd.position(G1.home_q, stand=True, seq=6, source_id=1)) == Reject.NONE


def test_second_controller_refused_until_first_goes_quiet():
    sim = make(latency_ms=(0.0, 0.0), motor_timeout_s=0.1)
    sim.submit(LowCmd.position(G1.home_q, stand=True, seq=1, source_id=11))
    sim.run(0.02)
    assert (
        sim.submit(LowCmd.position(G1.home_q, stand=True, seq=1, source_id=22))
        == Reject.OTHER_SOURCE
    )
    sim.run(0.2)  # the first controller has been silent past the motor timeout
    assert sim.submit(LowCmd.position(G1.home_q, stand=True, seq=1, source_id=22)) == Reject.NONE
    sim.step()
    assert sim.applied.seq == 1 and sim.motor_mode == MotorMode.NORMAL  # the new one drives


def test_late_command_overtaken_is_discarded():
    sim = make(latency_ms=(10.0, 10.0))
    sim.submit(LowCmd.position(G1.home_q, stand=True, seq=1))
    sim.cfg = sim.cfg.model_copy(update={"latency_ms": (0.0, 0.0)})
    sim.submit(LowCmd.position(G1.home_q, stand=True, seq=2))
    sim.run(0.05)
    assert sim.applied.seq == 2 and sim.link.applied == 1


def test_drop_probability():
    sim = make(drop_prob=0.3, seed=1, latency_ms=(0.0, 0.0))
    for k in range(1000):
        sim.submit(LowCmd.position(G1.home_q, stand=True, seq=k + 1))
    assert 230 < sim.link.dropped < 370
    assert sim.link.received == 1000 - sim.link.dropped


def test_effort_clipped():
    sim = make(latency_ms=(0.0, 0.0))
    q = G1.home_q.copy()
    q[3] = G1.q_upper[3]  # far from the current knee angle, at max gain
    c = LowCmd(q=q, kp=G1.kp * 12, kd=G1.kd, seq=1)
    sim.send(c)
    sim.step()
    sim.step()
    assert abs(sim.data.actuator_force[3]) == pytest.approx(G1.effort_limit[3])


def test_pd_law_matches_formula():
    sim = make(latency_ms=(0.0, 0.0))
    rng = np.random.default_rng(0)
    q = np.clip(G1.home_q + rng.normal(0, 0.05, 23), G1.q_lower, G1.q_upper)
    c = LowCmd(
        q=q, dq=rng.normal(0, 0.1, 23), kp=G1.kp, kd=G1.kd, tau_ff=rng.normal(0, 0.5, 23), seq=1
    )
    sim.send(c)
    sim.step()
    import mujoco

    mujoco.mj_forward(sim.model, sim.data)
    st = sim.read_state()
    tau = c.kp * (c.q - st.q) + c.kd * (c.dq - st.dq) + c.tau_ff
    tau = np.clip(tau, -G1.effort_limit, G1.effort_limit)
    np.testing.assert_allclose(st.tau_est, tau, atol=1e-9)


def test_reset_to_reference_state():
    sim = make()
    rng = np.random.default_rng(2)
    q = np.clip(G1.home_q + rng.normal(0, 0.1, 23), G1.q_lower, G1.q_upper)
    quat = np.array([0.99, 0.0, 0.05, 0.1])
    sim.reset(
        q=q,
        root_pos=[0.3, -0.2, 0.9],
        root_quat=quat,
        dq=np.full(23, 0.1),
        root_lin_vel=[0.5, 0, 0],
    )
    st, tr = sim.read_state(), sim.truth()
    np.testing.assert_allclose(st.q, q)
    np.testing.assert_allclose(st.dq, 0.1)
    np.testing.assert_allclose(tr.root_pos, [0.3, -0.2, 0.9])
    np.testing.assert_allclose(tr.root_quat, quat / np.linalg.norm(quat))
    np.testing.assert_allclose(tr.root_lin_vel, [0.5, 0, 0])
    assert sim.tick == 0 and sim.applied is None


def test_ground_align_removes_penetration():
    sim = make()
    sim.reset(root_pos=[0, 0, 0.6], ground_align=True)
    assert sim.lowest_point() == pytest.approx(0.0, abs=1e-9)


def test_state_and_truth_contents():
    sim = make()
    sim.run(1.0)
    st, tr = sim.read_state(), sim.truth()
    assert st.foot_force.sum() == pytest.approx(G1.total_mass * 9.81, rel=0.05)
    assert tr.foot_contact.all()
    assert abs(np.linalg.norm(st.imu_quat) - 1) < 1e-9
    assert st.imu_accel[2] == pytest.approx(9.81, abs=0.3)
    assert tr.keybody_pos.shape == (12, 3)
    assert (tr.keybody_pos[:, 2] > 0).all()


def test_randomization_hooks():
    sim = make(latency_ms=(0.0, 0.0))
    sim.set_friction(0.5)
    assert np.all(sim.model.geom_friction[:, 0] == 0.5)
    sim.reset_friction()
    sim.send(LowCmd.position(G1.home_q, stand=True, seq=1))
    sim.step()
    sim.set_kp_scale(1.25)
    a = sim.idx.actuator_ids
    np.testing.assert_allclose(sim.model.actuator_biasprm[a, 1], -G1.stand_kp * 1.25)
    v0 = sim.data.qvel[0]
    sim.push([0.5, 0.0])
    sim.step()
    assert sim.data.qvel[0] - v0 > 0.3


def test_gantry_holds_robot_under_random_commands():
    """An untrained controller on the gantry: limbs move, the body stays up."""
    rng = np.random.default_rng(0)
    for gantry, stays_up in ((False, False), (True, True)):
        sim = make(gantry=gantry, latency_ms=(0.0, 0.0))
        tilts = []
        for i in range(1500):
            if i % 10 == 0:
                q = np.clip(G1.home_q + 0.25 * rng.normal(0, 1, 23), G1.q_lower, G1.q_upper)
                sim.send(LowCmd.position(q, seq=i + 1))
            sim.step()
            tilts.append(sim.tilt())
        assert (max(tilts) < 0.2) == stays_up
