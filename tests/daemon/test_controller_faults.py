"""Which reason a fault carries, on a fake clock against the real ``G1Sim``: a frozen
control loop is named as our own stall (watchdog), not as the stale state it leaves behind;
a robot that stops sending while the loop keeps its rate is a stale state."""

from __future__ import annotations

import numpy as np

from policies.observation import CONTROL_HZ, LATENT_DIM
from rgd.daemon.config import ServeConfig
from rgd.daemon.controller import Controller, ControlSpec, Mode
from sim.config import G1SimConfig
from sim.g1_facts import G1
from sim.g1sim import G1Sim

TICK = 1.0 / CONTROL_HZ


class NoStudent:
    def act(self, history, cond, noise=None):
        raise AssertionError("the student runs only after STAND")


class Events:
    def transition(self, old, new, reason):
        pass

    def prompt(self, kind, motion, reason, now):
        pass


def _standing() -> tuple[G1Sim, Controller]:
    sim = G1Sim(G1SimConfig(gantry=True, latency_ms=(20.0, 20.0)))
    spec = ControlSpec(kp=G1.kp, kd=G1.kd, home_q=G1.home_q, action_scale=0.25)
    cfg = ServeConfig(stand_min_s=5.0)
    ctrl = Controller(NoStudent(), spec, cfg, sim, Events())
    ctrl.on_tokens(None, np.zeros((4, LATENT_DIM), np.float32), True, sim.time)
    for _ in range(10):
        ctrl.tick(sim.time)
        sim.run(TICK)
    assert ctrl.mode == Mode.STAND
    return sim, ctrl


def test_frozen_loop_is_named_as_our_stall():
    sim, ctrl = _standing()
    sim.run(0.2)  # the robot went on; our loop was frozen and wakes to a 200 ms gap
    ctrl.robot = _Frozen(sim, rx_time=sim.time - 0.2)
    ctrl.tick(sim.time)
    assert ctrl.mode == Mode.DAMP
    assert ctrl.fault_reason.startswith("watchdog: control loop stalled 2")


def test_silent_robot_is_a_stale_state():
    sim, ctrl = _standing()
    ctrl.robot = _Frozen(sim, rx_time=sim.time)
    now = sim.time
    while ctrl.mode != Mode.DAMP:
        now += TICK  # the loop keeps its rate; no new lowstate arrives
        ctrl.tick(now)
    assert ctrl.fault_reason.startswith("stale state")
    assert now - sim.time <= (ctrl.cfg.safety.stale_ticks + 1) * TICK + 1e-9


class _Frozen:
    """The sim's last state, received at ``rx_time``, and nothing newer."""

    def __init__(self, sim: G1Sim, rx_time: float):
        self.sim, self.st = sim, sim.read_state()
        self.st.rx_time = rx_time
        self.sent = 0

    def read_state(self):
        st, self.st = self.st, None
        return st

    def send(self, cmd):
        self.sent += 1
