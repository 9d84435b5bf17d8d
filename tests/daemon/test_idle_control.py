"""What holds the robot between motions, on the real G1 model on the floor (no gantry): with
``idle_control=stand`` the controller ramps to home at the stand gains when a motion ends and
the robot stays up; with ``policy`` a student that never learnt to stand on the idle latent
runs on it. The student here holds home on the motion's latent and bends its knees on the
idle latent, as the first trained student did (it sat down after its wave)."""

from __future__ import annotations

import numpy as np
import pytest

from policies.observation import ACTION_DIM, CONTROL_HZ, LATENT_DIM
from rgd.daemon.config import ServeConfig
from rgd.daemon.controller import Controller, ControlSpec, Mode
from rgd.daemon.prompts import Prompt
from sim.config import G1SimConfig
from sim.g1_facts import G1
from sim.g1sim import G1Sim

TICK = 1.0 / CONTROL_HZ


IDLE_LATENT = np.ones((8, LATENT_DIM), np.float32)
MOTION_LATENT = np.zeros((2, LATENT_DIM), np.float32)  # 0.5 s at 4 Hz


class SitsOnIdle:
    """Home (action 0) on the motion latent; knees and hips bent on the idle latent."""

    def __init__(self):
        self.calls = 0
        self.sit = np.zeros(ACTION_DIM, np.float32)
        for side in ("left", "right"):
            self.sit[G1.joint_names.index(f"{side}_knee_joint")] = 6.0
            self.sit[G1.joint_names.index(f"{side}_hip_pitch_joint")] = -4.0

    def act(self, history, cond, noise=None):
        self.calls += 1
        return self.sit if float(np.mean(cond)) > 0.5 else np.zeros(ACTION_DIM, np.float32)


class Events:
    def __init__(self):
        self.transitions: list[str] = []

    def transition(self, old, new, reason):
        self.transitions.append(f"{old.name}->{new.name}: {reason}")

    def prompt(self, kind, motion, reason, now):
        pass


def _run(sim: G1Sim, ctrl: Controller, seconds: float, until=None) -> float:
    """Ticks for ``seconds`` (or until ``until()``); the lowest pelvis height seen [m]."""
    low = np.inf
    for _ in range(round(seconds * CONTROL_HZ)):
        ctrl.tick(sim.time)
        sim.run(TICK)
        low = min(low, float(sim.data.qpos[2]))
        if until is not None and until():
            break
    return low


# the stand gains in EXECUTE too: holding home at the nominal gains cannot keep the G1 up
SPEC = ControlSpec(kp=G1.stand_kp, kd=G1.stand_kd, home_q=G1.home_q, action_scale=0.25)


def _after_a_motion(idle_control: str) -> tuple[G1Sim, Controller, SitsOnIdle, Events, float]:
    sim = G1Sim(G1SimConfig(latency_ms=(20.0, 20.0)))
    # the IDLE holder alone: no settle phase, which would run this student on the idle latent
    # (and sit it down) before either holder takes over (the settle phase: test_settle.py)
    cfg = ServeConfig(
        stand_min_s=0.5, stand_settle_s=0.2, idle_control=idle_control, settle_max_s=0.0
    )
    student, events = SitsOnIdle(), Events()
    ctrl = Controller(student, SPEC, cfg, sim, events)
    ctrl.on_tokens(None, IDLE_LATENT, True, sim.time)
    _run(sim, ctrl, 3.0, until=lambda: ctrl.mode == Mode.IDLE)
    assert ctrl.mode == Mode.IDLE, ctrl.fault_reason
    p = Prompt("m", "wave your right hand", 0.5, 0, sim.time)
    ctrl.on_tokens(p, MOTION_LATENT, True, sim.time)
    assert ctrl.mode == Mode.EXECUTE
    low = _run(sim, ctrl, 2.0, until=lambda: ctrl.mode != Mode.EXECUTE)
    return sim, ctrl, student, events, low


@pytest.mark.parametrize("idle_control", ["stand", "policy"])
def test_what_holds_the_robot_after_a_motion(idle_control):
    sim, ctrl, student, events, low = _after_a_motion(idle_control)
    assert ctrl.mode == Mode.IDLE and low > 0.7, ctrl.fault_reason
    calls = student.calls
    low = _run(sim, ctrl, 6.0)
    if idle_control == "stand":
        assert "ramp to home" in events.transitions[-1] and "stand gains" in events.transitions[-1]
        assert student.calls == calls  # the student only runs in EXECUTE
        assert ctrl.mode == Mode.IDLE and low > 0.7, (ctrl.fault_reason, low)
    else:
        assert student.calls > calls
        assert low < 0.55  # down (sat, or fell and the daemon damped)


def test_idle_waits_for_the_generator_in_both_modes():
    """IDLE tells a client that prompts start at once: the idle latent (the generator's first
    job) must exist, whichever controller then holds the robot."""
    sim = G1Sim(G1SimConfig(gantry=True, latency_ms=(20.0, 20.0)))
    for idle_control in ("stand", "policy"):
        cfg = ServeConfig(stand_min_s=0.2, stand_settle_s=0.0, idle_control=idle_control)
        ctrl = Controller(SitsOnIdle(), SPEC, cfg, sim, Events())
        _run(sim, ctrl, 1.0)  # no idle latent yet
        assert ctrl.mode == Mode.WAIT_STATE
        ctrl.on_tokens(None, IDLE_LATENT, True, sim.time)
        _run(sim, ctrl, 1.0)
        assert ctrl.mode == Mode.IDLE


class CountsResets(SitsOnIdle):
    def __init__(self):
        super().__init__()
        self.resets = 0

    def reset(self):
        self.resets += 1


def test_the_student_forgets_its_chunks_whenever_it_starts_again_from_rest():
    """An action-chunk student's ensemble (``StudentRunner.reset``) is cleared with the
    history: when the stand holder takes over after a motion, the next motion's first chunk
    must not average with the last one's."""
    sim = G1Sim(G1SimConfig(latency_ms=(20.0, 20.0)))
    cfg = ServeConfig(stand_min_s=0.5, stand_settle_s=0.2, idle_control="stand", settle_max_s=0.0)
    student = CountsResets()
    ctrl = Controller(student, SPEC, cfg, sim, Events())
    ctrl.on_tokens(None, IDLE_LATENT, True, sim.time)
    _run(sim, ctrl, 3.0, until=lambda: ctrl.mode == Mode.IDLE)
    before = student.resets
    assert before >= 1
    ctrl.on_tokens(Prompt("m", "wave", 0.5, 0, sim.time), MOTION_LATENT, True, sim.time)
    _run(sim, ctrl, 0.2)
    assert student.calls > 0 and student.resets == before  # a running motion keeps its chunks
    _run(sim, ctrl, 2.0, until=lambda: ctrl.mode != Mode.EXECUTE)
    assert ctrl.mode == Mode.IDLE and student.resets == before + 1
