"""The settle phase: after a motion's last token the student keeps balancing until the
robot is still (body rate under ``settle_gyro_rad_s`` for ``settle_still_s``) or for at most
``settle_max_s``, on the idle latent (default) or the motion's last token; only then does
IDLE's stiff ramp to home take over. Timing on the sim's clock (the G1 on the gantry), the
body rate set by the test."""

from __future__ import annotations

import numpy as np
import pytest

from policies.observation import ACTION_DIM, CONTROL_HZ, LATENT_DIM, TOKEN_HZ
from rgd.daemon.config import ServeConfig
from rgd.daemon.controller import Controller, ControlSpec, Mode
from rgd.daemon.prompts import Prompt
from sim.config import G1SimConfig
from sim.g1_facts import G1
from sim.g1sim import G1Sim

TICK = 1.0 / CONTROL_HZ
MOTION_S = 2 / TOKEN_HZ  # two tokens
IDLE_ROW = -1.0
CFG = dict(stand_min_s=0.3, stand_settle_s=0.0, settle_max_s=1.0, settle_still_s=0.2)


class Recorder:
    """Home on every latent; remembers which latent row it was given."""

    def __init__(self):
        self.rows: list[float] = []

    def act(self, history, cond, noise=None):
        self.rows.append(float(cond[0]))
        return np.zeros(ACTION_DIM, np.float32)


class Events:
    def __init__(self):
        self.transitions: list[tuple[float, str]] = []
        self.prompts: list[str] = []

    def transition(self, old, new, reason):
        self.transitions.append((new, reason))

    def prompt(self, kind, motion, reason, now):
        self.prompts.append(kind)


class BodyRate:
    """The sim's state with the IMU's body rate replaced by ``rate(t)`` [rad/s]."""

    def __init__(self, sim: G1Sim, rate):
        self.sim, self.rate = sim, rate

    def read_state(self):
        st = self.sim.read_state()
        if st is not None:
            st.imu_gyro = np.array([self.rate(self.sim.time), 0.0, 0.0])
        return st

    def send(self, cmd):
        self.sim.send(cmd)


def _idle(rate, **cfg) -> tuple[G1Sim, Controller, Recorder, Events]:
    """A controller in IDLE on the gantry, its IMU reading the body rate ``rate(t)``."""
    sim = G1Sim(G1SimConfig(gantry=True, latency_ms=(20.0, 20.0)))
    spec = ControlSpec(kp=G1.stand_kp, kd=G1.stand_kd, home_q=G1.home_q, action_scale=0.25)
    student, events = Recorder(), Events()
    cfg = ServeConfig(**{**CFG, **cfg})
    ctrl = Controller(student, spec, cfg, BodyRate(sim, rate), events)
    ctrl.on_tokens(None, np.full((8, LATENT_DIM), IDLE_ROW, np.float32), True, sim.time)
    while ctrl.mode != Mode.IDLE:
        ctrl.tick(sim.time)
        sim.run(TICK)
    return sim, ctrl, student, events


def _motion_then_idle(rate, **cfg) -> tuple[float, str, Recorder, Events]:
    """Seconds from the motion's last token to IDLE, and the hand-over's reason."""
    sim, ctrl, student, events = _idle(lambda t: 0.0, **cfg)
    t_end = sim.time + MOTION_S  # the motion starts at the next tick
    ctrl.robot = BodyRate(sim, lambda t: rate(t - t_end))
    tokens = np.stack([np.full(LATENT_DIM, 1.0), np.full(LATENT_DIM, 2.0)]).astype(np.float32)
    ctrl.on_tokens(Prompt("m", "wave", MOTION_S, 0, sim.time), tokens, True, sim.time)
    while ctrl.mode == Mode.EXECUTE:
        ctrl.tick(sim.time)
        sim.run(TICK)
    assert ctrl.mode == Mode.IDLE, ctrl.fault_reason
    return sim.time - TICK - t_end, events.transitions[-1][1], student, events


@pytest.mark.parametrize("latent, row", [("idle", IDLE_ROW), ("last", 2.0)])
def test_a_still_robot_is_handed_over_after_the_still_time(latent, row):
    after, why, student, events = _motion_then_idle(lambda t: 0.0, settle_latent=latent)
    assert after == pytest.approx(CFG["settle_still_s"], abs=1.5 * TICK)
    assert why.startswith("motion finished; still after 0.2 s; ramp to home")
    assert events.prompts[-1] == "finished"
    # in the settle phase the student runs on the idle latent, or on the motion's last token
    settle = round(CFG["settle_still_s"] * CONTROL_HZ)
    assert student.rows[-settle:] == [row] * settle
    assert student.rows[-settle - 1] == 2.0  # the motion's last tick


def test_a_moving_robot_is_handed_over_once_still_or_at_the_cap():
    after, why, _, _ = _motion_then_idle(lambda t: 0.5 if t < 0.4 else 0.1)
    assert after == pytest.approx(0.4 + CFG["settle_still_s"], abs=1.5 * TICK)
    assert "still after 0.6 s" in why
    after, why, _, _ = _motion_then_idle(lambda t: 0.5)
    assert after == pytest.approx(CFG["settle_max_s"], abs=1.5 * TICK)
    assert "settle phase cut at 1.0 s (still moving)" in why


def test_no_settle_phase_hands_over_at_the_last_token():
    after, why, student, _ = _motion_then_idle(lambda t: 0.5, settle_max_s=0.0)
    assert after == pytest.approx(0.0, abs=1.5 * TICK)
    assert "no settle phase" in why


def test_a_prompt_in_the_settle_phase_ends_the_motion_as_finished():
    """The motion was played to its end: a new prompt cuts only its settle phase."""
    sim, ctrl, _, events = _idle(lambda t: 0.5)
    tokens = np.ones((2, LATENT_DIM), np.float32)
    ctrl.on_tokens(Prompt("a", "wave", MOTION_S, 0, sim.time), tokens, True, sim.time)
    for _ in range(round((MOTION_S + 0.3) * CONTROL_HZ)):  # into the settle phase (moving)
        ctrl.tick(sim.time)
        sim.run(TICK)
    assert ctrl.mode == Mode.EXECUTE and ctrl.motion.id == "a"
    ctrl.on_tokens(Prompt("b", "bow", MOTION_S, 0, sim.time), tokens, True, sim.time)
    assert ctrl.motion.id == "b" and events.prompts[-2:] == ["finished", "started"]
    # mid-motion, a newer prompt still preempts
    for _ in range(3):
        ctrl.tick(sim.time)
        sim.run(TICK)
    ctrl.on_tokens(Prompt("c", "clap", MOTION_S, 0, sim.time), tokens, True, sim.time)
    assert ctrl.motion.id == "c" and events.prompts[-2:] == ["preempted", "started"]
